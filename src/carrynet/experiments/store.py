"""The result store: one directory, one record per run, atomic files (resume-safe).

Layout of ``DIR``::

    runs/<run_id>.json        the per-run record (written last: its presence marks the run done)
    traces/<run_id>.parquet   the run's time series
    packets/<run_id>.parquet  the run's packet log
    runs.parquet              one row per (experiment, cell, seed), rebuilt from runs/*.json
    summary.parquet           tidy statistics per (experiment, cell, metric)
    manifest.json             versions, command line, times, seeds, executor, experiments

A run is keyed by :func:`run_key`: the first 16 hex digits of the sha256 of the canonical JSON
of its resolved configuration (which includes the seed), the ``comm_only`` flag and the
carrynet version. Every file is written to a temporary file in the same directory, fsynced
and moved into place with :func:`os.replace`, so a reader never sees half a file and a run
killed at any moment leaves at most a ``*.tmp`` file, which :meth:`Store.clean_temp` removes.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd

from carrynet._version import __version__

RECORD_FORMAT = 1
TMP_SUFFIX = ".tmp"
_UMASK = os.umask(0)
os.umask(_UMASK)


def canonical_json(obj: Any) -> str:
    """Canonical JSON: sorted keys, no whitespace, floats by ``repr`` (shortest round trip)."""
    return json.dumps(
        obj, sort_keys=True, separators=(",", ":"), allow_nan=True, default=_json_default
    )


def run_key(config: dict[str, Any], comm_only: bool, version: str = __version__) -> str:
    """Run id: sha256 (first 16 hex) of ``{config, seed, comm_only, version}``.

    ``config`` is :meth:`RunConfig.to_dict` (the seed is also inside it).
    """
    payload = {
        "config": config,
        "seed": config.get("seed"),
        "comm_only": bool(comm_only),
        "carrynet_version": version,
    }
    return hashlib.sha256(canonical_json(payload).encode()).hexdigest()[:16]


def _json_default(o: Any) -> Any:
    if hasattr(o, "item"):  # numpy scalars
        return o.item()
    if hasattr(o, "tolist"):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def json_clean(v: Any) -> Any:
    """Plain JSON values: numpy -> Python, non-finite floats -> None, tuples -> lists."""
    if hasattr(v, "item") and not isinstance(v, (list, dict, str)):
        v = v.item() if getattr(v, "ndim", 0) == 0 else v.tolist()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {str(k): json_clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_clean(x) for x in v]
    return v


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def atomic_write(path: str | Path, write: Any) -> None:
    """Write ``path`` atomically: ``write(file_object)`` fills a temporary file in the same
    directory, which is fsynced and then moved over ``path`` with :func:`os.replace`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TMP_SUFFIX, dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600; results are for sharing
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write(path, lambda fh: fh.write(text.encode()))


def atomic_write_json(path: str | Path, obj: Any) -> None:
    atomic_write_text(
        path, json.dumps(json_clean(obj), indent=1, sort_keys=False, allow_nan=False) + "\n"
    )


def compact_trace(trace: pd.DataFrame) -> pd.DataFrame:
    """The stored trace: float columns as float32 (7 significant digits, half the bytes), except
    ``time_s``, which stays exact; the metrics are computed before, at full precision."""
    cols = [c for c in trace.columns if c != "time_s" and trace[c].dtype == "float64"]
    return trace.astype(dict.fromkeys(cols, "float32"))


def atomic_write_parquet(path: str | Path, df: pd.DataFrame) -> None:
    atomic_write(path, lambda fh: df.to_parquet(fh, index=False, compression="zstd"))


class Store:
    """The result directory of a study (see the module docstring for the layout)."""

    def __init__(self, root: str | Path):
        self.root = Path(root).absolute()

    @property
    def runs_dir(self) -> Path:
        return self.root / "runs"

    def record_path(self, run_id: str) -> Path:
        return self.runs_dir / f"{run_id}.json"

    def trace_path(self, run_id: str) -> Path:
        return self.root / "traces" / f"{run_id}.parquet"

    def packets_path(self, run_id: str) -> Path:
        return self.root / "packets" / f"{run_id}.parquet"

    def create(self) -> None:
        for d in (self.runs_dir, self.root / "traces", self.root / "packets"):
            d.mkdir(parents=True, exist_ok=True)

    def clean_temp(self) -> int:
        """Remove temporary files left by a killed writer; returns how many. Call only when
        no study is writing to this store."""
        n = 0
        for d in (self.root, self.runs_dir, self.root / "traces", self.root / "packets"):
            if d.is_dir():
                for p in d.glob(f".*{TMP_SUFFIX}"):
                    with contextlib.suppress(OSError):
                        p.unlink()
                        n += 1
        return n

    def load_record(self, run_id: str) -> dict[str, Any] | None:
        """The run's record if it is complete (its files exist too), else None."""
        try:
            rec = json.loads(self.record_path(run_id).read_text())
        except (OSError, ValueError):
            return None
        if not isinstance(rec, dict) or not rec.get("complete") or rec.get("run_id") != run_id:
            return None
        if rec.get("status") == "ok" and not (
            self.trace_path(run_id).is_file() and self.packets_path(run_id).is_file()
        ):
            return None
        return rec

    def is_done(self, run_id: str, *, retry_failed: bool = False) -> bool:
        """True if the run has a complete record (and, with ``retry_failed``, succeeded)."""
        rec = self.load_record(run_id)
        return rec is not None and not (retry_failed and rec.get("status") != "ok")

    def write_run(
        self, record: dict[str, Any], trace: pd.DataFrame | None, packets: pd.DataFrame | None
    ) -> None:
        """Write a run's trace and packets, then its record (the completion marker)."""
        run_id = record["run_id"]
        if trace is not None:
            atomic_write_parquet(self.trace_path(run_id), compact_trace(trace))
        if packets is not None:
            atomic_write_parquet(self.packets_path(run_id), packets)
        atomic_write_json(
            self.record_path(run_id), dict(record, complete=True, record_format=RECORD_FORMAT)
        )
