"""The study's two tables, from the per-run records (or their index entries): ``runs.parquet``
(one row per (experiment, cell, seed)) and ``summary.parquet`` (tidy statistics per cell and
metric, with the paired difference against the cell's reference cell). Columns: docs/experiments.md.

The builders know cells and runs only through the small protocols below (what the experiments
module's ``Experiment``, ``Cell`` and ``PlannedRun`` provide), and the configuration only as a
nested dict, flattened whatever its sections are called.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Sequence
from typing import Any, Protocol

import numpy as np
import pandas as pd

from carrynet.store.integrity import check_run
from carrynet.store.layout import Layout
from carrynet.store.stats import mean_ci, paired_diff

# what labels a cell, first in both tables
CELL_COLUMNS = ("experiment", "cell", "scenario", "profile", "n_robots", "param", "param_value")
ID_COLUMNS = (*CELL_COLUMNS, "seed", "run_id", "status", "error")
SUMMARY_COLUMNS = (
    *CELL_COLUMNS,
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
CONFIG_PREFIX = "cfg."
AIRTIME_PREFIX = "airtime_s_r"
# summary keys that are run labels (already id columns) or bookkeeping, not metrics
_LABEL_KEYS = {"scenario", "profile", "n_robots", "seed", "comm_only", "carrynet_version"}
_NOT_METRICS = {"seed", "n_robots", "param_value", "sim_time_s"}


class CellLike(Protocol):
    """One configuration of an experiment, run for every seed."""

    name: str
    scenario: str
    param: str | None
    param_value: float
    ref_cell: str | None


class ExperimentLike(Protocol):
    """A named set of cells sharing seeds."""

    name: str
    cells: Sequence[CellLike]


class PlannedRunLike(Protocol):
    """One (experiment, cell, seed) with its labels and resolved configuration dict."""

    experiment: str
    cell: CellLike
    profile: str
    n_robots: int
    seed: int
    run_id: str
    config: dict[str, Any]


def flatten_config(
    cfg: dict[str, Any], prefix: str = "", *, keep_lists: bool = False
) -> dict[str, Any]:
    """``{"a": {"b": {"c": 1}}, "d": 2}`` -> ``{prefix + "a.b.c": 1, prefix + "d": 2}``, at any
    depth; lists (e.g. channel phases) are left out unless ``keep_lists``."""
    out: dict[str, Any] = {}
    for k, v in cfg.items():
        if isinstance(v, dict):
            out.update(flatten_config(v, f"{prefix}{k}.", keep_lists=keep_lists))
        elif keep_lists or not isinstance(v, (list, tuple)):
            out[f"{prefix}{k}"] = v
    return out


def _metrics(summary: dict[str, Any]) -> dict[str, Any]:
    """The scalar metrics of a run summary (None -> nan) and its ``airtime_s_r{i}``."""
    metrics: dict[str, Any] = {}
    airtime: dict[str, Any] = {}
    for k, v in summary.items():
        if k in _LABEL_KEYS:
            continue
        if isinstance(v, list):
            if k == "airtime_s":
                airtime = {
                    f"{AIRTIME_PREFIX}{i}": (math.nan if x is None else x) for i, x in enumerate(v)
                }
            continue
        metrics[k] = math.nan if v is None else v
    return {**metrics, **airtime}


#: What a runs-table row takes from a record (its configuration comes from the plan).
ROW_KEYS = ("status", "error", "summary", "comm_only", "carrynet_version")


def row_record(record: dict[str, Any]) -> dict[str, Any]:
    """The part of a verified record that its row needs (:data:`ROW_KEYS`): what a study
    keeps in memory per run, not the whole record (its configuration, files, traceback)."""
    return {k: record[k] for k in ROW_KEYS if k in record}


def _row(r: PlannedRunLike, rec: dict[str, Any] | None, lost_error: str | None) -> dict[str, Any]:
    c = r.cell
    row: dict[str, Any] = {
        "experiment": r.experiment,
        "cell": c.name,
        "scenario": c.scenario,
        "profile": r.profile,
        "n_robots": r.n_robots,
        "param": c.param,
        "param_value": c.param_value,
        "seed": r.seed,
        "run_id": r.run_id,
    }
    if rec is None:
        row.update(status="failed", error=lost_error or "run not executed")
    else:
        row.update(status=rec["status"], error=rec.get("error"))
    row.update(_metrics((rec or {}).get("summary") or {}))
    row["comm_only"] = rec.get("comm_only") if rec else None
    row["carrynet_version"] = rec.get("carrynet_version") if rec else None
    row.update(flatten_config(r.config, CONFIG_PREFIX))
    return row


def build_runs_table(
    layout: Layout,
    rows: Iterable[PlannedRunLike],
    lost: dict[str, str] | None = None,
    records: dict[str, dict[str, Any]] | None = None,
) -> pd.DataFrame:
    """``runs.parquet``: one row per planned run, from the complete records under ``layout``
    whose checksum and file sizes verify (:func:`carrynet.store.integrity.check_run`; a run
    without one is ``failed`` with ``lost[run_id]``, the problem found, or "run not executed"
    as error). ``records``: records already verified (by run id), taken as they are, so that
    each record is checked once.

    Columns: the id columns, every scalar summary metric, ``airtime_s_r{i}``, ``comm_only``,
    ``carrynet_version`` and the flattened configuration ``cfg.<section>.<field>``.
    """
    lost = dict(lost or {})
    records = records or {}
    checked: dict[str, dict[str, Any] | None] = {}  # the runs not in ``records``
    cols = _Columns()
    for r in rows:
        rec = records.get(r.run_id)
        if rec is None:
            if r.run_id not in checked:
                chk = check_run(layout, r.run_id, hash_files=False)
                checked[r.run_id] = row_record(chk.record) if chk.ok else None
                if chk.problems:
                    lost.setdefault(r.run_id, chk.problems[0].line(layout.root))
            rec = checked[r.run_id]
        cols.add(_row(r, rec, lost.get(r.run_id)))
    df = cols.frame()
    if df.empty:
        return pd.DataFrame(columns=list(ID_COLUMNS))
    air = sorted(
        (c for c in df.columns if c.startswith(AIRTIME_PREFIX)),
        key=lambda c: int(c[len(AIRTIME_PREFIX) :]),
    )
    cfg_cols = [c for c in df.columns if c.startswith(CONFIG_PREFIX)]
    rest = [c for c in df.columns if c not in ID_COLUMNS and c not in air and c not in cfg_cols]
    df = df[list(ID_COLUMNS) + rest + air + cfg_cols]
    for col in ("param", "error"):
        df[col] = df[col].astype("string")
    return df


class _Columns:
    """Rows (dicts) gathered column by column, one row at a time: what
    ``pd.DataFrame(list_of_rows)`` gives (the columns in the order they first appear, a
    value missing from a row as nan), without holding every row's dict (about 3 KiB a run,
    most of a large study's memory when its table is built)."""

    def __init__(self) -> None:
        self.n = 0
        self.cols: dict[str, list[Any]] = {}

    def add(self, row: dict[str, Any]) -> None:
        cols, n = self.cols, self.n
        for k, v in row.items():
            col = cols.get(k)
            if col is None:
                col = cols[k] = [np.nan] * n
            elif len(col) < n:
                col += [np.nan] * (n - len(col))
            col.append(v)
        self.n = n + 1

    def frame(self) -> pd.DataFrame:
        for col in self.cols.values():
            if len(col) < self.n:
                col += [np.nan] * (self.n - len(col))
        return pd.DataFrame(self.cols) if self.n else pd.DataFrame()


def metric_columns(runs: pd.DataFrame) -> list[str]:
    """The numeric metric columns of a runs table (what ``summary.parquet`` aggregates)."""
    out = []
    for c in runs.columns:
        if c in ID_COLUMNS or c in _NOT_METRICS or c.startswith(CONFIG_PREFIX):
            continue
        if pd.api.types.is_bool_dtype(runs[c]) or not pd.api.types.is_numeric_dtype(runs[c]):
            continue
        out.append(c)
    return out


def _finite(s: pd.Series) -> dict[int, float]:
    """``{seed: value}`` of the finite values of ``s`` (indexed by seed)."""
    v = s.to_numpy(dtype=float, na_value=np.nan)
    keep = np.isfinite(v)
    return dict(zip(s.index.to_numpy()[keep].tolist(), v[keep].tolist(), strict=True))


_NO_DIFF = {"diff_n": 0, "diff_mean": math.nan, "diff_ci95_lo": math.nan, "diff_ci95_hi": math.nan}


def _cell_rows(
    exp: str,
    cell: CellLike,
    label: pd.Series,
    g: pd.DataFrame | None,
    ref: pd.DataFrame | None,
    metrics: list[str],
) -> list[dict[str, Any]]:
    """The summary rows of one cell: ``g`` and ``ref`` are the ok runs of the cell and of its
    reference cell indexed by seed (None when there are none), ``label`` its first runs row."""
    out = []
    for m in metrics:
        vals = g[m] if g is not None else pd.Series(dtype=float)
        ci = mean_ci(vals.to_numpy(dtype=float))
        row = {
            "experiment": exp,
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
            **_NO_DIFF,
        }
        if ref is not None and g is not None:
            d = paired_diff(_finite(vals), _finite(ref[m]))
            row.update(diff_n=d.n, diff_mean=d.mean, diff_ci95_lo=d.lo, diff_ci95_hi=d.hi)
        out.append(row)
    return out


def build_summary_table(
    runs: pd.DataFrame,
    experiments: Iterable[ExperimentLike],
    *,
    previous: pd.DataFrame | None = None,
    changed: Collection[str] = (),
) -> pd.DataFrame:
    """``summary.parquet`` (tidy): per (experiment, cell, metric) over the ok runs: ``n``,
    ``mean``, ``std`` (ddof = 1), 95 % t interval ``ci95_lo..ci95_hi``, and the paired
    difference by seed against ``ref_cell`` (``diff_*``), all in the metric's unit. Cells come
    in the order of ``experiments``; a cell without rows in ``runs`` is left out.

    Updated, not rebuilt: ``previous`` is the summary of the same plan over the same records
    but those of the run ids in ``changed`` (run again, or set aside, since): a cell none of
    whose runs nor its reference cell's is in ``changed``, and whose rows in ``previous``
    are for the same metrics in the same order, takes those rows as they are (the same
    numbers: the same runs); every other cell is computed."""
    cols = list(SUMMARY_COLUMNS)
    if runs.empty:
        return pd.DataFrame(columns=cols)
    metrics = metric_columns(runs)
    ok = runs[runs["status"] == "ok"]
    kept = _previous_rows(previous, metrics)
    changed = set(changed)
    touched = (
        set(map(tuple, runs.loc[runs["run_id"].isin(changed), ["experiment", "cell"]].to_numpy()))
        if changed
        else set()
    )
    by_exp = dict(tuple(runs.groupby("experiment", sort=False)))
    out: list[dict[str, Any]] = []
    for exp in experiments:
        er = ok[ok["experiment"] == exp.name]
        by_cell = {name: g.set_index("seed") for name, g in er.groupby("cell", sort=False)}
        mine = by_exp.get(exp.name)
        heads = mine.groupby("cell", sort=False).head(1) if mine is not None else None
        firsts = {} if heads is None else dict(zip(heads["cell"], heads.index, strict=True))
        for cell in exp.cells:
            if cell.name not in firsts:
                continue
            same = (exp.name, cell.name) not in touched and (
                not cell.ref_cell or (exp.name, cell.ref_cell) not in touched
            )
            old = kept.get((exp.name, cell.name)) if same else None
            if old is not None:
                out += old
                continue
            g = by_cell.get(cell.name)
            ref = by_cell.get(cell.ref_cell) if cell.ref_cell else None
            out += _cell_rows(exp.name, cell, runs.loc[firsts[cell.name]], g, ref, metrics)
    df = pd.DataFrame(out, columns=cols)
    for col in ("param", "ref_cell"):
        df[col] = df[col].astype("string")
    return df


def _previous_rows(
    previous: pd.DataFrame | None, metrics: list[str]
) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """The rows of ``previous`` by (experiment, cell), as the dicts :func:`_cell_rows` makes
    (missing values as None), for the cells whose metrics are ``metrics`` in that order."""
    if previous is None or previous.empty or list(previous.columns) != list(SUMMARY_COLUMNS):
        return {}
    out: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for (exp, cell), g in previous.groupby(["experiment", "cell"], sort=False):
        if g["metric"].tolist() != metrics:
            continue
        rows = g.astype(object).where(g.notna(), None).to_dict("records")
        for row in rows:  # the numbers as _cell_rows gives them: nan, never None
            for k in _FLOAT_COLUMNS:
                if row[k] is None:
                    row[k] = math.nan
        out[(str(exp), str(cell))] = rows
    return out


_FLOAT_COLUMNS = ("param_value", "mean", "std", "ci95_lo", "ci95_hi", "diff_mean",
                  "diff_ci95_lo", "diff_ci95_hi")  # fmt: skip
