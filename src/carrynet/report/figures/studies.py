"""Figures of the studies beyond the paper (``carrynet study NAME``), each from the store's
summary: means with 95 % intervals over the seeds. A figure whose study is not in the store is
not available (and the report leaves it out)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from carrynet.report import style
from carrynet.report.figures.common import NotAvailable, ci_errors, new_figure
from carrynet.store.reader import StoreReader

BURST_PANELS = (
    ("loss_rate", "loss rate (-)", 1.0),
    ("mean_dhat_s", "mean $\\hat D$ (ms)", 1e3),
    ("mean_ts_s", "mean $T_s$ (ms)", 1e3),
    ("J_imb_mean", "mean $J_{imb}$ (N$^2$)", 1.0),
    ("V_ss_mean", "$V_{ss,mean}$ (-)", 1.0),
    ("J_combined", "$J_{combined}$ (-)", 1.0),
)


def rows(store: StoreReader, experiment: str, metric: str) -> pd.DataFrame:
    """Summary rows of ``metric`` in ``experiment``, sorted by the swept value."""
    s = store.summary
    out = s[(s["experiment"] == experiment) & (s["metric"] == metric)]
    return out.sort_values("param_value", na_position="first")


def _need(store: StoreReader, experiment: str, study: str | None = None) -> None:
    if not (store.summary["experiment"] == experiment).any():
        name = study or experiment.split("_")[0]
        raise NotAvailable(f"not available: run carrynet study {name}")


def fig_burst(store: StoreReader) -> Figure:
    """Bursty loss at equal mean loss: S0, S1 and S2 against the mean burst length of
    Gilbert-Elliott erasure; Bernoulli (independent loss) at burst 1 as open markers."""
    _need(store, "burst_S0")
    fig, axes = new_figure(style.WIDE_IN, ncols=3, nrows=2)
    for ax, (metric, label, scale) in zip(axes, BURST_PANELS, strict=True):
        for sc in ("S0", "S1", "S2"):
            r = rows(store, f"burst_{sc}", metric)
            if r.empty:
                continue
            ge, be = r[r["cell"] != "bernoulli"], r[r["cell"] == "bernoulli"]
            m, err = ci_errors(ge, scale)
            kw = style.line_kw(sc)
            ax.errorbar(ge["param_value"].to_numpy(float), m, yerr=err, marker="o", capsize=3,
                        **kw)  # fmt: skip
            if not be.empty:
                mb, eb = ci_errors(be, scale)
                ax.errorbar([1.0], mb, yerr=eb, marker="o", mfc="white", color=kw["color"],
                            capsize=3, ls="none")  # fmt: skip
        ax.set_xscale("log")
        ax.set_xticks([1, 2, 5, 10], labels=["1", "2", "5", "10"])
        ax.set_xlabel("mean burst (packets)")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=7)
    return fig


def fig_handover(store: StoreReader) -> Figure:
    """The rotation trade-off the paper leaves out: airtime fairness (Jain) against loss for
    S2 with negotiated slot handover, one curve per handover cost, T_rot from 2.5 to 40 s."""
    _need(store, "handover")
    jain, loss = rows(store, "handover", "jain"), rows(store, "handover", "loss_rate")
    fig, axes = new_figure(style.COLUMN_IN)
    ax = axes[0]
    frames = jain["cell"].str.extract(r"handover_frames=(\d+)")[0].astype(int)
    trot = jain["cell"].str.extract(r"t_rot_s=([\d.]+)")[0].astype(float)
    lossi = loss.set_index("cell").loc[jain["cell"]]
    colors = ("#0072B2", "#009E73", "#E69F00", "#D55E00")
    for k, f in enumerate(sorted(frames.unique())):
        sel = (frames == f).to_numpy()
        order = np.argsort(trot[sel].to_numpy())
        x = lossi["mean"].to_numpy()[sel][order]
        y = jain["mean"].to_numpy()[sel][order]
        ax.plot(x, y, marker="o", color=colors[k % 4], label=f"{f} frames")
        for xi, yi, t in zip(x, y, trot[sel].to_numpy()[order], strict=True):
            ax.annotate(f"{t:g}", (xi, yi), fontsize=6, xytext=(2, 2), textcoords="offset points")
    ax.set_xlabel("loss rate (-)")
    ax.set_ylabel("Jain index (-)")
    ax.legend(fontsize=7, title="handover cost (labels: $T_{rot}$ s)", title_fontsize=7)
    return fig


def fig_clock(store: StoreReader) -> Figure:
    """Loss of S0 against the clock offset's standard deviation, the guard interval marked."""
    _need(store, "clock")
    r = rows(store, "clock", "loss_rate")
    fig, axes = new_figure(style.COLUMN_IN)
    ax = axes[0]
    m, err = ci_errors(r)
    ax.errorbar(r["param_value"].to_numpy(float) * 1e3, m, yerr=err, marker="o", capsize=3,
                **style.line_kw("S0"))  # fmt: skip
    ax.axvline(1.0, color="0.4", ls=":", label="guard $T_g$ = 1 ms")
    ax.set_xlabel("clock offset $\\sigma$ (ms)")
    ax.set_ylabel("loss rate (-)")
    ax.legend(fontsize=7)
    return fig


def fig_oracle(store: StoreReader) -> Figure:
    """J_combined of S0, S1 (FF+PI), S2 and the oracle schedule, nominal and harsh."""
    _need(store, "oracle")
    r = rows(store, "oracle", "J_combined")
    fig, axes = new_figure(style.COLUMN_IN)
    ax = axes[0]
    names = ("S0", "S1", "S2", "oracle")
    for k, profile in enumerate(("nominal", "harsh")):
        sub = r.set_index("cell").reindex([f"{n}/{profile}" for n in names]).dropna(how="all")
        m, err = ci_errors(sub.reset_index())
        x = np.arange(len(sub)) + 0.38 * k
        ax.bar(x, m, 0.36, yerr=err, capsize=3, label=profile,
               color=("#0072B2", "#D55E00")[k])  # fmt: skip
        ax.set_xticks(np.arange(len(sub)) + 0.19, [c.split("/")[0] for c in sub.index])
    ax.set_ylabel("$J_{combined}$ (-)")
    ax.legend(fontsize=7)
    return fig


#: The paper's S1 -> S2 differences (§V-D, §V-E): loss 11.1 % -> 13.3 % (+2.2 points), and
#: "S2 transmits 15 % fewer packets" (read as against S1; the text does not say).
PAPER_S2_LOSS_POINTS = 2.2
PAPER_S2_PACKETS_PCT = -15.0
HANDOVER_CELLS = ("S2/shared", "S2/per_robot", "S2/reset")


def handover_state_rows(store: StoreReader) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """For the loss (points) and the packets (%) of S2 under each handover reading against S1:
    the paired mean differences ``(3,)`` and their 95 % error bars ``(2, 3)``; packets as a
    percentage of S1's mean."""
    out = {}
    for metric, key in (("loss_rate", "loss"), ("packets_attempted", "packets")):
        r = rows(store, "handover_state", metric).set_index("cell")
        scale = 100.0 if key == "loss" else 100.0 / float(r.loc["S1", "mean"])
        sub = r.reindex(list(HANDOVER_CELLS))
        m = sub["diff_mean"].to_numpy(float) * scale
        err = np.vstack([m - sub["diff_ci95_lo"].to_numpy(float) * scale,
                         sub["diff_ci95_hi"].to_numpy(float) * scale - m])  # fmt: skip
        out[key] = (m, np.nan_to_num(err))
    return out


def fig_handover_state(store: StoreReader) -> Figure:
    """S2 against S1 under the three readings of the controller state at a change of leader
    (``leadership.handover``): loss (points) and packets sent (%), paired by seed, with the
    paper's S1 -> S2 differences as dashed lines."""
    _need(store, "handover_state", "handover_state")
    data = handover_state_rows(store)
    fig, axes = new_figure(style.WIDE_IN, ncols=2)
    x = np.arange(len(HANDOVER_CELLS))
    labels = [c.split("/")[1] for c in HANDOVER_CELLS]
    colors = ("#0072B2", "#009E73", "#D55E00")
    for ax, key, paper, ylabel in (
        (axes[0], "loss", PAPER_S2_LOSS_POINTS, "loss, S2 $-$ S1 (points)"),
        (axes[1], "packets", PAPER_S2_PACKETS_PCT, "packets sent, S2 vs S1 (%)"),
    ):
        m, err = data[key]
        ax.bar(x, m, 0.6, yerr=err, capsize=3, color=colors)
        for xi, mi in zip(x, m, strict=True):
            ax.annotate(f"{mi:+.1f}", (xi, mi), fontsize=7, ha="center",
                        xytext=(0, 3 if mi >= 0 else -9), textcoords="offset points")  # fmt: skip
        ax.axhline(paper, color="0.3", ls="--", lw=1, label=f"paper {paper:+g}")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_xticks(x, labels)
        ax.set_xlabel("leadership.handover")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7)
    return fig


#: The event study's panels: metric, axis label, scale.
EVENT_PANELS = (
    ("packets_attempted", "packets sent (-)", 1.0),
    ("loss_rate", "loss rate (-)", 1.0),
    ("J_combined", "$J_{combined}$ (-)", 1.0),
    ("J_imb_mean", "mean $J_{imb}$ (N$^2$)", 1.0),
    ("J_imb_switch_area", "$J_{imb}$ area after a switch (N$^2$ s)", 1.0),
    ("switch_lag_s", "switch lag (ms)", 1e3),
    ("V_ss_mean", "$V_{ss,mean}$ (-)", 1.0),
)
EVENT_CELLS = ("S0", "S1", "event")


def fig_event(store: StoreReader) -> Figure:
    """Event-triggered sampling against FF+PI (S1) and the fixed period (S0), with the plant:
    packets, loss, J_combined, J_imb (mean and area after each direction switch), the time
    until every robot applies a new command, and V_ss; means with 95 % intervals."""
    _need(store, "event", "event")
    fig, axes = new_figure(style.WIDE_IN, ncols=4, nrows=2)
    colors = ("#0072B2", "#009E73", "#D55E00")
    for ax, (metric, label, scale) in zip(axes, EVENT_PANELS, strict=False):
        r = rows(store, "event", metric).set_index("cell").reindex(list(EVENT_CELLS))
        m, err = ci_errors(r.reset_index(), scale)
        ax.bar(np.arange(len(EVENT_CELLS)), m, 0.6, yerr=err, capsize=3, color=colors)
        ax.set_xticks(np.arange(len(EVENT_CELLS)), ["S0", "S1", "event"])
        ax.set_ylabel(label, fontsize=7)
    axes[-1].set_axis_off()
    return fig
