"""Where everything is in a result directory, how a run is keyed, and when a run is complete.

Layout of ``DIR``::

    runs/<run_id>.json        the per-run record (written last: its presence marks the run done)
    traces/<run_id>.parquet   the run's time series
    packets/<run_id>.parquet  the run's packet log
    runs.parquet              one row per (experiment, cell, seed), rebuilt from runs/*.json
    summary.parquet           tidy statistics per (experiment, cell, metric)
    manifest.json             versions, command line, times, seeds, executor, experiments

A run is keyed by :func:`run_key`: the first 16 hex digits of the sha256 of the canonical JSON
of its resolved configuration (which includes the seed), the ``comm_only`` flag and the
carrynet version (docs/experiments.md, "The store").
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from carrynet._version import __version__
from carrynet.store.files import canonical_json, read_json

RECORD_FORMAT = 1
RUNS_TABLE = "runs.parquet"
SUMMARY_TABLE = "summary.parquet"
MANIFEST = "manifest.json"


def run_key(config: dict[str, Any], comm_only: bool, version: str = __version__) -> str:
    """Run id: sha256 (first 16 hex) of ``{config, seed, comm_only, carrynet_version}``.

    ``config`` is :meth:`RunConfig.to_dict` (the seed is also inside it).
    """
    payload = {
        "config": config,
        "seed": config.get("seed"),
        "comm_only": bool(comm_only),
        "carrynet_version": version,
    }
    return hashlib.sha256(canonical_json(payload).encode()).hexdigest()[:16]


class Layout:
    """The paths of a result directory (nothing is created or read here but records)."""

    def __init__(self, root: str | Path):
        self.root = Path(root).absolute()

    @property
    def runs_dir(self) -> Path:
        return self.root / "runs"

    @property
    def traces_dir(self) -> Path:
        return self.root / "traces"

    @property
    def packets_dir(self) -> Path:
        return self.root / "packets"

    @property
    def runs_path(self) -> Path:
        return self.root / RUNS_TABLE

    @property
    def summary_path(self) -> Path:
        return self.root / SUMMARY_TABLE

    @property
    def manifest_path(self) -> Path:
        return self.root / MANIFEST

    def record_path(self, run_id: str) -> Path:
        return self.runs_dir / f"{run_id}.json"

    def trace_path(self, run_id: str) -> Path:
        return self.traces_dir / f"{run_id}.parquet"

    def packets_path(self, run_id: str) -> Path:
        return self.packets_dir / f"{run_id}.parquet"

    def load_record(self, run_id: str) -> dict[str, Any] | None:
        """The run's record if the run is complete, else None. Complete: the record parses,
        says ``complete`` under this ``run_id`` and, for an ok run, its trace and packet log
        exist."""
        rec = read_json(self.record_path(run_id))
        if not isinstance(rec, dict) or not rec.get("complete") or rec.get("run_id") != run_id:
            return None
        if rec.get("status") == "ok" and not (
            self.trace_path(run_id).is_file() and self.packets_path(run_id).is_file()
        ):
            return None
        return rec
