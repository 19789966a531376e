"""The study's tables: ``runs.parquet`` (one row per (experiment, cell, seed)) and
``summary.parquet`` (tidy statistics per cell and metric, paired differences against the
experiment's reference cell), rebuilt from the per-run records of the store."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import pandas as pd

from carrynet.experiments.definitions import Experiment
from carrynet.experiments.stats import mean_ci, paired_diff
from carrynet.experiments.store import Store

if TYPE_CHECKING:
    from carrynet.experiments.study import PlannedRun

# what labels a cell, first in both tables
_CELL_COLUMNS = ("experiment", "cell", "scenario", "profile", "n_robots", "param", "param_value")
ID_COLUMNS = (*_CELL_COLUMNS, "seed", "run_id", "status", "error")
SUMMARY_COLUMNS = (
    *_CELL_COLUMNS,
    "metric",
    "n",
    "mean",
    "std",
    "ci95_lo",
    "ci95_hi",
    "ref_cell",
    "diff_n",
    "diff_mean",
    "diff_ci95_lo",
    "diff_ci95_hi",
)
# summary keys that are run labels (already id columns) or bookkeeping, not metrics
_LABEL_KEYS = {"scenario", "profile", "n_robots", "seed", "comm_only", "carrynet_version"}
_NOT_METRICS = {"seed", "n_robots", "param_value", "sim_time_s"}


def _flatten_config(cfg: dict[str, Any]) -> dict[str, Any]:
    """``cfg.<section>.<field>`` (and ``cfg.<top-level>``) for scalar fields; lists skipped."""
    out: dict[str, Any] = {}
    for k, v in cfg.items():
        if isinstance(v, dict):
            for f, x in v.items():
                if not isinstance(x, (list, dict, tuple)):
                    out[f"cfg.{k}.{f}"] = x
        elif not isinstance(v, (list, tuple)):
            out[f"cfg.{k}"] = v
    return out


def _row(r: PlannedRun, rec: dict[str, Any] | None, lost_error: str | None) -> dict[str, Any]:
    c = r.cell
    row: dict[str, Any] = {
        "experiment": r.experiment,
        "cell": c.name,
        "scenario": c.scenario,
        "profile": r.config["channel"]["profile"],
        "n_robots": r.config["n_robots"],
        "param": c.param,
        "param_value": c.param_value,
        "seed": r.seed,
        "run_id": r.run_id,
    }
    if rec is None:
        row.update(status="failed", error=lost_error or "run not executed")
        summary: dict[str, Any] = {}
    else:
        row.update(status=rec["status"], error=rec.get("error"))
        summary = rec.get("summary") or {}
    metrics: dict[str, Any] = {}
    airtime: dict[str, Any] = {}
    for k, v in summary.items():
        if k in _LABEL_KEYS:
            continue
        if isinstance(v, list):
            if k == "airtime_s":
                airtime = {
                    f"airtime_s_r{i}": (math.nan if x is None else x) for i, x in enumerate(v)
                }
            continue
        metrics[k] = math.nan if v is None else v
    row.update(metrics)
    row.update(airtime)
    row["comm_only"] = rec.get("comm_only") if rec else None
    row["carrynet_version"] = rec.get("carrynet_version") if rec else None
    row.update(_flatten_config(r.config))
    return row


def build_runs_table(
    store: Store, rows: list[PlannedRun], lost: dict[str, str] | None = None
) -> pd.DataFrame:
    """``runs.parquet``: one row per planned (experiment, cell, seed) from the records.

    Columns: the id columns, every scalar summary metric, ``airtime_s_r{i}``, ``comm_only``,
    ``carrynet_version`` and the flattened configuration ``cfg.<section>.<field>``.
    """
    lost = lost or {}
    cache: dict[str, dict[str, Any] | None] = {}
    out = []
    for r in rows:
        if r.run_id not in cache:
            cache[r.run_id] = store.load_record(r.run_id)
        out.append(_row(r, cache[r.run_id], lost.get(r.run_id)))
    df = pd.DataFrame(out)
    if df.empty:
        return pd.DataFrame(columns=list(ID_COLUMNS))
    air = sorted(
        (c for c in df.columns if c.startswith("airtime_s_r")),
        key=lambda c: int(c[len("airtime_s_r") :]),
    )
    cfg_cols = [c for c in df.columns if c.startswith("cfg.")]
    rest = [c for c in df.columns if c not in ID_COLUMNS and c not in air and c not in cfg_cols]
    df = df[list(ID_COLUMNS) + rest + air + cfg_cols]
    for col in ("param", "error"):
        df[col] = df[col].astype("string")
    return df


def metric_columns(runs: pd.DataFrame) -> list[str]:
    """The numeric metric columns of a runs table (what ``summary.parquet`` aggregates)."""
    out = []
    for c in runs.columns:
        if c in ID_COLUMNS or c in _NOT_METRICS or c.startswith("cfg."):
            continue
        if pd.api.types.is_bool_dtype(runs[c]) or not pd.api.types.is_numeric_dtype(runs[c]):
            continue
        out.append(c)
    return out


def build_summary_table(runs: pd.DataFrame, experiments: list[Experiment]) -> pd.DataFrame:
    """``summary.parquet`` (tidy): per (experiment, cell, metric) over the ok runs: n, mean,
    std, 95 % t interval, and the paired difference (by seed) against ``ref_cell``."""
    cols = list(SUMMARY_COLUMNS)
    if runs.empty:
        return pd.DataFrame(columns=cols)
    metrics = metric_columns(runs)
    ok = runs[runs["status"] == "ok"]
    out = []
    for exp in experiments:
        er = ok[ok["experiment"] == exp.name]
        by_cell = {name: g.set_index("seed") for name, g in er.groupby("cell", sort=False)}
        for cell in exp.cells:
            g = by_cell.get(cell.name)
            ref = by_cell.get(cell.ref_cell) if cell.ref_cell else None
            first = runs[(runs["experiment"] == exp.name) & (runs["cell"] == cell.name)]
            if first.empty:
                continue
            label = first.iloc[0]
            for m in metrics:
                vals = g[m] if g is not None else pd.Series(dtype=float)
                ci = mean_ci(vals.to_numpy(dtype=float))
                row = {
                    "experiment": exp.name,
                    "cell": cell.name,
                    "scenario": cell.scenario,
                    "profile": label["profile"],
                    "n_robots": int(label["n_robots"]),
                    "param": cell.param,
                    "param_value": cell.param_value,
                    "metric": m,
                    "n": ci.n,
                    "mean": ci.mean,
                    "std": ci.std,
                    "ci95_lo": ci.lo,
                    "ci95_hi": ci.hi,
                    "ref_cell": cell.ref_cell,
                }
                if ref is not None and g is not None:
                    d = paired_diff(_finite(vals), _finite(ref[m]))
                    row.update(diff_n=d.n, diff_mean=d.mean, diff_ci95_lo=d.lo, diff_ci95_hi=d.hi)
                else:
                    row.update(
                        diff_n=0, diff_mean=math.nan, diff_ci95_lo=math.nan, diff_ci95_hi=math.nan
                    )
                out.append(row)
    df = pd.DataFrame(out, columns=cols)
    for col in ("param", "ref_cell"):
        df[col] = df[col].astype("string")
    return df


def _finite(s: pd.Series) -> dict[int, float]:
    return {int(k): float(v) for k, v in s.items() if pd.notna(v) and math.isfinite(float(v))}
