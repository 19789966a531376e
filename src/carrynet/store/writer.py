"""Writing a result store: per-run files (trace, packet log, then the record that marks the run
complete and carries their checksums), the two tables and the manifest, every file atomically
(:mod:`carrynet.store.files`), so a study killed at any moment resumes without loss or corrupt
files, and a file damaged afterwards is found (:mod:`carrynet.store.integrity`)."""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import shutil
import sys
from collections.abc import Callable
from typing import Any

import pandas as pd

from carrynet.store.files import (
    TMP_SUFFIX,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_parquet,
    parquet_bytes,
)
from carrynet.store.index import RunIndex, index_entry, run_signatures
from carrynet.store.integrity import (
    FILE_BYTES,
    FILE_SHA256,
    Quarantine,
    RunCheck,
    check_run,
    seal,
)
from carrynet.store.layout import RECORD_FORMAT, RUNS_TABLE, SUMMARY_TABLE, Layout
from carrynet.store.safeio import UnsafeFile, read_bytes

#: The largest summary table read back for an update (far above any real one).
MAX_TABLE_BYTES = 1 << 30


def compact_trace(trace: pd.DataFrame) -> pd.DataFrame:
    """The stored trace: float columns as float32 (7 significant digits, half the bytes), except
    ``time_s``, which stays exact; the metrics are computed before, at full precision."""
    cols = [c for c in trace.columns if c != "time_s" and trace[c].dtype == "float64"]
    return trace.astype(dict.fromkeys(cols, "float32"))


def satisfies(record: dict[str, Any], *, retry_failed: bool, need_trace: bool) -> bool:
    """Whether a verified record finishes its run under the options: with ``retry_failed``
    it must have succeeded; with ``need_trace`` it must have kept its full trace, or failed."""
    if retry_failed and record.get("status") != "ok":
        return False
    return not (
        need_trace and record.get("status") == "ok" and "trace" not in record.get("files", [])
    )


class StoreWriter(Layout):
    """A result directory opened for writing (see :mod:`carrynet.store.layout`), with its
    index of verified runs (:attr:`index`, :mod:`carrynet.store.index`), written with the
    manifest."""

    @property
    def rechecked(self) -> set[str]:
        """The run ids :meth:`verified` checked in full (not by the index) in this process:
        what a summary update recomputes, besides the runs run again."""
        return self.__dict__.setdefault("_rechecked", set())

    @property
    def index(self) -> RunIndex:
        """The store's :class:`~carrynet.store.index.RunIndex` (read at its first use)."""
        idx = self.__dict__.get("_index")
        if idx is None:
            idx = self.__dict__["_index"] = RunIndex(self)
        return idx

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

    def check(self, run_id: str, *, hash_files: bool = True) -> RunCheck:
        """:func:`carrynet.store.integrity.check_run` of ``run_id`` in this store."""
        return check_run(self, run_id, hash_files=hash_files)

    def is_done(
        self,
        run_id: str,
        *,
        retry_failed: bool = False,
        need_trace: bool = False,
        quarantine: Quarantine | None = None,
        notify: Callable[[str], None] | None = None,
    ) -> bool:
        """True if the run has a verified record (:meth:`check`) that :func:`satisfies` the
        options. With ``quarantine``, a run whose record or files do not verify is moved there
        (one line per bad file to ``notify``, default stderr): it is not done."""
        rec = self.verified(run_id, quarantine=quarantine, notify=notify)
        return rec is not None and satisfies(rec, retry_failed=retry_failed, need_trace=need_trace)

    def verified(
        self,
        run_id: str,
        *,
        quarantine: Quarantine | None = None,
        notify: Callable[[str], None] | None = None,
    ) -> dict[str, Any] | None:
        """The run's record when it and its files verify, else None; with ``quarantine``, a
        run that does not verify is moved there, as :meth:`is_done` says.

        A run whose entry in :attr:`index` can be trusted (its files unchanged since they were
        checked) gives that entry's record (:data:`carrynet.store.index.ENTRY_KEYS`, not the
        whole record) without reading a file; any other is checked in full (:meth:`check`,
        files hashed) once, and indexed."""
        rec = self.index.lookup(run_id)
        if rec is not None:
            return rec
        self.rechecked.add(run_id)
        chk = self.check(run_id)
        if chk.ok:
            self.index.add(run_id, index_entry(self, chk.record))
        else:
            self.index.drop(run_id)
        if chk.problems and quarantine is not None:
            quarantine.put_run(chk)
            rel = quarantine.dir.relative_to(self.root) if quarantine.dir else "quarantine"
            for p in chk.problems:
                (notify or _stderr)(
                    f"carrynet: {p.path}: {p.reason}; set aside in {rel}/, the run is redone"
                )
        return chk.record if chk.ok else None

    def write_run(
        self,
        record: dict[str, Any],
        trace: pd.DataFrame | None,
        packets: pd.DataFrame | None,
        series: pd.DataFrame | None = None,
    ) -> dict[str, Any]:
        """Write a run's files that are given — trace (float32, :func:`compact_trace`), series,
        packet log — then its record, which lists them under ``files`` with their sha256 and
        sizes, and carries its own checksum (:mod:`carrynet.store.integrity`);
        ``record["run_id"]`` names the files; the record is the completion marker. Returns the
        record as stored."""
        run_id = record["run_id"]
        files, sha, size = [], {}, {}
        for kind, df in (("trace", trace), ("series", series), ("packets", packets)):
            if df is not None:
                frame = compact_trace(df) if kind == "trace" else df
                data = parquet_bytes(frame, floats_split=True)
                atomic_write_bytes(self.file_path(kind, run_id), data, durable=False)
                files.append(kind)
                sha[kind], size[kind] = hashlib.sha256(data).hexdigest(), len(data)
        rec = seal(
            dict(
                record,
                files=files,
                complete=True,
                record_format=RECORD_FORMAT,
                **{FILE_SHA256: sha, FILE_BYTES: size},
            )  # fmt: skip
        )
        # not fsynced: a record or file that a power loss tore does not verify, and the run
        # is redone (the fsyncs were most of a short run's cost)
        atomic_write_json(self.record_path(run_id), rec, durable=False, clean=False, indent=False)
        return rec

    def adopt_run(self, source: Layout, run_id: str) -> bool:
        """Take the complete run ``run_id`` of the store ``source`` into this one (its files
        hard-linked, or copied where links are not possible, the record last); returns
        whether it did (False when the run does not verify in ``source``, :func:`check_run`,
        or this store has a record of it)."""
        if os.path.lexists(self.record_path(run_id)):
            return False
        rec = self._source(source).verified(run_id)  # by its index when it can be trusted
        if rec is None:
            return False
        for kind in rec.get("files", []):
            _link_or_copy(source.file_path(kind, run_id), self.file_path(kind, run_id))
        _link_or_copy(source.record_path(run_id), self.record_path(run_id))
        self.index.add(run_id, index_entry(self, rec))  # the files just taken, verified
        return True

    def _source(self, source: Layout) -> StoreWriter:
        """``source`` as a StoreWriter whose index is read once (never written here)."""
        if isinstance(source, StoreWriter):
            return source
        cache = self.__dict__.setdefault("_sources", {})
        if source.root not in cache:
            cache[source.root] = StoreWriter(source.root)
        return cache[source.root]

    def index_results(self, results: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        """Index the runs just written by :func:`~carrynet.experiments.executors.execute_run`
        (``results``: its returns by run id, each with the ``index`` entry it made after
        writing); returns their entry records by run id (a result without an entry, such
        as a worker's of an older carrynet, is checked in full), and write the index."""
        out = {}
        for rid, res in results.items():
            entry = res.get("index") if isinstance(res, dict) else None
            if entry is not None and entry.get("sig") == _sigs_now(self, entry):
                self.index.add(rid, entry)
                out[rid] = entry["rec"]
            else:
                self.index.drop(rid)
                rec = self.verified(rid)
                if rec is not None:
                    out[rid] = rec
        self.index.flush()  # now, before the tables are built: the two never held at once
        return out

    def write_tables(self, runs: pd.DataFrame, summary: pd.DataFrame) -> dict[str, str]:
        """Write ``runs.parquet`` and ``summary.parquet`` (:mod:`carrynet.store.tables`);
        returns their sha256 by file name (the manifest records them)."""
        return {
            RUNS_TABLE: atomic_write_parquet(self.runs_path, runs),
            SUMMARY_TABLE: atomic_write_parquet(self.summary_path, summary),
        }

    def previous_summary(self, old: dict[str, Any], plan_sha256: str) -> pd.DataFrame | None:
        """``summary.parquet`` as the store's last complete session wrote it, the base of an
        update (:func:`carrynet.store.tables.build_summary_table`): when that session's
        manifest ``old`` is complete, for the same plan (``binding.plan_sha256``), and the
        file still has the sha256 it recorded; else None (the summary is computed whole)."""
        want = (old.get("tables") or {}) if isinstance(old, dict) else {}
        bound = old.get("binding") if isinstance(old, dict) else None
        if (
            old.get("status") != "complete"
            or not isinstance(bound, dict)
            or bound.get("plan_sha256") != plan_sha256
            or not isinstance(want, dict)
            or not isinstance(want.get(SUMMARY_TABLE), str)
        ):
            return None
        try:
            data = read_bytes(self.summary_path, self.root, limit=MAX_TABLE_BYTES)
        except (OSError, UnsafeFile):
            return None
        if hashlib.sha256(data).hexdigest() != want[SUMMARY_TABLE]:
            return None
        return pd.read_parquet(io.BytesIO(data))

    def write_manifest(self, manifest: dict[str, Any]) -> None:
        """Write ``manifest.json`` (non-finite numbers become null), after the index of the
        runs checked or written since the last time (:meth:`RunIndex.flush`)."""
        self.index.flush()
        atomic_write_json(self.manifest_path, manifest)


def _sigs_now(layout: Layout, entry: dict[str, Any]) -> Any:
    rec = entry.get("rec") or {}
    return run_signatures(layout, str(rec.get("run_id")), list(rec.get("files") or []))


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr)


def _link_or_copy(src: os.PathLike, dst: os.PathLike) -> None:
    """``dst`` as a hard link to ``src``, or a copy when the file system refuses links."""
    with contextlib.suppress(FileNotFoundError):
        os.unlink(dst)
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)
