"""Writing a result store: per-run files (trace, packet log, then the record that marks the run
complete), the two tables and the manifest, every file atomically (:mod:`carrynet.store.files`),
so a study killed at any moment resumes without loss or corrupt files."""

from __future__ import annotations

import contextlib
import os
import shutil
from typing import Any

import pandas as pd

from carrynet.store.files import (
    TMP_SUFFIX,
    atomic_write_json,
    atomic_write_parquet,
)
from carrynet.store.layout import RECORD_FORMAT, Layout


def compact_trace(trace: pd.DataFrame) -> pd.DataFrame:
    """The stored trace: float columns as float32 (7 significant digits, half the bytes), except
    ``time_s``, which stays exact; the metrics are computed before, at full precision."""
    cols = [c for c in trace.columns if c != "time_s" and trace[c].dtype == "float64"]
    return trace.astype(dict.fromkeys(cols, "float32"))


class StoreWriter(Layout):
    """A result directory opened for writing (see :mod:`carrynet.store.layout`)."""

    def create(self) -> None:
        """Make the directories of the layout."""
        for d in (self.runs_dir, self.traces_dir, self.series_dir, self.packets_dir):
            d.mkdir(parents=True, exist_ok=True)

    def clean_temp(self) -> int:
        """Remove temporary files left by a killed writer; returns how many. Call only when
        no study is writing to this store."""
        n = 0
        for d in (self.root, self.runs_dir, self.traces_dir, self.series_dir, self.packets_dir):
            if d.is_dir():
                for p in d.glob(f".*{TMP_SUFFIX}"):
                    with contextlib.suppress(OSError):
                        p.unlink()
                        n += 1
        return n

    def is_done(self, run_id: str, *, retry_failed: bool = False, need_trace: bool = False) -> bool:
        """True if the run has a complete record (with ``retry_failed``: and succeeded; with
        ``need_trace``: and kept its full trace, or failed)."""
        rec = self.load_record(run_id)
        if rec is None or (retry_failed and rec.get("status") != "ok"):
            return False
        return not (
            need_trace and rec.get("status") == "ok" and "trace" not in rec.get("files", [])
        )

    def write_run(
        self,
        record: dict[str, Any],
        trace: pd.DataFrame | None,
        packets: pd.DataFrame | None,
        series: pd.DataFrame | None = None,
    ) -> None:
        """Write a run's files that are given — trace (float32, :func:`compact_trace`), series,
        packet log — then its record, which lists them under ``files`` (``record["run_id"]``
        names the files; the record is the completion marker)."""
        run_id = record["run_id"]
        files = []
        for kind, df in (("trace", trace), ("series", series), ("packets", packets)):
            if df is not None:
                frame = compact_trace(df) if kind == "trace" else df
                atomic_write_parquet(self.file_path(kind, run_id), frame, floats_split=True)
                files.append(kind)
        atomic_write_json(
            self.record_path(run_id),
            dict(record, files=files, complete=True, record_format=RECORD_FORMAT),
        )

    def adopt_run(self, source: Layout, run_id: str) -> bool:
        """Take the complete run ``run_id`` of the store ``source`` into this one (its files
        hard-linked, or copied where links are not possible, the record last); returns
        whether it did (False when ``source`` lacks a complete record or this store has one)."""
        rec = source.load_record(run_id)
        if rec is None or self.load_record(run_id) is not None:
            return False
        for kind in rec.get("files", []):
            _link_or_copy(source.file_path(kind, run_id), self.file_path(kind, run_id))
        _link_or_copy(source.record_path(run_id), self.record_path(run_id))
        return True

    def write_tables(self, runs: pd.DataFrame, summary: pd.DataFrame) -> None:
        """Write ``runs.parquet`` and ``summary.parquet`` (:mod:`carrynet.store.tables`)."""
        atomic_write_parquet(self.runs_path, runs)
        atomic_write_parquet(self.summary_path, summary)

    def write_manifest(self, manifest: dict[str, Any]) -> None:
        """Write ``manifest.json`` (non-finite numbers become null)."""
        atomic_write_json(self.manifest_path, manifest)


def _link_or_copy(src: os.PathLike, dst: os.PathLike) -> None:
    """``dst`` as a hard link to ``src``, or a copy when the file system refuses links."""
    with contextlib.suppress(FileNotFoundError):
        os.unlink(dst)
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)
