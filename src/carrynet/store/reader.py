"""The read-only view of a result store that the report uses: the ok rows of ``runs.parquet``,
``summary.parquet`` as written by the study (never recomputed here), traces and packet logs
(read once per run and cached), run records, stored configurations and the manifest.

Missing per-run files give ``None``, so a caller can say "not available"; one that cannot be
read is a one-line :class:`CarrynetError` naming it (``carrynet verify`` checks them all); a
directory without
``runs.parquet``, or a store without ``summary.parquet``, is a :class:`ConfigError`.
"""

from __future__ import annotations

from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from carrynet.errors import CarrynetError, ConfigError
from carrynet.store.files import read_json
from carrynet.store.layout import Layout
from carrynet.store.manifest_shape import check_manifest
from carrynet.store.paths import shown
from carrynet.store.safeio import file_problem
from carrynet.store.tables import flatten_config


def _param_as_str(df: pd.DataFrame) -> pd.DataFrame:
    if "param" in df:
        df["param"] = df["param"].fillna("").astype(str)
    return df


def config_get(cfg: dict[str, Any], field: str, section: str | None = None) -> Any:
    """The value of configuration ``field`` wherever it sits in the nested ``cfg``: the entry
    of the flattened dict whose last name is ``field`` (and whose first is ``section``, when
    given), the least nested one when several match; None when there is none. Lists are
    values too (``config_get(cfg, "phases")``)."""
    flat = flatten_config(cfg, keep_lists=True)
    hits = [
        k
        for k in flat
        if k.split(".")[-1] == field and (section is None or k.split(".")[0] == section)
    ]
    if not hits:
        return None
    return flat[min(hits, key=lambda k: k.count("."))]


def _read(path: Path, read: Any) -> Any:
    """``read(path)``; a file that cannot be read is a one-line CarrynetError naming it (a
    FIFO, a device or a link out of the store is not opened: :mod:`carrynet.store.safeio`)."""
    why = file_problem(path, path.parent.parent)
    if why is not None and why != "missing":
        raise CarrynetError(
            f"cannot read {shown(path)} ({why}); check the store with carrynet verify "
            f"{shown(path.parent.parent)}"
        )
    try:
        return read(path)
    except (OSError, ValueError, pa.ArrowException) as exc:
        first = str(exc).splitlines()[0] if str(exc) else ""
        raise CarrynetError(
            f"cannot read {path} ({type(exc).__name__}: {first}); check the store with "
            f"carrynet verify {path.parent.parent}"
        ) from None


class StoreReader(Layout):
    """A result store directory, opened read-only."""

    def __init__(self, root: str | Path) -> None:
        super().__init__(root)
        if not self.runs_path.is_file():
            raise ConfigError(f"{self.root} is not a carrynet result store (no runs.parquet)")
        self._traces: dict[str, dict[str, Any] | None] = {}
        self._series: dict[str, pd.DataFrame | None] = {}
        self._packets: dict[str, pd.DataFrame | None] = {}
        self._records: dict[str, dict[str, Any] | None] = {}

    # ---- tables -----------------------------------------------------------------------------
    @cached_property
    def runs(self) -> pd.DataFrame:
        """The ok rows of ``runs.parquet`` (``param`` as str, "" when none)."""
        df = _param_as_str(pd.read_parquet(self.runs_path))
        if "status" in df:
            df = df[df["status"].astype(str) == "ok"].copy()
        return df.reset_index(drop=True)

    @cached_property
    def summary(self) -> pd.DataFrame:
        """``summary.parquet`` as written by the study (``param`` as str, "" when none)."""
        if not self.summary_path.is_file():
            raise ConfigError(
                f"{self.root} has no summary.parquet; rerun the study "
                "(carrynet reproduce or sweep with the same --out) to write it"
            )
        return _param_as_str(pd.read_parquet(self.summary_path))

    @cached_property
    def manifest(self) -> dict[str, Any]:
        """``manifest.json`` ({} when absent or torn)."""
        data = read_json(self.manifest_path)
        if not isinstance(data, dict):
            return {}
        return check_manifest(data, self.manifest_path, store_keys=False)

    @cached_property
    def has_plant(self) -> bool:
        """True when the plant ran in at least one ok run (``comm_only`` false)."""
        r = self.runs
        return "comm_only" in r and bool(r["comm_only"].isin([False]).any())

    def select(self, experiment: str | None = None, **eq: Any) -> pd.DataFrame:
        """Rows of ``runs`` matching ``experiment`` and ``column=value`` filters (none when a
        filter names a column the table lacks)."""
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
            path = self.trace_path(run_id)
            if not path.is_file():
                self._traces[run_id] = None
            else:
                names = set(_read(path, pq.read_schema).names)
                self._traces[run_id] = {"_path": path, "_names": names}
        cache = self._traces[run_id]
        if cache is None:
            return None
        want = [c for c in columns if c in cache["_names"]]
        missing = [c for c in want if c not in cache]
        if missing:
            path = cache["_path"]
            table = _read(path, lambda p: pq.read_table(p, columns=missing))
            for c in missing:
                cache[c] = table.column(c).to_numpy()
        return pd.DataFrame({c: cache[c] for c in want})

    def series(self, run_id: str) -> pd.DataFrame | None:
        """The run's binned series (:mod:`carrynet.store.series`), or None when absent."""
        if run_id not in self._series:
            path = self.series_path(run_id)
            self._series[run_id] = _read(path, pd.read_parquet) if path.is_file() else None
        return self._series[run_id]

    def packets(self, run_id: str) -> pd.DataFrame | None:
        """The run's packet log (one row per packet), or None when absent."""
        if run_id not in self._packets:
            path = self.packets_path(run_id)
            self._packets[run_id] = _read(path, pd.read_parquet) if path.is_file() else None
        return self._packets[run_id]

    def record(self, run_id: str) -> dict[str, Any] | None:
        """The run's record ``runs/<run_id>.json`` as stored, or None when absent or torn."""
        if run_id not in self._records:
            rec = read_json(self.record_path(run_id))
            self._records[run_id] = rec if isinstance(rec, dict) else None
        return self._records[run_id]

    def config(self, run_id: str) -> dict[str, Any] | None:
        """The resolved configuration dict stored with the run."""
        rec = self.record(run_id)
        return None if rec is None else rec.get("config")

    def any_config(self, experiment: str = "main", **eq: Any) -> dict[str, Any] | None:
        """The configuration of the first run matching the selection."""
        for rid in self.select(experiment, **eq)["run_id"]:
            cfg = self.config(str(rid))
            if cfg is not None:
                return cfg
        return None
