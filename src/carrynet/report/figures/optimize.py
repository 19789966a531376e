"""The figures of an optimisation store (``carrynet optimize``), from its tables only:

- ``front_<a>_<b>``: the trials in the plane of two objectives (every complete trial grey, the
  Pareto front coloured by the first parameter or in blue, each with its 95 % intervals), with
  the paper's designs S0, S1, S2 and S2-RR marked in their report colours;
- ``importances``: each parameter's importance per objective (and for reaching the front).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from carrynet.report import style
from carrynet.report.figures.common import NotAvailable, new_figure

PARAM_PREFIX = "param."


def _err(df: pd.DataFrame, m: str) -> np.ndarray:
    lo = (df[m] - df[f"{m}_ci95_lo"]).to_numpy(dtype=float)
    hi = (df[f"{m}_ci95_hi"] - df[m]).to_numpy(dtype=float)
    return np.nan_to_num(np.vstack([lo, hi]), nan=0.0)


def front_pairs(objectives: list[tuple[str, str]]) -> list[tuple[int, int]]:
    """The pairs of objectives drawn (every pair; one objective: none)."""
    return list(itertools.combinations(range(len(objectives)), 2))


def front_figure(
    trials: pd.DataFrame,
    pareto: pd.DataFrame,
    references: pd.DataFrame,
    objectives: list[tuple[str, str]],
    pair: tuple[int, int],
) -> Figure:
    """The trials and the front in the plane of ``objectives[pair[0]]`` (x) and
    ``objectives[pair[1]]`` (y); ``objectives`` is ``[(metric, direction)]``."""
    (mx, dx), (my, dy) = objectives[pair[0]], objectives[pair[1]]
    done = trials[trials["state"] == "COMPLETE"]
    if done.empty:
        raise NotAvailable("not available: no complete trial")
    fig, (ax,) = new_figure(size=(6.4, 4.4))
    ax.scatter(done[mx], done[my], s=14, color="0.75", label="trials", zorder=2)
    if len(pareto):
        ax.errorbar(
            pareto[mx],
            pareto[my],
            xerr=_err(pareto, mx),
            yerr=_err(pareto, my),
            fmt="o",
            ms=5,
            color="#0072B2",
            ecolor="#0072B2",
            elinewidth=0.8,
            capsize=2,
            label="Pareto front (95 % CI)",
            zorder=3,
        )
        for _, r in pareto.iterrows():
            ax.annotate(
                str(int(r["number"])),
                (r[mx], r[my]),
                fontsize=6,
                xytext=(3, 3),
                textcoords="offset points",
                color="#0072B2",
            )
    for _, r in references.iterrows():
        if r.get("status") != "ok" or not all(math.isfinite(float(r[m])) for m in (mx, my)):
            continue
        st = style.scenario_style(str(r["scenario"]))
        ax.errorbar(
            [r[mx]],
            [r[my]],
            xerr=_err(pd.DataFrame([r]), mx),
            yerr=_err(pd.DataFrame([r]), my),
            fmt=st.marker,
            ms=8,
            mfc="white",
            mec=st.color,
            ecolor=st.color,
            mew=1.6,
            capsize=2,
            zorder=4,
            label=f"paper's {r['scenario']}",
        )
    ax.set_xlabel(f"{mx} ({'lower' if dx == 'minimize' else 'higher'} is better)")
    ax.set_ylabel(f"{my} ({'lower' if dy == 'minimize' else 'higher'} is better)")
    ax.set_title(f"{my} against {mx}: trials, front and the paper's designs")
    ax.legend(fontsize=7, loc="best")
    return fig


def importances_figure(importances: pd.DataFrame) -> Figure:
    """Grouped bars: per parameter, its importance for each objective (and the front)."""
    if importances.empty:
        raise NotAvailable("not available: too few complete trials for importances")
    params = list(dict.fromkeys(importances["param"]))
    targets = list(dict.fromkeys(importances["objective"]))
    fig, (ax,) = new_figure(size=(6.4, 0.5 + 0.45 * len(params) * max(1, len(targets)) ** 0.5))
    h = 0.8 / len(targets)
    for k, tgt in enumerate(targets):
        sub = importances[importances["objective"] == tgt].set_index("param")
        vals = [float(sub["importance"].get(p, 0.0)) for p in params]
        ax.barh(np.arange(len(params)) + k * h, vals, height=h, label=tgt)
    ax.set_yticks(np.arange(len(params)) + 0.4 - h / 2, params, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("importance (PED-ANOVA; sums to 1 per objective)")
    ax.set_title("Which parameters matter")
    ax.legend(fontsize=7, loc="lower right")
    return fig
