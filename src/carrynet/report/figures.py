"""The report's figures: each a function ``Store -> Figure`` that reads the result store only.

The paper's figures (§V, labels in :data:`FIGURES`) plus a few beyond it (payload path,
cumulative airtime, delay per phase, scalability with round-robin). Time series are the mean
over seeds with a 95 % t-band; bars carry the 95 % intervals of ``summary.parquet``. A figure
whose data the store lacks raises :class:`NotAvailable` (for example the plant figures of a
communication-only store).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from carrynet.report import style
from carrynet.report.store import Store, mean_ci, t975

COMM_ONLY = "not available: comm-only run"


class NotAvailable(Exception):
    """The store lacks the data for a figure; the message says why."""


@dataclass(frozen=True)
class FigureSpec:
    """One figure of the report."""

    name: str
    title: str
    paper_ref: str
    fn: Callable[[Store], Figure]


# ---- data helpers ------------------------------------------------------------------------------
def _new(size=style.COLUMN_IN, ncols: int = 1, nrows: int = 1, **kw) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=size, dpi=style.DPI, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes.ravel()


def _main(store: Store, profile: str = "nominal") -> pd.DataFrame:
    return store.select("main", profile=profile)


def _scenarios(df: pd.DataFrame, paper_only: bool = False) -> list[str]:
    names = style.order_scenarios(df["scenario"].unique())
    if paper_only:
        names = [s for s in names if s in style.PAPER_SCENARIOS]
    return names


def _need(df: pd.DataFrame, what: str) -> pd.DataFrame:
    if df.empty:
        raise NotAvailable(f"not available: no {what} runs in the store")
    return df


def _phases(store: Store, df: pd.DataFrame) -> tuple[list[dict], float]:
    """Channel phases and mission horizon (s) from the config of the first run in ``df``."""
    for rid in df["run_id"]:
        cfg = store.config(str(rid))
        if cfg is not None:
            m = cfg.get("mission", {})
            horizon = float(m.get("n_segments", 20)) * float(m.get("segment_s", 10.0))
            return list(cfg.get("channel", {}).get("phases", [])), horizon
    return [], math.nan


def _phase_spans(phases: list[dict], horizon_s: float) -> list[tuple[float, float, dict]]:
    spans = []
    for k, ph in enumerate(phases):
        end = float(phases[k + 1]["start_s"]) if k + 1 < len(phases) else horizon_s
        spans.append((float(ph["start_s"]), end, ph))
    return spans


def _shade(ax, store: Store, df: pd.DataFrame) -> None:
    """Shade the congestion phase(s): those with the highest extra loss, when phases differ."""
    phases, horizon = _phases(store, df)
    if len(phases) < 2:
        return
    extra = [float(p.get("extra_loss", 0.0)) for p in phases]
    if max(extra) == min(extra):
        return
    first = True
    for t0, t1, ph in _phase_spans(phases, horizon):
        if float(ph.get("extra_loss", 0.0)) == max(extra):
            ax.axvspan(t0, t1, label="congestion" if first else None, **style.PHASE_SHADE)
            first = False


def _binned(store: Store, run_ids, column: str, bin_s: float, how: str = "mean"):
    """Per-run series binned to ``bin_s``: ``(t_centre_s, values (runs, bins))``."""
    rows, t_ref = [], None
    for rid in run_ids:
        tr = store.trace(str(rid), ["time_s", column])
        if tr is None or column not in tr:
            continue
        t = tr["time_s"].to_numpy()
        v = tr[column].to_numpy(dtype=np.float64)
        dt = float(t[1] - t[0]) if t.size > 1 else bin_s
        k = max(1, int(round(bin_s / dt)))
        n = (v.size // k) * k
        blk = v[:n].reshape(-1, k)
        with np.errstate(all="ignore"), _quiet():
            agg = np.nanmax(blk, axis=1) if how == "max" else np.nanmean(blk, axis=1)
        rows.append(agg)
        if t_ref is None:
            t_ref = t[:n].reshape(-1, k).mean(axis=1)
    if not rows:
        return None, None
    m = min(r.size for r in rows)
    return t_ref[:m], np.vstack([r[:m] for r in rows])


class _quiet:
    def __enter__(self):
        import warnings

        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *a):
        self._w.__exit__(*a)


def _band(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs (axis 0) and the 95 % t-band (the band collapses for one run)."""
    with _quiet():
        mean = np.nanmean(values, axis=0)
        n = np.sum(np.isfinite(values), axis=0)
        sd = np.nanstd(values, axis=0, ddof=1) if values.shape[0] > 1 else np.zeros_like(mean)
    tq = np.array([t975(int(k) - 1) if k > 1 else 0.0 for k in n])
    h = np.nan_to_num(tq * sd / np.sqrt(np.maximum(n, 1)))
    return mean, mean - h, mean + h


def _plot_series(ax, t, values, name: str) -> None:
    mean, lo, hi = _band(values)
    kw = style.line_kw(name)
    ax.plot(t, mean, **kw)
    if values.shape[0] > 1:
        ax.fill_between(t, lo, hi, color=kw["color"], alpha=0.18, lw=0)


def _time_series(
    store: Store,
    column: str,
    ylabel: str,
    title: str,
    bin_s: float = 0.2,
    how: str = "mean",
    scale: float = 1.0,
    plant: bool = False,
) -> Figure:
    df = _need(_main(store), "main nominal")
    fig, (ax,) = _new()
    plotted = 0
    for sc in _scenarios(df, paper_only=True):
        t, v = _binned(
            store,
            store.select("main", profile="nominal", scenario=sc)["run_id"],
            column,
            bin_s,
            how,
        )
        if t is None:
            continue
        _plot_series(ax, t, v * scale, sc)
        plotted += 1
    if not plotted:
        raise NotAvailable(COMM_ONLY if plant else f"not available: no '{column}' in traces")
    _shade(ax, store, df)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if how == "mean":
        ax.set_ylim(bottom=0)
    _legend_below(fig, ax)
    return fig


def _stat(store: Store, metric: str, experiment: str, **eq) -> tuple[float, float, float]:
    """Mean and 95 % interval from ``summary.parquet`` (nan when absent)."""
    rows = store.stat(metric, experiment, **eq)
    if rows.empty:
        return math.nan, math.nan, math.nan
    r = rows.iloc[0]
    return float(r["mean"]), float(r["ci95_lo"]), float(r["ci95_hi"])


def _yerr(m: float, lo: float, hi: float) -> np.ndarray:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return np.array([[0.0], [0.0]])
    return np.array([[max(0.0, m - lo)], [max(0.0, hi - m)]])


def _bars(
    ax,
    store: Store,
    metric: str,
    scenarios: list[str],
    experiment: str = "main",
    profile: str = "nominal",
    scale: float = 1.0,
    annotate: str = "{:.3f}",
) -> int:
    """One bar per scenario with its 95 % interval; returns how many bars had data."""
    n = 0
    for x, sc in enumerate(scenarios):
        m, lo, hi = _stat(store, metric, experiment, scenario=sc, profile=profile)
        if not math.isfinite(m):
            continue
        ax.bar(
            x,
            m * scale,
            yerr=_yerr(m * scale, lo * scale, hi * scale),
            capsize=3,
            **style.bar_kw(sc),
        )
        ax.annotate(
            annotate.format(m * scale),
            (x, m * scale),
            textcoords="offset points",
            xytext=(0, 6),
            ha="center",
            fontsize=7,
        )
        n += 1
    ax.set_xticks(range(len(scenarios)), scenarios)
    ax.set_xlabel("scenario")
    return n


def _grouped(
    ax,
    groups: list[str],
    series: list[tuple[str, list[tuple[float, float, float]], dict]],
    annotate: str = "{:.3f}",
) -> None:
    """Grouped bars: ``series`` = (label, [(mean, lo, hi) per group], bar kwargs)."""
    k = len(series)
    width = 0.8 / max(k, 1)
    for j, (label, vals, kw) in enumerate(series):
        xs = np.arange(len(groups)) + (j - (k - 1) / 2) * width
        for x, (m, lo, hi) in zip(xs, vals, strict=True):
            if not math.isfinite(m):
                continue
            ax.bar(x, m, width=width, yerr=_yerr(m, lo, hi), capsize=2, **kw)
            ax.annotate(
                annotate.format(m),
                (x, m),
                textcoords="offset points",
                xytext=(0, 5),
                ha="center",
                fontsize=6,
            )
        ax.bar(np.nan, np.nan, label=label, **kw)  # legend entry even if all nan
    ax.set_xticks(range(len(groups)), groups)


def _legend_below(fig: Figure, ax) -> None:
    h, lab = ax.get_legend_handles_labels()
    if h:
        fig.legend(h, lab, loc="outside lower center", ncols=min(len(h), 6), fontsize=7)


def _plant_or_raise(store: Store) -> None:
    if not store.has_plant:
        raise NotAvailable(COMM_ONLY)


# ---- the paper's figures -----------------------------------------------------------------------
def fig_ts(store: Store) -> Figure:
    """(a) Fig. ts-time: sampling period T_s(t)."""
    return _time_series(
        store, "ts_s", "sampling period $T_s$ (ms)", "Sampling period (main, nominal)", scale=1e3
    )


def fig_dhat(store: Store) -> Figure:
    """(b) Fig. delay: EWMA delay estimate D_hat(t)."""
    return _time_series(
        store,
        "dhat_s",
        r"delay estimate $\hat D$ (ms)",
        "EWMA delay estimate (main, nominal)",
        scale=1e3,
    )


def fig_jimb(store: Store) -> Figure:
    """(c) Fig. force-imb: force imbalance J_imb(t), per 0.5 s bin maximum."""
    _plant_or_raise(store)
    fig = _time_series(
        store,
        "J_imb_n2",
        r"force imbalance $J_{imb}$ (N$^2$)",
        "Force imbalance, 0.5 s bin maxima (main, nominal)",
        bin_s=0.5,
        how="max",
        plant=True,
    )
    fig.axes[0].set_yscale("symlog", linthresh=1.0)
    return fig


def fig_imb_box(store: Store) -> Figure:
    """(d) Fig. imb-boxplot: normalised per-segment imbalance peaks, pooled over seeds."""
    _plant_or_raise(store)
    df = _need(_main(store), "main nominal")
    data, names = [], []
    for sc in _scenarios(df):
        vals: list[float] = []
        for rid in df[df["scenario"] == sc]["run_id"]:
            js = store.run_json(str(rid)) or {}
            vals += [
                v
                for v in js.get("summary", {}).get("J_imb_peaks_norm", []) or []
                if v is not None and math.isfinite(v)
            ]
        if vals:
            data.append(vals)
            names.append(sc)
    if not data:
        raise NotAvailable(COMM_ONLY)
    fig, (ax,) = _new()
    bp = ax.boxplot(data, patch_artist=True, widths=0.6)
    ax.set_xticks(range(1, len(names) + 1), names)
    for patch, sc in zip(bp["boxes"], names, strict=True):
        s = style.scenario_style(sc)
        patch.set(facecolor=s.color, alpha=0.75, hatch=s.hatch, edgecolor="0.2")
    for med in bp["medians"]:
        med.set(color="white", linewidth=1.5)
    ax.axhline(1.0, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("scenario")
    ax.set_ylabel(r"normalised segment peak $\tilde J_{imb}$ (-)")
    ax.set_title("Per-segment imbalance peaks / mean peak (all seeds)")
    return fig


def fig_ccomm_breakdown(store: Store) -> Figure:
    """(e) Fig. comm-cost:breakdown: C_comm = C_loss + C_delay, stacked."""
    df = _need(_main(store), "main nominal")
    scs = _scenarios(df)
    fig, (ax,) = _new()
    for x, sc in enumerate(scs):
        cl = _stat(store, "C_loss", "main", scenario=sc, profile="nominal")
        cd = _stat(store, "C_delay", "main", scenario=sc, profile="nominal")
        cc = _stat(store, "C_comm", "main", scenario=sc, profile="nominal")
        s = style.scenario_style(sc)
        ax.bar(
            x,
            cl[0],
            color=s.color,
            edgecolor="white",
            hatch=s.hatch,
            label="$C_{loss}$ (solid)" if x == 0 else None,
        )
        ax.bar(
            x,
            cd[0],
            bottom=cl[0],
            color=s.color,
            alpha=0.45,
            edgecolor="white",
            hatch="..",
            label="$C_{delay}$ (light, dotted)" if x == 0 else None,
        )
        ax.errorbar(x, cc[0], yerr=_yerr(*cc), color="0.15", capsize=3, lw=1)
        ax.annotate(
            f"{cc[0]:.3f}", (x, cc[0]), textcoords="offset points", xytext=(8, 4), fontsize=7
        )
    ax.set_xticks(range(len(scs)), scs)
    ax.set_xlabel("scenario")
    ax.set_ylabel("communication cost (-)")
    ax.set_title(r"$C_{comm} = C_{loss} + C_{delay}$ (error bar: 95 % CI of $C_{comm}$)")
    ax.legend(loc="upper left")
    return fig


def _packet_bins(pk: pd.DataFrame, edges: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """alpha * lost fraction + beta * mean delay of the packets generated in each bin."""
    b = np.digitize(pk["gen_time_s"].to_numpy(), edges) - 1
    nb = edges.size - 1
    ok = (b >= 0) & (b < nb)
    status = pk["status"].astype(str).to_numpy()
    lost = (status != "delivered").astype(np.float64)
    d = pk["delay_s"].to_numpy(dtype=np.float64)
    tx = np.isfinite(d)
    n = np.bincount(b[ok], minlength=nb).astype(np.float64)
    nl = np.bincount(b[ok], weights=lost[ok], minlength=nb)
    ntx = np.bincount(b[ok & tx], minlength=nb).astype(np.float64)
    dsum = np.bincount(b[ok & tx], weights=d[ok & tx], minlength=nb)
    with np.errstate(all="ignore"):
        frac = np.where(n > 0, nl / n, np.nan)
        md = np.where(ntx > 0, dsum / ntx, 0.0)
    return alpha * frac + beta * md


def fig_ccomm_time(store: Store, bin_s: float = 2.0) -> Figure:
    """(f) Fig. comm-cost:timeseries: C_comm per 2 s bin, from the packet logs."""
    df = _need(_main(store), "main nominal")
    fig, (ax,) = _new()
    plotted = 0
    for sc in _scenarios(df, paper_only=True):
        rows = []
        for rid in df[df["scenario"] == sc]["run_id"]:
            pk = store.packets(str(rid))
            cfg = store.config(str(rid)) or {}
            if pk is None:
                continue
            met = cfg.get("metrics", {})
            mis = cfg.get("mission", {})
            horizon = float(mis.get("n_segments", 20)) * float(mis.get("segment_s", 10.0))
            edges = np.arange(0.0, horizon + 1e-9, bin_s)
            rows.append(
                _packet_bins(pk, edges, float(met.get("alpha", 0.15)), float(met.get("beta", 0.15)))
            )
        if rows:
            m = min(r.size for r in rows)
            _plot_series(ax, edges[:m] + bin_s / 2, np.vstack([r[:m] for r in rows]), sc)
            plotted += 1
    if not plotted:
        raise NotAvailable("not available: no packet logs in the store")
    _shade(ax, store, df)
    ax.set_xlabel("packet generation time (s)")
    ax.set_ylabel(f"$C_{{comm}}$ per {bin_s:g} s bin (-)")
    ax.set_title(r"Communication cost over time: $\alpha$ loss fraction + $\beta$ mean delay")
    ax.set_ylim(bottom=0)
    _legend_below(fig, ax)
    return fig


def _derived(store: Store, experiment: str, profile: str, scenario: str, fn) -> tuple:
    df = store.select(experiment, profile=profile, scenario=scenario)
    if df.empty:
        return math.nan, math.nan, math.nan
    return mean_ci(fn(df).to_numpy(dtype=np.float64))


def fig_tx(store: Store) -> Figure:
    """(g) Fig. tx-counts: leader transmissions attempted and lost per scenario."""
    df = _need(_main(store), "main nominal")
    scs = _scenarios(df)
    att = [_stat(store, "packets_attempted", "main", scenario=s, profile="nominal") for s in scs]
    lost = [
        _derived(
            store, "main", "nominal", s, lambda d: d["packets_attempted"] - d["packets_delivered"]
        )
        for s in scs
    ]
    fig, (ax,) = _new()
    _grouped(
        ax,
        scs,
        [
            ("attempted", att, {"color": "0.35", "edgecolor": "white"}),
            (
                "lost (erased + late + dropped)",
                lost,
                {"color": "#D55E00", "hatch": "//", "edgecolor": "white"},
            ),
        ],
        annotate="{:.0f}",
    )
    ax.set_xlabel("scenario")
    ax.set_ylabel("leader packets per run (count)")
    ax.set_title("Leader transmissions (mean over seeds, 95 % CI)")
    ax.legend(loc="upper right")
    return fig


def fig_fairness(store: Store) -> Figure:
    """(h) Fig. fairness-metrics: Jain, Gini and CoV of airtime per scenario."""
    df = _need(_main(store), "main nominal")
    scs = _scenarios(df)
    fig, (ax,) = _new()
    mets = [("jain", "Jain $\\mathcal{J}$"), ("gini", "Gini $G$"), ("cov", "CoV")]
    series = []
    for sc in scs:
        vals = [_stat(store, m, "main", scenario=sc, profile="nominal") for m, _ in mets]
        series.append((sc, vals, style.bar_kw(sc)))
    _grouped(ax, [lab for _, lab in mets], series, annotate="{:.2f}")
    ax.set_xlabel("airtime fairness metric")
    ax.set_ylabel("value (-)")
    ax.set_title("Airtime fairness (main, nominal)")
    _legend_below(fig, ax)
    return fig


def fig_overall(store: Store) -> Figure:
    """(i) Fig. overall-metrics: J_combined and packet loss rate per scenario."""
    df = _need(_main(store), "main nominal")
    scs = _scenarios(df)
    fig, (a1, a2) = _new(style.WIDE_IN, ncols=2)
    _bars(a1, store, "J_combined", scs)
    a1.set_ylabel(r"$J_{combined} = J_D + J_{rate} + C_{comm}$ (-)")
    a1.set_title("Combined objective")
    _bars(a2, store, "loss_rate", scs, scale=100, annotate="{:.1f}")
    a2.set_ylabel("packet loss rate (%)")
    a2.set_title("Leader packet loss")
    return fig


def fig_harsh(store: Store) -> Figure:
    """(j) Fig. harsh-comparison: nominal vs harsh loss and J_combined."""
    df = _need(store.select("main"), "main")
    scs = _scenarios(df)
    fig, (a1, a2) = _new(style.WIDE_IN, ncols=2)
    for ax, metric, scale, lab in (
        (a1, "loss_rate", 100, "packet loss rate (%)"),
        (a2, "J_combined", 1, "$J_{combined}$ (-)"),
    ):
        series = []
        for prof in ("nominal", "harsh"):
            vals = [
                tuple(v * scale for v in _stat(store, metric, "main", scenario=s, profile=prof))
                for s in scs
            ]
            kw = {
                "color": "0.25" if prof == "nominal" else "#D55E00",
                "hatch": style.PROFILE_HATCH[prof],
                "edgecolor": "white",
            }
            series.append((prof, vals, kw))
        _grouped(ax, scs, series, annotate="{:.1f}" if scale == 100 else "{:.3f}")
        ax.set_xlabel("scenario")
        ax.set_ylabel(lab)
        ax.legend(title="channel profile", loc="upper left", fontsize=7)
    a1.set_title("Packet loss: nominal vs harsh")
    a2.set_title("Combined objective: nominal vs harsh")
    return fig


SENSITIVITY_PANELS = (
    ("sensitivity_p_loss", "baseline loss probability $p_{loss}$ (-)", 1.0),
    ("sensitivity_t_rot", "rotation period $T_{rot}$ (s)", 1.0),
    ("sensitivity_d_max", "delay deadline $D_{max}$ (s)", 1.0),
    ("sensitivity_kp", "PI gain $K_{p,T_s}$ (-)", 1.0),
)


def _sweep(store: Store, experiment: str, metric: str) -> pd.DataFrame:
    s = store.summary
    rows = s[(s["experiment"] == experiment) & (s["metric"] == metric)]
    return rows.sort_values("param_value")


def fig_sensitivity(store: Store) -> Figure:
    """(k) Fig. sensitivity: J_combined of S2 against four parameters (Jain for T_rot)."""
    fig, axes = _new(style.WIDE_IN, ncols=4)
    found = 0
    s2 = style.line_kw("S2")
    for ax, (exp, xlabel, _) in zip(axes, SENSITIVITY_PANELS, strict=True):
        rows = _sweep(store, exp, "J_combined")
        if rows.empty:
            ax.text(0.5, 0.5, "not in store", ha="center", transform=ax.transAxes)
            ax.set_xlabel(xlabel)
            continue
        found += 1
        x = rows["param_value"].to_numpy(dtype=float)
        m = rows["mean"].to_numpy(dtype=float)
        err = np.vstack([m - rows["ci95_lo"].to_numpy(float), rows["ci95_hi"].to_numpy(float) - m])
        ax.errorbar(
            x,
            m,
            yerr=np.nan_to_num(err),
            marker="o",
            capsize=3,
            color=s2["color"],
            label="$J_{combined}$",
        )
        ax.set_xlabel(xlabel)
        ax.set_ylabel("$J_{combined}$ (-)")
        if exp == "sensitivity_t_rot":
            jr = _sweep(store, exp, "jain")
            if not jr.empty:
                tw = ax.twinx()
                jm = jr["mean"].to_numpy(float)
                jerr = np.vstack(
                    [jm - jr["ci95_lo"].to_numpy(float), jr["ci95_hi"].to_numpy(float) - jm]
                )
                tw.errorbar(
                    jr["param_value"].to_numpy(float),
                    jm,
                    yerr=np.nan_to_num(jerr),
                    marker="s",
                    ls="--",
                    capsize=3,
                    color="#D55E00",
                    label="Jain",
                )
                tw.set_ylabel("Jain index $\\mathcal{J}$ (-)", color="#D55E00")
                tw.set_ylim(0, 1.05)
                tw.grid(False)
                h1, l1 = ax.get_legend_handles_labels()
                h2, l2 = tw.get_legend_handles_labels()
                ax.legend(h1 + h2, l1 + l2, loc="lower right", fontsize=7)
    if not found:
        raise NotAvailable("not available: no sensitivity experiments in the store")
    for ax, t in zip(axes, "abcd", strict=True):
        ax.set_title(f"({t}) S2 sensitivity")
    return fig


def fig_stability(store: Store) -> Figure:
    """(l) Fig. stability: V_ss,mean and V_ss,max, nominal and harsh."""
    _plant_or_raise(store)
    df = _need(store.select("main"), "main")
    scs = _scenarios(df)
    fig, (a1, a2) = _new(style.WIDE_IN, ncols=2)
    any_data = False
    for ax, metric, lab in ((a1, "V_ss_mean", r"$V_{ss,mean}$"), (a2, "V_ss_max", r"$V_{ss,max}$")):
        series = []
        for prof in ("nominal", "harsh"):
            vals = [_stat(store, metric, "main", scenario=s, profile=prof) for s in scs]
            any_data |= any(math.isfinite(v[0]) for v in vals)
            kw = {
                "color": "0.25" if prof == "nominal" else "#D55E00",
                "hatch": style.PROFILE_HATCH[prof],
                "edgecolor": "white",
            }
            series.append((prof, vals, kw))
        _grouped(ax, scs, series, annotate="{:.2g}")
        ax.set_xlabel("scenario")
        ax.set_ylabel(f"{lab} (m$^2$ + m$^2$/s$^2$)")
        ax.set_title(f"Steady-state formation-error energy {lab}")
        ax.legend(
            title="channel profile (absent: comm-only)",
            loc="upper left",
            fontsize=7,
            title_fontsize=7,
        )
    if not any_data:
        raise NotAvailable(COMM_ONLY)
    return fig


# ---- beyond the paper --------------------------------------------------------------------------
def fig_path(store: Store) -> Figure:
    """Payload path in the plane (first seed of each scenario) with the robots' start."""
    _plant_or_raise(store)
    df = _need(_main(store), "main nominal")
    fig, (ax,) = _new((4.8, 4.4))
    plotted = 0
    for sc in _scenarios(df):
        sub = df[df["scenario"] == sc].sort_values("seed")
        tr = store.trace(str(sub["run_id"].iloc[0]), ["payload_x_m", "payload_y_m"])
        if tr is None or "payload_x_m" not in tr:
            continue
        ax.plot(
            tr["payload_x_m"].to_numpy()[::10],
            tr["payload_y_m"].to_numpy()[::10],
            **style.line_kw(sc),
        )
        plotted += 1
    if not plotted:
        raise NotAvailable(COMM_ONLY)
    ax.plot([0], [0], "k+", ms=10, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("payload x (m)")
    ax.set_ylabel("payload y (m)")
    ax.set_title("Payload path (first seed)")
    ax.legend(fontsize=7)
    return fig


def fig_airtime(store: Store, bin_s: float = 1.0) -> Figure:
    """Cumulative airtime per robot over time, mean over seeds, one panel per scenario."""
    df = _need(_main(store), "main nominal")
    scs = _scenarios(df)
    fig, axes = _new(style.WIDE_IN, ncols=len(scs), sharey=True)
    dashes = ["-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1))]
    for ax, sc in zip(axes, scs, strict=True):
        curves, n_rob, edges = [], 0, None
        for rid in df[df["scenario"] == sc]["run_id"]:
            pk = store.packets(str(rid))
            cfg = store.config(str(rid)) or {}
            if pk is None:
                continue
            slot = float(cfg.get("tdma", {}).get("slot_s", 0.004))
            n_rob = int(cfg.get("n_robots", pk["sender"].max() + 1))
            mis = cfg.get("mission", {})
            horizon = float(mis.get("n_segments", 20)) * float(mis.get("segment_s", 10.0))
            edges = np.arange(0.0, horizon + 1e-9, bin_s)
            tx = pk[pk["status"].astype(str) != "dropped"]
            b = np.clip(np.digitize(tx["gen_time_s"].to_numpy(), edges) - 1, 0, edges.size - 2)
            snd = tx["sender"].to_numpy()
            per = np.zeros((n_rob, edges.size - 1))
            np.add.at(per, (snd, b), slot)
            curves.append(np.cumsum(per, axis=1))
        if not curves:
            continue
        arr = np.stack(curves)  # (runs, robots, bins)
        c = style.scenario_style(sc).color
        for i in range(n_rob):
            ax.plot(
                edges[1:],
                arr[:, i, :].mean(axis=0),
                color=c,
                ls=dashes[i % len(dashes)],
                label=f"robot {i + 1}",
            )
        ax.set_title(sc)
        ax.set_xlabel("time t (s)")
    axes[0].set_ylabel("cumulative airtime (s)")
    axes[0].legend(fontsize=7)
    return fig


def _thin(v: np.ndarray, k: int = 2000) -> np.ndarray:
    """At most ``k`` evenly spaced quantiles of ``v`` (keeps the violin's shape, bounds the
    kernel-density cost)."""
    v = v[np.isfinite(v)]
    return v if v.size <= k else np.quantile(v, np.linspace(0.0, 1.0, k))


def fig_delay_phase(store: Store) -> Figure:
    """Delay distribution of transmitted packets per channel phase (violins, all seeds)."""
    df = _need(_main(store), "main nominal")
    scs = _scenarios(df, paper_only=True)
    phases, horizon = _phases(store, df)
    spans = _phase_spans(phases, horizon) or [(0.0, horizon, {"name": "all"})]
    fig, (ax,) = _new()
    k = len(scs)
    width = 0.8 / max(k, 1)
    any_data = False
    for j, sc in enumerate(scs):
        per_phase: list[list[np.ndarray]] = [[] for _ in spans]
        for rid in df[df["scenario"] == sc]["run_id"]:
            pk = store.packets(str(rid))
            if pk is None:
                continue
            g = pk["gen_time_s"].to_numpy()
            d = pk["delay_s"].to_numpy(dtype=float)
            for p, (t0, t1, _) in enumerate(spans):
                sel = (g >= t0) & (g < t1) & np.isfinite(d)
                per_phase[p].append(d[sel])
        data = [_thin(np.concatenate(x) * 1e3) if x else np.array([]) for x in per_phase]
        pos = [p + (j - (k - 1) / 2) * width for p in range(len(spans))]
        keep = [(q, v) for q, v in zip(pos, data, strict=True) if v.size > 1]
        if not keep:
            continue
        any_data = True
        vp = ax.violinplot(
            [v for _, v in keep],
            positions=[q for q, _ in keep],
            widths=width,
            showmedians=True,
            showextrema=False,
        )
        s = style.scenario_style(sc)
        for body in vp["bodies"]:
            body.set(facecolor=s.color, edgecolor="0.2", alpha=0.7, hatch=s.hatch)
        vp["cmedians"].set_color("0.1")
        ax.bar(np.nan, np.nan, label=sc, **style.bar_kw(sc))
    if not any_data:
        raise NotAvailable("not available: no packet logs in the store")
    dmax = None
    cfg = store.config(str(df["run_id"].iloc[0])) or {}
    dmax = cfg.get("channel", {}).get("d_max_s")
    if dmax:
        ax.axhline(float(dmax) * 1e3, color="0.3", ls=":", lw=1, label="$D_{max}$")
    ax.set_xticks(
        range(len(spans)),
        [f"{ph.get('name') or 'phase'}\n[{t0:g}, {t1:g}) s" for t0, t1, ph in spans],
    )
    ax.set_xlabel("channel phase (by packet generation time)")
    ax.set_ylabel("end-to-end delay D (ms)")
    ax.set_title("Delay distribution per phase (all seeds)")
    _legend_below(fig, ax)
    return fig


def fig_scalability(store: Store) -> Figure:
    """Scalability, N = 4, 8, 12: S2 (random rotation) against S2-RR (round-robin)."""
    s = store.summary
    sub = s[s["experiment"] == "scalability"]
    if sub.empty:
        raise NotAvailable("not available: no scalability experiment in the store")
    mets = [
        ("loss_rate", "loss rate (%)", 100),
        ("jain", "Jain $\\mathcal{J}$ (-)", 1),
        ("gini", "Gini $G$ (-)", 1),
        ("V_ss_mean", "$V_{ss,mean}$", 1),
    ]
    fig, axes = _new(style.WIDE_IN, ncols=4)
    for ax, (m, lab, scale) in zip(axes, mets, strict=True):
        rows = sub[sub["metric"] == m]
        for sc in style.order_scenarios(rows["scenario"].unique()):
            r = rows[rows["scenario"] == sc].sort_values("n_robots")
            y = r["mean"].to_numpy(float) * scale
            if not np.isfinite(y).any():
                continue
            err = np.vstack(
                [y - r["ci95_lo"].to_numpy(float) * scale, r["ci95_hi"].to_numpy(float) * scale - y]
            )
            ax.errorbar(
                r["n_robots"].to_numpy(int),
                y,
                yerr=np.nan_to_num(err),
                marker=style.scenario_style(sc).marker,
                capsize=3,
                **style.line_kw(sc),
            )
        if not ax.lines:
            ax.text(0.5, 0.5, COMM_ONLY, ha="center", transform=ax.transAxes, fontsize=7)
        ax.set_xlabel("team size N")
        ax.set_ylabel(lab)
        ax.set_xticks([4, 8, 12])
    axes[0].legend(fontsize=7)
    axes[0].set_title("Scalability: random vs round-robin rotation", loc="left")
    return fig


FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec("ts_time", "Sampling period T_s(t)", "Fig. ts-time (§V-A)", fig_ts),
    FigureSpec("delay", "Delay estimate D_hat(t)", "Fig. delay (§V-B)", fig_dhat),
    FigureSpec("force_imb", "Force imbalance J_imb(t)", "Fig. force-imb (§V-B)", fig_jimb),
    FigureSpec("imb_boxplot", "Normalised imbalance peaks", "Fig. imb-boxplot (§V-B)", fig_imb_box),
    FigureSpec(
        "comm_cost_breakdown", "C_comm breakdown", "Fig. comm-cost (a) (§V-C)", fig_ccomm_breakdown
    ),
    FigureSpec("comm_cost_time", "C_comm over time", "Fig. comm-cost (b) (§V-C)", fig_ccomm_time),
    FigureSpec("tx_counts", "Leader transmissions", "Fig. tx-counts (§V-D)", fig_tx),
    FigureSpec("fairness", "Airtime fairness", "Fig. fairness-metrics (§V-D)", fig_fairness),
    FigureSpec("overall", "J_combined and loss rate", "Fig. overall-metrics (§V-E)", fig_overall),
    FigureSpec("harsh", "Nominal vs harsh", "Fig. harsh-comparison (§V-H)", fig_harsh),
    FigureSpec("sensitivity", "Sensitivity of S2", "Fig. sensitivity (§V-I)", fig_sensitivity),
    FigureSpec("stability", "Stability V_ss", "Fig. stability (§V-J)", fig_stability),
    FigureSpec("payload_path", "Payload path", "beyond the paper", fig_path),
    FigureSpec("airtime", "Cumulative airtime per robot", "beyond the paper", fig_airtime),
    FigureSpec("delay_phase", "Delay per channel phase", "beyond the paper", fig_delay_phase),
    FigureSpec(
        "scalability", "Scalability (S2 vs S2-RR)", "Table scalability (§V-G)", fig_scalability
    ),
)


def save(fig: Figure, out_dir: Path, name: str) -> tuple[Path, Path]:
    """Write ``name.png`` and ``name.pdf`` (vector) under ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    png, pdf = out_dir / f"{name}.png", out_dir / f"{name}.pdf"
    with style.figure_style():
        fig.savefig(png, dpi=style.DPI)
        fig.savefig(pdf)
    return png, pdf


def render(spec: FigureSpec, store: Store) -> Figure:
    """Build one figure under the report style."""
    with style.figure_style():
        return spec.fn(store)
