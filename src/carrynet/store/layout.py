"""Where everything is in a result directory and how a run is keyed (when a run is complete:
:mod:`carrynet.store.integrity`).

Layout of ``DIR``::

    runs/<run_id>.json        the per-run record (written last, with the checksums of the
                              run's files and its own: a verified record marks the run done)
    traces/<run_id>.parquet   the run's full time series (every run, or seed 0 only: --traces)
    series/<run_id>.parquet   the run's time series binned to 0.1 s (every run)
    packets/<run_id>.parquet  the run's packet log
    runs.parquet              one row per (experiment, cell, seed), from the verified records
    summary.parquet           tidy statistics per (experiment, cell, metric)
    index.json                the index of the verified runs (:mod:`carrynet.store.index`)
    manifest.json             versions, command line, times, seeds, executor, experiments,
                              the binding (what made the store) and its sessions
    quarantine/<time>/...     files that did not verify, set aside (never deleted)

A run is keyed by :func:`run_key`: the first 16 hex digits of the sha256 of the canonical JSON
of its resolved configuration (which includes the seed), the ``comm_only`` flag and the
carrynet version (docs/experiments.md, "The store").
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from carrynet._version import __version__
from carrynet.store.files import canonical_json

#: 3: the record carries the sha256 and size of each file and its own checksum
#: (:mod:`carrynet.store.integrity`); 2 listed its files; 1 had trace + packets.
RECORD_FORMAT = 3
#: The per-run files a record can list under ``files``.
RUN_FILES = ("trace", "series", "packets")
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


#: What stands for the seed while the rest of a configuration is encoded once (a string no
#: configuration holds: it has NUL characters).
_SEED_MARK = "\x00carrynet-seed\x00"


def run_keys(config: dict[str, Any], seeds: Iterable[int], comm_only: bool,
             version: str = __version__) -> list[str]:  # fmt: skip
    """``[run_key({**config, "seed": s}, comm_only) for s in seeds]``, equal key for key,
    with the configuration encoded once: its canonical JSON with a mark for the seed, the
    mark then replaced by each seed's JSON (an int's is its decimal digits)."""
    seeds = list(seeds)
    if any(type(s) is not int for s in seeds):  # bools, numpy ints: encoded one by one
        return [run_key({**config, "seed": s}, comm_only, version) for s in seeds]
    payload = {
        "config": {**config, "seed": _SEED_MARK},
        "seed": _SEED_MARK,
        "comm_only": bool(comm_only),
        "carrynet_version": version,
    }
    text = canonical_json(payload)
    mark = canonical_json(_SEED_MARK)
    if text.count(mark) != 2:  # the mark elsewhere too (never): encoded one by one
        return [run_key({**config, "seed": s}, comm_only, version) for s in seeds]
    head, mid, tail = text.split(mark)
    return [hashlib.sha256(f"{head}{s}{mid}{s}{tail}".encode()).hexdigest()[:16] for s in seeds]


class Layout:
    """The paths of a result directory (nothing is created or read here)."""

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
    def series_dir(self) -> Path:
        return self.root / "series"

    @property
    def runs_path(self) -> Path:
        return self.root / RUNS_TABLE

    @property
    def summary_path(self) -> Path:
        return self.root / SUMMARY_TABLE

    @property
    def manifest_path(self) -> Path:
        return self.root / MANIFEST

    @property
    def quarantine_dir(self) -> Path:
        return self.root / "quarantine"

    def record_path(self, run_id: str) -> Path:
        return self.runs_dir / f"{run_id}.json"

    def trace_path(self, run_id: str) -> Path:
        return self.traces_dir / f"{run_id}.parquet"

    def packets_path(self, run_id: str) -> Path:
        return self.packets_dir / f"{run_id}.parquet"

    def series_path(self, run_id: str) -> Path:
        return self.series_dir / f"{run_id}.parquet"

    def file_path(self, kind: str, run_id: str) -> Path:
        """The path of a run's ``kind`` file (one of :data:`RUN_FILES`)."""
        return {"trace": self.trace_path, "series": self.series_path,
                "packets": self.packets_path}[kind](run_id)  # fmt: skip
