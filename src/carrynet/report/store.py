"""Read-only access to a result store written by ``carrynet reproduce``.

Layout (``DIR``): ``runs.parquet`` (one row per run), ``summary.parquet`` (tidy long: mean and
95 % intervals per experiment, cell and metric), ``traces/<run_id>.parquet``,
``packets/<run_id>.parquet``, ``runs/<run_id>.json`` and ``manifest.json``. Nothing here
simulates; missing pieces give ``None`` or empty frames so the report can say "not available".
Traces and packet logs are read once per run and cached.
"""

from __future__ import annotations

import json
import math
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from carrynet.errors import ConfigError

#: Columns that identify a cell in ``summary.parquet`` / ``runs.parquet``.
CELL_KEYS = ("experiment", "cell", "scenario", "profile", "n_robots", "param", "param_value")
#: Summary metrics that exist only when the plant ran.
PLANT_METRICS = ("J_imb_mean", "J_imb_peak_mean", "V_ss_mean", "V_ss_max", "V_peak_slope")

# two-sided 95 % Student t quantiles, df = 1..30
_T975 = (
    12.706,
    4.303,
    3.182,
    2.776,
    2.571,
    2.447,
    2.365,
    2.306,
    2.262,
    2.228,
    2.201,
    2.179,
    2.160,
    2.145,
    2.131,
    2.120,
    2.110,
    2.101,
    2.093,
    2.086,
    2.080,
    2.074,
    2.069,
    2.064,
    2.060,
    2.056,
    2.052,
    2.048,
    2.045,
    2.042,
)


def t975(df: int) -> float:
    """Two-sided 95 % quantile of Student's t with ``df`` degrees of freedom."""
    if df < 1:
        return math.nan
    if df <= len(_T975):
        return _T975[df - 1]
    return 1.960 + 2.5 / df  # within 1e-3 of the exact value for df > 30


def mean_ci(x: np.ndarray) -> tuple[float, float, float]:
    """Mean and 95 % t-interval of the finite values of ``x`` (nan bounds for n < 2)."""
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, math.nan
    m = float(x.mean())
    if x.size < 2:
        return m, math.nan, math.nan
    h = t975(x.size - 1) * float(x.std(ddof=1)) / math.sqrt(x.size)
    return m, m - h, m + h


class Store:
    """A result store directory, opened read-only."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        if not (self.root / "runs.parquet").is_file():
            raise ConfigError(f"{self.root} is not a carrynet result store (no runs.parquet)")
        self._traces: dict[str, dict[str, Any] | None] = {}
        self._packets: dict[str, pd.DataFrame | None] = {}
        self._json: dict[str, dict[str, Any] | None] = {}

    # ---- tables -----------------------------------------------------------------------------
    @cached_property
    def runs(self) -> pd.DataFrame:
        df = pd.read_parquet(self.root / "runs.parquet")
        if "param" in df:
            df["param"] = df["param"].fillna("").astype(str)
        if "status" in df:
            df = df[df["status"].astype(str) == "ok"].copy()
        return _canonical(df).reset_index(drop=True)

    @cached_property
    def summary(self) -> pd.DataFrame:
        path = self.root / "summary.parquet"
        if path.is_file():
            df = pd.read_parquet(path)
            if "param" in df:
                df["param"] = df["param"].fillna("").astype(str)
            return _canonical(df)
        return summarise(self.runs)

    @cached_property
    def manifest(self) -> dict[str, Any]:
        path = self.root / "manifest.json"
        return json.loads(path.read_text()) if path.is_file() else {}

    @cached_property
    def has_plant(self) -> bool:
        """True when the plant ran in at least one run (plant metrics are present)."""
        r = self.runs
        return "V_ss_mean" in r and bool(r["V_ss_mean"].notna().any())

    def select(self, experiment: str | None = None, **eq: Any) -> pd.DataFrame:
        """Rows of ``runs`` matching ``experiment`` and ``column=value`` filters."""
        df = self.runs
        mask = np.ones(len(df), dtype=bool)
        if experiment is not None:
            mask &= (df["experiment"] == experiment).to_numpy()
        for k, v in eq.items():
            if k not in df:
                return df.iloc[0:0]
            mask &= (df[k] == v).to_numpy()
        return df[mask]

    def stat(self, metric: str, experiment: str, **eq: Any) -> pd.DataFrame:
        """Rows of ``summary`` for ``metric`` in ``experiment`` matching ``column=value``."""
        s = self.summary
        mask = (s["experiment"] == experiment) & (s["metric"] == metric)
        for k, v in eq.items():
            if k in s:
                mask &= s[k] == v
        return s[mask]

    # ---- per-run files ----------------------------------------------------------------------
    def trace(self, run_id: str, columns: list[str]) -> pd.DataFrame | None:
        """The given columns of the run's trace (those that exist), or None when the trace
        file is absent. Columns are read once per run and cached."""
        if run_id not in self._traces:
            path = self.root / "traces" / f"{run_id}.parquet"
            if not path.is_file():
                self._traces[run_id] = None
            else:
                names = set(pq.read_schema(path).names)
                self._traces[run_id] = {"_path": path, "_names": names}
        cache = self._traces[run_id]
        if cache is None:
            return None
        want = [c for c in columns if c in cache["_names"]]
        missing = [c for c in want if c not in cache]
        if missing:
            table = pq.read_table(cache["_path"], columns=missing)
            for c in missing:
                cache[c] = table.column(c).to_numpy()
        return pd.DataFrame({c: cache[c] for c in want})

    def trace_columns(self, run_id: str) -> set[str]:
        """Names of the columns of the run's trace (empty when there is none)."""
        self.trace(run_id, [])
        cache = self._traces.get(run_id)
        return set() if cache is None else set(cache["_names"])

    def packets(self, run_id: str) -> pd.DataFrame | None:
        if run_id not in self._packets:
            path = self.root / "packets" / f"{run_id}.parquet"
            self._packets[run_id] = pd.read_parquet(path) if path.is_file() else None
        return self._packets[run_id]

    def run_json(self, run_id: str) -> dict[str, Any] | None:
        if run_id not in self._json:
            path = self.root / "runs" / f"{run_id}.json"
            self._json[run_id] = json.loads(path.read_text()) if path.is_file() else None
        return self._json[run_id]

    def config(self, run_id: str) -> dict[str, Any] | None:
        """The resolved configuration dict stored with the run."""
        js = self.run_json(run_id)
        return None if js is None else js.get("config")

    def any_config(self, experiment: str = "main", **eq: Any) -> dict[str, Any] | None:
        """The configuration of the first run matching the selection."""
        for rid in self.select(experiment, **eq)["run_id"]:
            cfg = self.config(str(rid))
            if cfg is not None:
                return cfg
        return None


def _canonical(df: pd.DataFrame) -> pd.DataFrame:
    """Experiment names as the report knows them (``sens_p_loss`` -> ``sensitivity_p_loss``)."""
    if "experiment" in df:
        df = df.copy()
        df["experiment"] = (
            df["experiment"].astype(str).str.replace(r"^sens_", "sensitivity_", regex=True)
        )
    return df


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    """Tidy long summary (mean, std, 95 % t-interval per cell and metric) computed from
    ``runs`` when the store has no ``summary.parquet``; ``diff_*`` columns stay nan."""
    keys = [k for k in CELL_KEYS if k in runs]
    skip = set(keys) | {"seed", "run_id", "status", "error"}
    metrics = [
        c
        for c in runs.columns
        if c not in skip and not c.startswith("cfg.") and pd.api.types.is_numeric_dtype(runs[c])
    ]
    rows = []
    for key, g in runs.groupby(keys, dropna=False, sort=False):
        base = dict(zip(keys, key if isinstance(key, tuple) else (key,), strict=True))
        for m in metrics:
            x = g[m].to_numpy(dtype=np.float64)
            mean, lo, hi = mean_ci(x)
            n = int(np.isfinite(x).sum())
            std = float(np.nanstd(x, ddof=1)) if n > 1 else math.nan
            rows.append(
                {
                    **base,
                    "metric": m,
                    "n": n,
                    "mean": mean,
                    "std": std,
                    "ci95_lo": lo,
                    "ci95_hi": hi,
                    "ref_cell": "",
                    "diff_mean": math.nan,
                    "diff_ci95_lo": math.nan,
                    "diff_ci95_hi": math.nan,
                }
            )
    return pd.DataFrame(rows)
