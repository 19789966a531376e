"""What the figure modules share: the figure spec and :class:`NotAvailable`, reading the store
(runs, summary statistics, packet logs, channel phases), the 95 % band of a time series, bars
with their interval, "not available" panels, and rendering/saving under the report style."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from carrynet.report import style
from carrynet.store.files import atomic_write
from carrynet.store.reader import StoreReader, config_get
from carrynet.store.stats import t_band

COMM_ONLY = "not available: comm-only run"

Interval = tuple[float, float, float]
"""Mean and 95 % interval ``(mean, lo, hi)``; nan when absent."""


class NotAvailable(Exception):
    """The store lacks the data for a figure; the message says why."""


@dataclass(frozen=True)
class FigureSpec:
    """One figure of the report."""

    name: str
    title: str
    paper_ref: str
    fn: Callable[[StoreReader], Figure]


def render(spec: FigureSpec, store: StoreReader) -> Figure:
    """Build one figure under the report style."""
    with style.figure_style():
        return spec.fn(store)


def save(fig: Figure, out_dir: Path, name: str) -> tuple[Path, Path]:
    """Write ``name.png`` and ``name.pdf`` (vector) under ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    png, pdf = out_dir / f"{name}.png", out_dir / f"{name}.pdf"
    with style.figure_style():  # whole files or none (a temporary file, then a rename)
        atomic_write(png, lambda fh: fig.savefig(fh, format="png", dpi=style.DPI))
        atomic_write(pdf, lambda fh: fig.savefig(fh, format="pdf"))
    return png, pdf


# ---- figures and axes --------------------------------------------------------------------------
def new_figure(
    size=style.COLUMN_IN, ncols: int = 1, nrows: int = 1, **kw
) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=size, dpi=style.DPI, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes.ravel()


def legend_below(fig: Figure, ax) -> None:
    h, lab = ax.get_legend_handles_labels()
    if h:
        fig.legend(h, lab, loc="outside lower center", ncols=min(len(h), 6), fontsize=7)


def na_panel(ax, message: str, **kw) -> None:
    """Write ``message`` in the middle of an empty panel."""
    ax.text(0.5, 0.5, message, ha="center", transform=ax.transAxes, **kw)


# ---- runs and their data -----------------------------------------------------------------------
def need(df: pd.DataFrame, what: str) -> pd.DataFrame:
    if df.empty:
        raise NotAvailable(f"not available: no {what} runs in the store")
    return df


def main_nominal(store: StoreReader) -> pd.DataFrame:
    """The runs of the main experiment, nominal channel (:class:`NotAvailable` when none)."""
    return need(store.select("main", profile="nominal"), "main nominal")


def require_plant(store: StoreReader) -> None:
    if not store.has_plant:
        raise NotAvailable(COMM_ONLY)


def scenarios(df: pd.DataFrame, paper_only: bool = False) -> list[str]:
    names = style.order_scenarios(df["scenario"].unique())
    if paper_only:
        names = [s for s in names if s in style.PAPER_SCENARIOS]
    return names


def run_ids(df: pd.DataFrame, scenario: str) -> pd.Series:
    return df[df["scenario"] == scenario]["run_id"]


def horizon_s(cfg: dict[str, Any]) -> float:
    """Mission horizon (s) of a run's config."""
    n_segments = config_get(cfg, "n_segments")
    segment_s = config_get(cfg, "segment_s")
    return float(20 if n_segments is None else n_segments) * float(
        10.0 if segment_s is None else segment_s
    )


def packet_logs(store: StoreReader, ids: Iterable) -> Iterator[tuple[pd.DataFrame, dict[str, Any]]]:
    """``(packet log, config)`` of each run in ``ids`` that has a packet log."""
    for rid in ids:
        pk = store.packets(str(rid))
        cfg = store.config(str(rid)) or {}
        if pk is None:
            continue
        yield pk, cfg


def phases(store: StoreReader, df: pd.DataFrame) -> tuple[list[dict], float]:
    """Channel phases and mission horizon (s) from the config of the first run in ``df``."""
    for rid in df["run_id"]:
        cfg = store.config(str(rid))
        if cfg is not None:
            return list(config_get(cfg, "phases") or []), horizon_s(cfg)
    return [], math.nan


def phase_spans(phases: list[dict], horizon_s: float) -> list[tuple[float, float, dict]]:
    spans = []
    for k, ph in enumerate(phases):
        end = float(phases[k + 1]["start_s"]) if k + 1 < len(phases) else horizon_s
        spans.append((float(ph["start_s"]), end, ph))
    return spans


# ---- statistics --------------------------------------------------------------------------------
class quiet:
    """Silence numpy's RuntimeWarnings (empty slices, all-nan reductions)."""

    def __enter__(self):
        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *a):
        self._w.__exit__(*a)


def band(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs (axis 0 of ``values``, shape ``(runs, bins)``) and the 95 % t-band
    (:func:`carrynet.store.stats.t_band`; the band collapses for one run)."""
    return t_band(values)


def stat(store: StoreReader, metric: str, experiment: str, **eq) -> Interval:
    """Mean and 95 % interval from ``summary.parquet`` (nan when absent)."""
    rows = store.stat(metric, experiment, **eq)
    if rows.empty:
        return math.nan, math.nan, math.nan
    r = rows.iloc[0]
    return float(r["mean"]), float(r["ci95_lo"]), float(r["ci95_hi"])


def yerr(m: float, lo: float, hi: float) -> np.ndarray:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return np.array([[0.0], [0.0]])
    return np.array([[max(0.0, m - lo)], [max(0.0, hi - m)]])


def ci_errors(rows: pd.DataFrame, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Means of summary ``rows`` times ``scale`` and their 95 % error bars (nan -> 0)."""
    m = rows["mean"].to_numpy(float) * scale
    err = np.vstack(
        [m - rows["ci95_lo"].to_numpy(float) * scale, rows["ci95_hi"].to_numpy(float) * scale - m]
    )
    return m, np.nan_to_num(err)


#: the value label of a bar: inside it at its base, on a white box (never under an error bar
#: or a paper marker, which sit at the bar's top)
_BOX = {"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.85}
VALUE_LABEL = {"ha": "center", "va": "bottom", "zorder": 7, "bbox": _BOX}


def value_label(ax, x: float, text: str, fontsize: float) -> None:
    """Write ``text`` inside the bar at ``x``, just above the axis' bottom."""
    ax.annotate(text, (x, 0), xycoords=("data", "axes fraction"), textcoords="offset points",
                xytext=(0, 3), fontsize=fontsize, **VALUE_LABEL)  # fmt: skip


def bar_ci(ax, x, iv: Interval, fmt: str, *, capsize, dy, fontsize, **kw) -> None:
    """One bar with its 95 % interval, its value ``fmt``-ed inside the bar at its base
    (``dy`` is kept for the callers' spacing and unused)."""
    m, lo, hi = iv
    ax.bar(x, m, yerr=yerr(m, lo, hi), capsize=capsize, **kw)
    value_label(ax, x, fmt.format(m), fontsize)
