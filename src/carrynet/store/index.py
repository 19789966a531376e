"""The store's index of verified runs, ``index.json``: what a resuming study needs of each run
without reading its record or hashing its files again.

A run is checked in full once (:func:`carrynet.store.integrity.check_run`, files hashed, or
written by this carrynet); its entry then keeps the small part of its record that a study
uses (:data:`ENTRY_KEYS`: status, error, summary, the files it lists, ``wall_s``, its
checksum) and the signature of the record and of each file (:func:`signature`: the
``lstat`` mode, size, modification time in ns and inode). A later study trusts an entry only
when every signature is unchanged, and when every file was last modified at least
:data:`RACY_NS` before the index was written (a file changed within the clock tick of its
indexing could keep its signature: it is checked again). Anything else (no entry, another
signature, a damaged index) falls back to the full check, so the index only ever saves work:
it never makes a run count as done that the full check would refuse, except a file whose
bytes changed behind an unchanged size, time and inode (bit rot), which ``carrynet verify``
(every file hashed) finds.

Format: one header line ``{"format": 1, "written_ns": T, "sha256": H}`` then the JSON body
``{run_id: {"sig": [[mode, size, mtime_ns, ino], ...], "rec": {...}}}`` (record first, then
the files in the record's order), ``H`` the sha256 of the body's bytes. The file is written
atomically and durably (:func:`carrynet.store.files.atomic_write_bytes`) by the writer that
holds the store's lock; a header or body that does not check is ignored (the index is
rebuilt as the runs are checked).
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import sys
import time
from typing import IO, Any

from carrynet.store.files import atomic_write
from carrynet.store.layout import RUN_FILES, Layout
from carrynet.store.safeio import UnsafeFile, read_bytes

INDEX = "index.json"
INDEX_FORMAT = 1
#: What an entry keeps of a record: what a study's row, its resume decision
#: (:func:`carrynet.store.writer.satisfies`) and a dry run's estimate need.
ENTRY_KEYS = (
    "run_id", "status", "error", "summary", "comm_only", "carrynet_version", "files",
    "wall_s", "checksum",
)  # fmt: skip
#: A file modified less than this before the index was written is checked again (2 s: the
#: coarsest modification-time resolution of a common file system, FAT's).
RACY_NS = 2_000_000_000
#: The largest index read (about 1.5 KiB a run: some 700,000 runs).
MAX_INDEX_BYTES = 1 << 30

Sig = list[int]


def signature(path: os.PathLike | str) -> Sig | None:
    """``[mode, size, mtime_ns, inode]`` of ``path`` (``lstat``: a link is not followed), or
    None when it is missing or not a regular file (such a run is always checked in full)."""
    try:
        st = os.lstat(path)
    except OSError:
        return None
    if not stat.S_ISREG(st.st_mode):
        return None
    return [st.st_mode, st.st_size, st.st_mtime_ns, st.st_ino]


def run_signatures(layout: Layout, run_id: str, files: list[str]) -> list[Sig] | None:
    """The signatures of the run's record and of each of its ``files`` (in that order), or
    None when one is missing or not a regular file."""
    dirs = _dirs(layout)
    sigs = []
    for kind, ext in (("record", ".json"), *((k, ".parquet") for k in files)):
        where = dirs.get(kind)
        sig = None if where is None else signature(f"{where}{os.sep}{run_id}{ext}")
        if sig is None:
            return None
        sigs.append(sig)
    return sigs


def _dirs(layout: Layout) -> dict[str, str]:
    """The directory (a string: no path object per file) of each kind of a run's files."""
    dirs = layout.__dict__.get("_index_dirs")
    if dirs is None:
        dirs = {"record": str(layout.runs_dir)}
        dirs.update((k, str(layout.file_path(k, "x").parent)) for k in RUN_FILES)
        layout.__dict__["_index_dirs"] = dirs
    return dirs


def entry_record(record: dict[str, Any]) -> dict[str, Any]:
    """The part of a verified record an entry keeps (:data:`ENTRY_KEYS`)."""
    return {k: record[k] for k in ENTRY_KEYS if k in record}


def index_entry(layout: Layout, record: dict[str, Any]) -> dict[str, Any] | None:
    """The entry of a record just verified or written: its :func:`entry_record` and the
    signatures of its files as they are now (None when one is not a regular file)."""
    sigs = run_signatures(layout, record["run_id"], list(record.get("files", [])))
    return None if sigs is None else {"sig": sigs, "rec": entry_record(record)}


#: Strings at most this long are interned by :func:`compact_entry` (a status, a version, a
#: file kind, a scenario's name; never a run id or a checksum, which are each run's own).
SHORT_STR = 12


def compact_entry(entry: Any) -> Any:
    """``entry`` (an :func:`index_entry`, as a worker's result brings it: unpickled, with
    its own copy of every key) with its dict keys and short strings interned
    (:func:`sys.intern`), so that every entry a study keeps shares them: the same values,
    about half the memory of a fresh entry. Lists stay lists (the index's JSON)."""
    t = type(entry)
    if t is dict:
        return {
            sys.intern(k) if type(k) is str else k: v if type(v) in _NUMBERS else compact_entry(v)
            for k, v in entry.items()
        }
    if t is list:
        return [v if type(v) in _NUMBERS else compact_entry(v) for v in entry]
    if t is str and len(entry) <= SHORT_STR:
        return sys.intern(entry)
    return entry


_NUMBERS = frozenset((float, int, bool, type(None)))  # kept as they are, without a call


class RunIndex:
    """The index of the store ``layout`` (read at the first :meth:`lookup`); entries added
    by :meth:`add` are trusted in this process and written by :meth:`flush`."""

    def __init__(self, layout: Layout):
        self.layout = layout
        self.path = layout.root / INDEX
        self._entries: dict[str, dict[str, Any]] | None = None
        self._fresh: set[str] = set()  # checked in this process: no racy test
        self._written_ns = 0
        self._dirty = False

    def _load(self) -> dict[str, dict[str, Any]]:
        if self._entries is None:
            entries, self._written_ns = read_index(self.path)
            self._entries = entries or {}
        return self._entries

    def __len__(self) -> int:
        return len(self._load())

    def lookup(self, run_id: str) -> dict[str, Any] | None:
        """The entry's record (:func:`entry_record`) when the entry can be trusted (see the
        module), else None: the run must be checked in full."""
        entry = self._load().get(run_id)
        if entry is None:
            return None
        rec, sigs = entry.get("rec"), entry.get("sig")
        if not isinstance(rec, dict) or rec.get("run_id") != run_id or not isinstance(sigs, list):
            return None
        now = run_signatures(self.layout, run_id, list(rec.get("files") or []))
        if now is None or now != sigs:
            return None
        if run_id not in self._fresh and any(
            s[2] >= self._written_ns - RACY_NS for s in now
        ):  # fmt: skip
            return None
        return rec

    def add(self, run_id: str, entry: dict[str, Any] | None) -> None:
        """Record ``entry`` (:func:`index_entry`; None drops the run's entry)."""
        entries = self._load()
        if entry is None:
            self.drop(run_id)
            return
        entries[run_id] = entry
        self._fresh.add(run_id)
        self._dirty = True

    def drop(self, run_id: str) -> None:
        """Forget the run (it is redone, or was set aside)."""
        if self._load().pop(run_id, None) is not None:
            self._dirty = True
        self._fresh.discard(run_id)

    def flush(self) -> bool:
        """Write the index when it changed (atomically, durably); returns whether it did."""
        if not self._dirty or self._entries is None:
            return False
        written_ns = time.time_ns()
        atomic_write(self.path, lambda fh: write_index(fh, self._entries or {}, written_ns))
        self._dirty = False
        return True


def _head(written_ns: int, sha256: str) -> bytes:
    head = {"format": INDEX_FORMAT, "written_ns": written_ns, "sha256": sha256}
    return json.dumps(head).encode() + b"\n"


def write_index(fh: IO[bytes], entries: dict[str, Any], written_ns: int) -> None:
    """Write the index file of ``entries`` to the seekable ``fh``: the header, then the body
    entry by entry (the bytes of ``json.dumps(entries, separators=(",", ":"))``, never held
    whole: a large study's index is several MiB), hashed as it goes; the header is written
    first with a placeholder of the same length for its sha256, then again in place."""
    fh.write(_head(written_ns, "0" * 64))
    enc = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode
    h = hashlib.sha256()
    sep = "{"
    for rid, entry in entries.items():
        chunk = f"{sep}{enc(rid)}:{enc(entry)}".encode()
        h.update(chunk)
        fh.write(chunk)
        sep = ","
    end = b"}" if sep == "," else b"{}"
    h.update(end)
    fh.write(end)
    fh.seek(0)
    fh.write(_head(written_ns, h.hexdigest()))


def read_index(path: os.PathLike) -> tuple[dict[str, dict[str, Any]] | None, int]:
    """``(entries, written_ns)`` of the index file; ``(None, 0)`` when it is missing, not a
    regular file, or does not check (its format, its sha256)."""
    try:
        data = read_bytes(path, limit=MAX_INDEX_BYTES)
    except (OSError, UnsafeFile):
        return None, 0
    head_bytes, _, body = data.partition(b"\n")
    try:
        head = json.loads(head_bytes)
        if not (
            isinstance(head, dict)
            and head.get("format") == INDEX_FORMAT
            and isinstance(head.get("written_ns"), int)
            and head.get("sha256") == hashlib.sha256(body).hexdigest()
        ):
            return None, 0
        entries = json.loads(body)
    except ValueError:
        return None, 0
    if not isinstance(entries, dict):
        return None, 0
    return entries, head["written_ns"]


def index_disagreements(entries: dict[str, Any], records: dict[str, dict[str, Any]]) -> list[str]:
    """The run ids whose entry does not hold what their verified record (``records``, by run
    id) says (:func:`entry_record`): an index edited behind its checksum."""
    return sorted(
        rid
        for rid, entry in entries.items()
        if rid in records
        and (not isinstance(entry, dict) or entry.get("rec") != entry_record(records[rid]))
    )
