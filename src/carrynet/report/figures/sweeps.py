"""Figures of parameter sweeps: the sensitivity of S2 to four parameters and the scalability in
the team size N (S2 against S2-RR), each a line of means with 95 % error bars."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from carrynet.report import style
from carrynet.report.figures.common import COMM_ONLY, NotAvailable, ci_errors, na_panel, new_figure
from carrynet.report.figures.paper import PAPER_LABEL, mark_paper, paper_points
from carrynet.store.reader import StoreReader

SENSITIVITY_PANELS = (
    ("sens_p_loss", "baseline loss probability $p_{loss}$ (-)", 1.0),
    ("sens_t_rot", "rotation period $T_{rot}$ (s)", 1.0),
    ("sens_d_max", "delay deadline $D_{max}$ (s)", 1.0),
    ("sens_kp", "PI gain $K_{p,T_s}$ (-)", 1.0),
)


def _sweep(store: StoreReader, experiment: str, metric: str) -> pd.DataFrame:
    s = store.summary
    rows = s[(s["experiment"] == experiment) & (s["metric"] == metric)]
    return rows.sort_values("param_value")


def _jain_twin(ax, store: StoreReader, experiment: str) -> None:
    """Jain's index of the sweep on a right-hand axis, one legend for both."""
    jr = _sweep(store, experiment, "jain")
    if jr.empty:
        return
    tw = ax.twinx()
    jm, jerr = ci_errors(jr)
    tw.errorbar(
        jr["param_value"].to_numpy(float),
        jm,
        yerr=jerr,
        marker="s",
        ls="--",
        capsize=3,
        color="#D55E00",
        label="Jain",
    )
    mark_paper(tw, paper_points(experiment=experiment, metric="jain", x="param_value",
                                scenario="S2"), label=f"Jain, {PAPER_LABEL}", color="#D55E00",
               mec="black")  # fmt: skip
    tw.set_ylabel("Jain index $\\mathcal{J}$ (-)", color="#D55E00")
    tw.set_ylim(0, 1.05)
    tw.grid(False)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = tw.get_legend_handles_labels()
    # below the panels, never over the data
    ax.figure.legend(h1 + h2, l1 + l2, loc="outside lower center", ncols=4, fontsize=7)


def fig_sensitivity(store: StoreReader) -> Figure:
    """How S2's combined objective moves with four parameters, one at a time (mean over seeds,
    95 % interval; stars: the paper; Jain's index on the right axis for T_rot)."""
    fig, axes = new_figure(style.WIDE_IN, ncols=4)
    found = 0
    s2 = style.line_kw("S2")
    for ax, (exp, xlabel, _) in zip(axes, SENSITIVITY_PANELS, strict=True):
        rows = _sweep(store, exp, "J_combined")
        if rows.empty:
            na_panel(ax, "not in store")
            ax.set_xlabel(xlabel)
            continue
        found += 1
        m, err = ci_errors(rows)
        ax.errorbar(
            rows["param_value"].to_numpy(dtype=float),
            m,
            yerr=err,
            marker="o",
            capsize=3,
            color=s2["color"],
            label="$J_{combined}$",
        )
        mark_paper(ax, paper_points(experiment=exp, metric="J_combined", x="param_value",
                                    scenario="S2"))  # fmt: skip
        ax.set_xlabel(xlabel)
        ax.set_ylabel("$J_{combined}$ (-)")
        if exp == "sens_t_rot":
            _jain_twin(ax, store, exp)
    if not found:
        raise NotAvailable("not available: no sensitivity experiments in the store")
    for ax, t in zip(axes, "abcd", strict=True):
        ax.set_title(f"({t}) S2 sensitivity")
    return fig


def fig_scalability(store: StoreReader) -> Figure:
    """Loss, fairness and formation error as the team grows to 8 and 12 robots: random
    rotation (S2) against round-robin (S2-RR), mean over seeds with 95 % intervals; stars: the
    paper's S2."""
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
    fig, axes = new_figure(style.WIDE_IN, ncols=4)
    for ax, (m, lab, scale) in zip(axes, mets, strict=True):
        rows = sub[sub["metric"] == m]
        for sc in style.order_scenarios(rows["scenario"].unique()):
            r = rows[rows["scenario"] == sc].sort_values("n_robots")
            y, err = ci_errors(r, scale)
            if not np.isfinite(y).any():
                continue
            ax.errorbar(
                r["n_robots"].to_numpy(int),
                y,
                yerr=err,
                marker=style.scenario_style(sc).marker,
                capsize=3,
                **style.line_kw(sc),
            )
        if not ax.lines:
            na_panel(ax, COMM_ONLY, fontsize=7)
        mark_paper(ax, paper_points(experiment="scalability", metric=m, x="n_robots",
                                    scale=scale, scenario="S2"))  # fmt: skip
        if m == "V_ss_mean" and len(ax.containers) > 1:  # carrynet's and the paper's: decades
            ax.set_yscale("log")
            lab += ", log scale"
        ax.set_xlabel("team size N")
        ax.set_ylabel(lab)
        ax.set_xticks([4, 8, 12])
    axes[0].legend(fontsize=7)
    axes[0].set_title("Scalability: random vs round-robin rotation", loc="left")
    return fig
