"""Verified results: the checksums a run's record carries, the check that a run is really
finished, and the quarantine where bad files are set aside (never deleted).

A record (``runs/<run_id>.json``, :data:`carrynet.store.layout.RECORD_FORMAT` 3) lists the
files it wrote under ``files`` with their sha256 under ``sha256`` and their sizes under
``bytes``; ``checksum`` is the sha256 of the canonical JSON of the record without ``checksum``
(:func:`record_checksum`). A run counts as finished only when all of this verifies
(:func:`check_run`); anything else is a :class:`Problem` naming the file and what is wrong.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from carrynet.store.files import atomic_write_json, canonical_json, json_clean, read_json
from carrynet.store.layout import RUN_FILES, Layout
from carrynet.store.safeio import file_problem, open_regular

#: The record's own checksum (sha256 hex of its canonical JSON without this key).
CHECKSUM = "checksum"
#: The record's ``{file kind: sha256 hex}`` of the files it lists.
FILE_SHA256 = "sha256"
#: The record's ``{file kind: size in bytes}`` of the files it lists.
FILE_BYTES = "bytes"
_CHUNK_BYTES = 1 << 20


def sha256_file(path: str | Path) -> str:
    """The sha256 (hex) of the file's bytes, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with os.fdopen(open_regular(path), "rb") as fh:  # never a FIFO or a device
        while chunk := fh.read(_CHUNK_BYTES):
            h.update(chunk)
    return h.hexdigest()


def record_checksum(record: dict[str, Any], *, clean: bool = True) -> str:
    """sha256 (hex) of the canonical JSON (sorted keys, no spaces, :func:`json_clean` values:
    what the JSON file holds) of ``record`` without its ``checksum`` key (``clean=False``:
    ``record`` is already :func:`json_clean`)."""
    body = {k: v for k, v in record.items() if k != CHECKSUM}
    return hashlib.sha256(canonical_json(json_clean(body) if clean else body).encode()).hexdigest()


def seal(record: dict[str, Any]) -> dict[str, Any]:
    """``record`` as stored (:func:`json_clean`) with its ``checksum``."""
    rec = json_clean({k: v for k, v in record.items() if k != CHECKSUM})
    rec[CHECKSUM] = record_checksum(rec, clean=False)
    return rec


@dataclass(frozen=True)
class Problem:
    """A file of the store that does not verify, and why (one line)."""

    path: Path
    reason: str

    def line(self, root: Path | None = None) -> str:
        """``<path>: <reason>`` (the path relative to ``root`` when given and inside it)."""
        p = self.path
        if root is not None and p.is_relative_to(root):
            p = p.relative_to(root)
        return f"{p}: {self.reason}"


@dataclass
class RunCheck:
    """What :func:`check_run` found for one run id: its record (None when absent or
    unreadable) and the problems (none: the run is finished and verified)."""

    run_id: str
    record: dict[str, Any] | None
    problems: list[Problem] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when the run is finished: a record and nothing wrong."""
        return self.record is not None and not self.problems


def _record_problem(rec: Any, run_id: str) -> str | None:
    """Why the parsed record ``rec`` is not a finished, intact record of ``run_id``."""
    if not isinstance(rec, dict):
        return "cannot be read (not a JSON object: torn or corrupt)"
    if rec.get("run_id") != run_id:
        return f"is the record of another run ({rec.get('run_id')!r})"
    if not rec.get("complete"):
        return "is not marked complete"
    if CHECKSUM not in rec:
        fmt = rec.get("record_format", 1)
        return f"has no checksum (record format {fmt}, written before checksums)"
    if record_checksum(rec) != rec[CHECKSUM]:
        return "does not match its checksum (edited or corrupt)"
    if not set(rec.get("files", [])) <= set(RUN_FILES):
        return f"lists unknown files {sorted(set(rec.get('files', [])) - set(RUN_FILES))}"
    return None


def check_run(layout: Layout, run_id: str, *, hash_files: bool = True) -> RunCheck:
    """Check the run ``run_id``: its record parses, is complete, is this run's and matches its
    checksum, and every file it lists exists with the recorded size and (``hash_files``)
    sha256. A run without a record is not a problem (it has not run): ``record`` is None."""
    path = layout.record_path(run_id)
    kind = file_problem(path, layout.root)
    if kind == "missing":
        return RunCheck(run_id, None)
    if kind is not None:  # a FIFO, a device, a link out of the store: never opened
        return RunCheck(run_id, None, [Problem(path, f"record {kind}")])
    rec = read_json(path)
    why = _record_problem(rec, run_id)
    if why is not None:
        return RunCheck(run_id, None, [Problem(path, f"record {why}")])
    problems = []
    for kind in rec.get("files", []):
        fp = layout.file_path(kind, run_id)
        want_sha = (rec.get(FILE_SHA256) or {}).get(kind)
        want_bytes = (rec.get(FILE_BYTES) or {}).get(kind)
        why = file_problem(fp, layout.root)
        if why == "missing":
            problems.append(Problem(fp, f"{kind} file missing (listed in the record)"))
        elif why is not None:
            problems.append(Problem(fp, f"{kind} file {why}"))
        elif want_sha is None:
            problems.append(Problem(fp, f"{kind} file has no checksum in the record"))
        elif want_bytes is not None and fp.stat().st_size != want_bytes:
            problems.append(
                Problem(
                    fp,
                    f"{kind} file has {fp.stat().st_size} bytes, the record says "
                    f"{want_bytes} (truncated or corrupt)",
                )  # fmt: skip
            )
        elif hash_files and sha256_file(fp) != want_sha:
            problems.append(Problem(fp, f"{kind} file does not match its checksum (corrupt)"))
    return RunCheck(run_id, rec, problems)


def run_paths(layout: Layout, run_id: str) -> list[Path]:
    """The record and every per-run file of ``run_id`` that exist."""
    paths = [layout.record_path(run_id)] + [layout.file_path(k, run_id) for k in RUN_FILES]
    return [p for p in paths if p.exists()]


def _stamp() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%SZ")


class Quarantine:
    """A folder ``<store>/quarantine/<UTC time>[-k]/`` where files that did not verify are
    moved (:func:`os.replace`, never deleted), under their path in the store, with
    ``reasons.json`` listing each file and why. The folder is made at the first :meth:`put`."""

    def __init__(self, layout: Layout):
        self.layout = layout
        self.dir: Path | None = None
        self.moved: list[dict[str, str]] = []

    def _open(self) -> Path:
        if self.dir is None:
            base = self.layout.quarantine_dir
            base.mkdir(parents=True, exist_ok=True)
            stamp, k = _stamp(), 0
            while True:
                d = base / (stamp if k == 0 else f"{stamp}-{k}")
                try:
                    d.mkdir()
                    break
                except FileExistsError:
                    k += 1
            self.dir = d
        return self.dir

    def put(self, path: Path, reason: str) -> Path:
        """Move ``path`` (a file inside the store) into the quarantine folder; returns where."""
        rel = path.relative_to(self.layout.root)
        dest = self._open() / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(path, dest)
        self.moved.append({"path": rel.as_posix(), "reason": reason})
        atomic_write_json(self._open() / "reasons.json", self.moved)
        return dest

    def put_run(self, check: RunCheck) -> list[Path]:
        """Set aside every file of the run of ``check`` (the bad ones with their reason, the
        others as "moved with <bad file>"), so that the run is redone from nothing."""
        reasons = {p.path: p.reason for p in check.problems}
        root = self.layout.root
        first = check.problems[0].path.relative_to(root).as_posix() if check.problems else "run"
        moved = []
        for p in run_paths(self.layout, check.run_id):
            moved.append(self.put(p, reasons.get(p, f"moved with {first}")))
        return moved
