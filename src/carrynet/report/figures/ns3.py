"""Figures of the ns-3 validation study (``carrynet study ns3``): the delay CDFs of the
parametric model and of ns-3 per phase, the per-phase statistics with their 95 % intervals, and
the sampling period T_s(t), each for S0, S1, S2 and the Baseline under each comparison: the
paper's profiles against their ns-3 counterparts, and ``edge-ns3`` (when the store has it)
against the parametric ``nominal`` whose windows it shares."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from carrynet.report.figures.common import NotAvailable, band, ci_errors, new_figure
from carrynet.report.ns3 import COMPARISONS, PROFILES, RECEIVED, SCENARIOS, phase_names
from carrynet.report.ns3_receivers import phase_windows
from carrynet.store.reader import StoreReader

#: Line style of each simulator; colour of each phase (Okabe-Ito, greyscale-distinct).
SIM_STYLE = {"parametric": {"ls": "-"}, "ns3": {"ls": "--"}}
SIM_COLOR = {"parametric": "#0072B2", "ns3": "#D55E00"}
PHASE_COLORS = ("#009E73", "#D55E00", "#0072B2", "#CC79A7", "#E69F00")
PHASE_PANELS = (
    ("loss_rate", "loss (-)", 1.0),
    ("mean_delay_s", "mean delay (ms)", 1e3),
    ("p95_delay_s", "p95 delay (ms)", 1e3),
    ("J_combined", "$J_{combined}$ (-)", 1.0),
    ("mean_ts_s", "mean $T_s$ (ms)", 1e3),
)


def _experiments(store: StoreReader) -> list[str]:
    have = set(store.summary["experiment"])
    out = [sc for sc in SCENARIOS if f"ns3_{sc}" in have]
    if not out:
        raise NotAvailable("not available: run carrynet study ns3")
    return out


def comparisons(store: StoreReader) -> list[tuple[str, str]]:
    """The ``(label, ref)`` comparisons the figures show: the ns-3 cell ``<label>/ns3``
    against the parametric ``<ref>/parametric`` (:data:`carrynet.report.ns3.COMPARISONS`);
    the paper's profiles always, an extra one (``edge``) when the store has its ns-3 cells."""
    cells = set(store.summary["cell"])
    return [(lab, ref) for lab, ref in COMPARISONS if lab in PROFILES or f"{lab}/ns3" in cells]


def _cell(sim: str, label: str, ref: str) -> str:
    """The cell of ``sim`` in the comparison ``(label, ref)``."""
    return f"{ref}/parametric" if sim == "parametric" else f"{label}/ns3"


def _title(sc: str, label: str, ref: str) -> str:
    return f"{sc}, {label}" if label == ref else f"{sc}, {label}-ns3 vs {ref}"


def received_delays_s(pk, t0: float, t1: float) -> np.ndarray:
    """Delays (s) of the (packet, follower) pairs received of the packets generated in
    ``[t0, t1)``: the per-robot columns ``r{i}_status``/``r{i}_delay_s`` where the log has
    them, else the packet's one fate (the parametric model)."""
    g = pk["gen_time_s"].to_numpy()
    sel = (g >= t0) & (g < t1)
    cols = [c[: -len("_status")] for c in pk.columns if c.startswith("r") and c.endswith("_status")]
    if cols:
        st = pk.loc[sel, [f"{c}_status" for c in cols]].astype(str).to_numpy()
        d = pk.loc[sel, [f"{c}_delay_s" for c in cols]].to_numpy(dtype=np.float64)
        return d[np.isin(st, RECEIVED)]
    st = pk.loc[sel, "status"].astype(str).to_numpy()
    return pk.loc[sel, "delay_s"].to_numpy(dtype=np.float64)[np.isin(st, RECEIVED)]


def _windows(store: StoreReader, experiment: str, cell: str) -> list[tuple[str, float, float]]:
    runs = store.select(experiment, cell=cell)
    return [] if runs.empty else phase_windows(store, str(runs["run_id"].iloc[0]))


def fig_ns3_cdf(store: StoreReader) -> Figure:
    """Delay CDFs of the received (packet, follower) pairs, all seeds, per phase (colour):
    the parametric model (solid) against ns-3 (dashed); rows the comparisons, columns the
    scenarios; delay on a log axis."""
    scs, comps = _experiments(store), comparisons(store)
    fig, axes = new_figure((3.2 * len(scs), 2.8 * len(comps)), ncols=len(scs), nrows=len(comps))
    for r, (label, ref) in enumerate(comps):
        for c, sc in enumerate(scs):
            ax = axes[r * len(scs) + c]
            exp = f"ns3_{sc}"
            for sim in ("parametric", "ns3"):
                cell = _cell(sim, label, ref)
                ids = store.select(exp, cell=cell)["run_id"]
                for k, (name, t0, t1) in enumerate(_windows(store, exp, cell)):
                    parts = [received_delays_s(pk, t0, t1) for pk in
                             (store.packets(str(i)) for i in ids) if pk is not None]  # fmt: skip
                    d = np.sort(np.concatenate(parts)) if parts else np.array([])
                    if d.size == 0:
                        continue
                    y = np.arange(1, d.size + 1) / d.size
                    ax.plot(np.maximum(d, 1e-5) * 1e3, y, color=PHASE_COLORS[k % 5], lw=1.1,
                            label=f"{name}, {sim}", **SIM_STYLE[sim])  # fmt: skip
            ax.set_xscale("log")
            ax.set_title(_title(sc, label, ref), fontsize=8)
            ax.set_xlabel("delay (ms)", fontsize=7)
            ax.set_ylabel("CDF", fontsize=7)
            ax.tick_params(labelsize=6)
    h, lab = axes[0].get_legend_handles_labels()
    if h:
        fig.legend(h, lab, loc="outside lower center", ncols=min(len(h), 6), fontsize=7)
    return fig


def fig_ns3_phases(store: StoreReader) -> Figure:
    """Per phase, the parametric model (blue) against ns-3 (orange): loss, mean and p95 delay,
    J_combined and the mean T_s, means with 95 % intervals over the seeds; rows the metrics,
    columns the scenarios; each panel's groups are the phases of each comparison."""
    scs, comps = _experiments(store), comparisons(store)
    s = store.summary
    fig, axes = new_figure((3.2 * len(scs), 9.0), ncols=len(scs), nrows=len(PHASE_PANELS))
    for c, sc in enumerate(scs):
        exp = f"ns3_{sc}"
        phases = phase_names(s, exp)
        groups = [(comp, ph) for comp in comps for ph in phases]
        x = np.arange(len(groups))
        for r, (metric, label, scale) in enumerate(PHASE_PANELS):
            ax = axes[r * len(scs) + c]
            for k, sim in enumerate(("parametric", "ns3")):
                rows = [s[(s["experiment"] == exp) & (s["cell"] == _cell(sim, *comp))
                          & (s["metric"] == f"{metric}@{ph}")] for comp, ph in groups]  # fmt: skip
                have = [i for i, rr in enumerate(rows) if not rr.empty]
                if not have:
                    continue
                m, err = ci_errors(pd.concat([rows[i] for i in have]), scale)
                ax.bar(x[have] + (k - 0.5) * 0.38, m, 0.38, yerr=err, capsize=2,
                       color=SIM_COLOR[sim], label=sim)  # fmt: skip
            ax.set_xticks(x, [f"{comp[0][:3]}\n{ph[:4]}" for comp, ph in groups], fontsize=6)
            ax.set_ylabel(label, fontsize=7)
            ax.tick_params(axis="y", labelsize=6)
            if r == 0:
                ax.set_title(sc, fontsize=8)
    h, lab = axes[0].get_legend_handles_labels()
    if h:
        fig.legend(h, lab, loc="outside lower center", ncols=2, fontsize=7)
    return fig


def fig_ns3_ts(store: StoreReader) -> Figure:
    """The sampling period T_s(t), mean over seeds with its 95 % band (1 s bins), of the
    parametric model against ns-3; rows the comparisons, columns the scenarios."""
    scs, comps = _experiments(store), comparisons(store)
    fig, axes = new_figure((3.2 * len(scs), 2.5 * len(comps)), ncols=len(scs), nrows=len(comps))
    for r, (label, ref) in enumerate(comps):
        for c, sc in enumerate(scs):
            ax = axes[r * len(scs) + c]
            for sim in ("parametric", "ns3"):
                ids = store.select(f"ns3_{sc}", cell=_cell(sim, label, ref))["run_id"]
                rows, t_ref = [], None
                for rid in ids:
                    se = store.series(str(rid))
                    if se is None or "ts_s" not in se:
                        continue
                    t, v = se["time_s"].to_numpy(), se["ts_s"].to_numpy(dtype=np.float64)
                    n = (v.size // 10) * 10
                    rows.append(v[:n].reshape(-1, 10).mean(axis=1))
                    t_ref = t[:n:10] + 0.5 if t_ref is None else t_ref
                if not rows:
                    continue
                k = min(x.size for x in rows)
                mean, lo, hi = band(np.vstack([x[:k] for x in rows]) * 1e3)
                ax.plot(t_ref[:k], mean, color=SIM_COLOR[sim], label=sim, **SIM_STYLE[sim])
                if len(rows) > 1:
                    ax.fill_between(t_ref[:k], lo, hi, color=SIM_COLOR[sim], alpha=0.18, lw=0)
            ax.set_title(_title(sc, label, ref), fontsize=8)
            ax.set_xlabel("time t (s)", fontsize=7)
            ax.set_ylabel("$T_s$ (ms)", fontsize=7)
            ax.tick_params(labelsize=6)
    h, lab = axes[0].get_legend_handles_labels()
    if h:
        fig.legend(h, lab, loc="outside lower center", ncols=2, fontsize=7)
    return fig
