"""Figures of the rotation studies (``carrynet study fairness``, ``carrynet study t_rot``):
Jain against team size for the three leadership policies with random rotation's closed form,
the fairness-against-stints trade-off, and Jain against T_rot with its run-to-run spread and
the paper's four points (§V, sensitivity to T_rot)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from carrynet.analysis.rotation import random_jain_mean
from carrynet.report import style
from carrynet.report.figures.common import NotAvailable, ci_errors, horizon_s, new_figure
from carrynet.store.reader import StoreReader, config_get

POLICIES = ("random", "round_robin", "airtime_deficit")
PROFILES = ("nominal", "harsh")
COLORS = {"random": "#D55E00", "round_robin": "#0072B2", "airtime_deficit": "#009E73"}
#: The paper's Jain index of S2 against T_rot (s), one run each (§V, sensitivity analysis).
PAPER_T_ROT_JAIN = {5.0: 0.94, 10.0: 0.91, 20.0: 0.51, 40.0: 0.69}


def _need(store: StoreReader, experiment: str) -> pd.DataFrame:
    s = store.summary
    out = s[s["experiment"] == experiment]
    if out.empty:
        raise NotAvailable(f"not available: run carrynet study {experiment}")
    return out


def _policy_rows(s: pd.DataFrame, metric: str, policy: str, profile: str) -> pd.DataFrame:
    r = s[(s["metric"] == metric) & s["cell"].str.startswith(f"{policy}/{profile}/")]
    return r.sort_values("param_value")


def _epochs(store: StoreReader, experiment: str, cell: str) -> int | None:
    """Rotation epochs ``K = ceil(window / T_rot)`` of a cell's runs (None without a config)."""
    cfg = store.any_config(experiment, cell=cell)
    if cfg is None:
        return None
    t0 = float(config_get(cfg, "window_start_s") or 0.0)
    end = config_get(cfg, "window_end_s")
    t1 = horizon_s(cfg) if end is None or float(end) < 0 else float(end)
    return max(1, math.ceil((t1 - t0) / float(config_get(cfg, "t_rot_s")) - 1e-9))


def fig_fairness_n(store: StoreReader) -> Figure:
    """Jain against N for random, round-robin and airtime-deficit rotation (means, 95 %
    intervals), nominal and harsh; random's expected value for ``K`` equal stints drawn
    uniformly (:func:`~carrynet.analysis.rotation.random_jain_mean`) as a dotted line."""
    s = _need(store, "fairness")
    fig, axes = new_figure(style.WIDE_IN, ncols=2)
    for ax, profile in zip(axes, PROFILES, strict=True):
        for policy in POLICIES:
            r = _policy_rows(s, "jain", policy, profile)
            if r.empty:
                continue
            m, err = ci_errors(r)
            ax.errorbar(r["param_value"].to_numpy(float), m, yerr=err, marker="o", capsize=3,
                        color=COLORS[policy], label=policy)  # fmt: skip
            if policy == "random":
                k = _epochs(store, "fairness", str(r["cell"].iloc[0]))
                if k is not None:
                    n = np.arange(int(r["param_value"].min()), int(r["param_value"].max()) + 1)
                    ax.plot(n, [random_jain_mean(int(x), k) for x in n], ":",
                            color=COLORS[policy], label=f"random, closed form (K={k})")  # fmt: skip
        ax.axhline(0.99, color="0.5", lw=0.6, ls="--")
        ax.set_title(profile, fontsize=8)
        ax.set_xlabel("robots N")
        ax.set_ylabel("Jain index (-)")
    axes[0].legend(fontsize=6)
    return fig


def fig_fairness_stints(store: StoreReader) -> Figure:
    """The trade-off: Jain against the leadership stints in the window for the three
    policies, one point per team size (labels N), nominal filled and harsh open."""
    s = _need(store, "fairness")
    fig, axes = new_figure(style.COLUMN_IN)
    ax = axes[0]
    for policy in POLICIES:
        for profile in PROFILES:
            j = _policy_rows(s, "jain", policy, profile)
            st = _policy_rows(s, "leader_stints", policy, profile)
            if j.empty or st.empty:
                continue
            st = st.set_index("cell").loc[j["cell"]]
            x, y = st["mean"].to_numpy(float), j["mean"].to_numpy(float)
            ax.plot(x, y, marker="o", ls="none", color=COLORS[policy],
                    mfc=COLORS[policy] if profile == "nominal" else "white",
                    label=f"{policy} ({profile})")  # fmt: skip
            if profile == "nominal":
                for xi, yi, n in zip(x, y, j["param_value"].to_numpy(int), strict=True):
                    ax.annotate(f"{n}", (xi, yi), fontsize=5, xytext=(2, 2),
                                textcoords="offset points")  # fmt: skip
    ax.axvline(40, color="0.5", lw=0.6, ls="--", label="40 stints (twice T_rot = 10 s)")
    ax.set_xlabel("leadership stints in the window (-)")
    ax.set_ylabel("Jain index (-)")
    ax.legend(fontsize=5, title="labels: N (nominal)", title_fontsize=6, loc="lower right")
    return fig


def run_spread(store: StoreReader, experiment: str, metric: str) -> pd.DataFrame:
    """Central 95 % of the runs (2.5 and 97.5 % quantiles, linear interpolation) of ``metric``
    per swept value: columns ``param_value, lo, hi`` (Jain is bounded and skewed, so the runs'
    own quantiles rather than a symmetric interval)."""
    runs = store.runs
    ok = runs[(runs["experiment"] == experiment) & (runs["status"] == "ok")]
    g = ok.groupby("param_value")[metric]
    return pd.DataFrame({"lo": g.quantile(0.025), "hi": g.quantile(0.975)}).reset_index()


def fig_t_rot(store: StoreReader) -> Figure:
    """S2's Jain against T_rot: the mean over seeds with its 95 % interval (dark band), the
    central 95 % of the single runs (light band), random rotation's closed form for ``K =
    ceil(window / T_rot)`` equal stints, and the paper's single run at each T_rot (markers)."""
    s = _need(store, "t_rot")
    r = s[s["metric"] == "jain"].sort_values("param_value")
    x = r["param_value"].to_numpy(float)
    m = r["mean"].to_numpy(float)
    spread = run_spread(store, "t_rot", "jain").set_index("param_value").loc[x]
    fig, axes = new_figure(style.COLUMN_IN)
    ax = axes[0]
    color = COLORS["random"]
    ax.fill_between(x, spread["lo"].to_numpy(float), spread["hi"].to_numpy(float), color=color,
                    alpha=0.15, lw=0, label="single runs, central 95 %")  # fmt: skip
    ax.fill_between(x, r["ci95_lo"].to_numpy(float), r["ci95_hi"].to_numpy(float), color=color,
                    alpha=0.35, lw=0, label="mean, 95 % interval")  # fmt: skip
    n_seeds = int(r["n"].max()) if len(r) else 0
    ax.plot(x, m, marker="o", color=color, label=f"carrynet mean ({n_seeds} seeds)")
    ks = [_epochs(store, "t_rot", str(c)) for c in r["cell"]]
    n_robots = int(r["n_robots"].iloc[0]) if len(r) else 4
    if len(r) and all(k is not None for k in ks):
        ax.plot(x, [random_jain_mean(n_robots, int(k)) for k in ks], ":", color="0.3",
                label="closed form, equal stints")  # fmt: skip
    px = np.array(sorted(PAPER_T_ROT_JAIN))
    ax.plot(px, [PAPER_T_ROT_JAIN[t] for t in px], "D", color="k", mfc="white", ls="none",
            label="paper (one run)")  # fmt: skip
    ax.set_xscale("log")
    ax.set_xticks(x, labels=[f"{v:g}" for v in x])
    ax.set_xticks([], minor=True)
    ax.set_xlabel("rotation period $T_{rot}$ (s)")
    ax.set_ylabel("Jain index (-)")
    ax.legend(fontsize=6)
    return fig
