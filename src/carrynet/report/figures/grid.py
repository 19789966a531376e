"""The figure of one swept parameter of a ``carrynet sweep`` store: a few metrics against the
parameter's values, one line per combination of the other swept parameters, each point the
mean over seeds with its 95 % interval. The parameter's values come from the runs' stored
configuration (``cfg.<key>`` of ``runs.parquet``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from carrynet.report import numbers, style
from carrynet.report.figures.common import FigureSpec, NotAvailable, new_figure
from carrynet.store.reader import StoreReader

#: the metrics drawn, the first four the store has
GRID_METRICS = ("J_combined", "loss_rate", "C_comm", "jain", "J_imb_mean", "V_ss_mean",
                "mean_ts_s", "packets_attempted")  # fmt: skip
_LINE_COLORS = ("#000000", "#E69F00", "#0072B2", "#009E73", "#CC79A7", "#D55E00", "#56B4E9")


def cell_values(store: StoreReader, experiment: str, keys: list[str]) -> pd.DataFrame:
    """One row per cell of ``experiment``: ``cell`` and each key's value (``cfg.<key>``)."""
    runs = store.runs[store.runs["experiment"] == experiment]
    cols = [f"cfg.{k}" for k in keys]
    have = [c for c in cols if c in runs]
    first = runs.drop_duplicates("cell")[["cell", *have]]
    return first.rename(columns={f"cfg.{k}": k for k in keys})


def _num(v: Any) -> float | None:
    if isinstance(v, bool):
        return None
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def fig_grid_axis(store: StoreReader, experiment: str, key: str, keys: list[str]) -> Figure:
    """The metrics of ``experiment`` against swept ``key``; one line per value of the other
    ``keys``."""
    cells = cell_values(store, experiment, keys)
    if key not in cells:
        raise NotAvailable(f"not available: the runs do not record {key}")
    s = store.summary
    s = s[(s["experiment"] == experiment) & (s["n"] > 0)]
    metrics = [m for m in GRID_METRICS if m in set(s["metric"])][:4]
    if not metrics:
        raise NotAvailable("not available: no metric in the store")
    others = [k for k in keys if k != key and k in cells]
    xs_raw = list(dict.fromkeys(cells[key].tolist()))
    numeric = all(_num(v) is not None for v in xs_raw)
    pos = {v: (_num(v) if numeric else i) for i, v in enumerate(xs_raw)}
    fig, axes = new_figure(style.WIDE_IN, ncols=len(metrics))
    groups = cells.groupby(others, sort=False) if others else [((), cells)]
    for j, (gval, g) in enumerate(groups):
        gval = gval if isinstance(gval, tuple) else (gval,)
        label = ", ".join(f"{k}={v}" for k, v in zip(others, gval, strict=True)) or None
        color = _LINE_COLORS[j % len(_LINE_COLORS)]
        for ax, m in zip(axes, metrics, strict=True):
            pts = []
            for cell, xv in zip(g["cell"], g[key], strict=True):
                r = s[(s["cell"] == cell) & (s["metric"] == m)]
                if not r.empty:
                    ci = (float(r.iloc[0][c]) for c in ("mean", "ci95_lo", "ci95_hi"))
                    mm, lo, hi = numbers.scaled(m, *ci)
                    pts.append((pos[xv], mm, lo, hi))
            if not pts:
                continue
            pts.sort()
            x, y, lo, hi = (np.array(v, dtype=float) for v in zip(*pts, strict=True))
            err = np.nan_to_num(np.vstack([y - lo, hi - y]))
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, color=color, label=label,
                        ls="-" if j == 0 else "--")  # fmt: skip
    for ax, m in zip(axes, metrics, strict=True):
        ax.set_xlabel(key)
        ax.set_ylabel(numbers.info(m).heading)
        ax.set_title(numbers.info(m).label)
        if not numeric:
            ax.set_xticks(range(len(xs_raw)), [str(v) for v in xs_raw])
    if others:
        h, lab = axes[0].get_legend_handles_labels()
        fig.legend(h, lab, loc="outside lower center", ncols=min(len(h), 4), fontsize=7)
    return fig


def grid_specs(store: StoreReader, experiment: str, keys: list[str]) -> list[FigureSpec]:
    """One figure spec per swept key of ``experiment``."""
    specs = []
    for i, key in enumerate(keys):

        def fn(st: StoreReader, key: str = key) -> Figure:
            return fig_grid_axis(st, experiment, key, keys)

        fn.__doc__ = f"Mean over seeds with its 95 % interval of each metric against {key}" + (
            ", one line per value of the other swept parameters." if len(keys) > 1 else "."
        )
        specs.append(FigureSpec(f"{experiment}_{i}", f"Against {key}", "sweep", fn))
    return specs
