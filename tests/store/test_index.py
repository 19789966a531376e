"""The store's index of verified runs (``index.json``): an entry is trusted only while the
record and the files keep the signatures they had when the run was checked, and a damaged
index is ignored (every run is then checked in full, as without one)."""

from __future__ import annotations

import json
import os
import time

import pandas as pd
import pytest

import carrynet.store.writer as writer_mod
from carrynet.store.index import INDEX, RACY_NS, RunIndex, index_entry, signature
from carrynet.store.integrity import Quarantine
from carrynet.store.writer import StoreWriter

DF = pd.DataFrame({"time_s": [0.0, 0.01, 0.02], "x": [1.0, 2.0, 3.0]})
OLD_S = 100.0  # how long ago the files were "written" (far beyond RACY_NS)


def _age(store: StoreWriter, run_id: str, seconds: float) -> None:
    """Set the mtime of the run's record and files to ``seconds`` ago."""
    t = time.time() - seconds
    for p in (store.record_path(run_id), store.trace_path(run_id), store.packets_path(run_id)):
        if p.exists():
            os.utime(p, (t, t))


@pytest.fixture
def store(tmp_path) -> StoreWriter:
    s = StoreWriter(tmp_path)
    s.create()
    s.write_run({"run_id": "abc", "status": "ok", "summary": {"m": 0.5}, "wall_s": 0.1},
                DF, DF)  # fmt: skip
    _age(s, "abc", OLD_S)
    assert s.verified("abc") is not None  # checked in full once, and indexed
    s.write_manifest({"status": "running"})  # writes the index first
    return s


def _fresh(store: StoreWriter) -> StoreWriter:
    """The same store as a new process opens it (the index read from its file)."""
    return StoreWriter(store.root)


def _no_full_check(monkeypatch) -> None:
    def refuse(*a, **k):
        raise AssertionError("a run was checked in full")

    monkeypatch.setattr(writer_mod, "check_run", refuse)


def test_an_indexed_run_is_not_read_again(store, monkeypatch):
    assert (store.root / INDEX).is_file()
    _no_full_check(monkeypatch)
    rec = _fresh(store).verified("abc")
    # the entry keeps what a study's row and its resume decision need, not the config
    assert rec["status"] == "ok" and rec["summary"] == {"m": 0.5}
    assert rec["files"] == ["trace", "packets"] and rec["wall_s"] == 0.1
    assert set(rec) == {"run_id", "status", "summary", "files", "wall_s", "checksum"}


def test_the_entry_equals_the_record_it_stands_for(store):
    full = json.loads(store.record_path("abc").read_text())
    entry = RunIndex(store).lookup("abc")
    assert entry == {k: full[k] for k in entry}


@pytest.mark.parametrize(
    "damage",
    [
        # same size, another byte, another mtime: the signature's time differs
        lambda p: (p.write_bytes(bytes([p.read_bytes()[0] ^ 1]) + p.read_bytes()[1:]),
                   os.utime(p, (time.time() - 50, time.time() - 50))),
        # another size, the old mtime given back: the signature's size differs
        lambda p: (t := p.stat().st_mtime_ns, p.write_bytes(p.read_bytes()[:-1]),
                   os.utime(p, ns=(t, t))),
        # replaced by a copy with the same bytes and mtime: the inode differs
        lambda p: (t := p.stat().st_mtime_ns, c := p.with_suffix(".copy"),
                   c.write_bytes(p.read_bytes()), os.utime(c, ns=(t, t)), os.replace(c, p)),
    ],
    ids=["same-size-edit", "truncated-same-mtime", "new-inode"],
)  # fmt: skip
def test_a_changed_file_is_checked_in_full(store, damage):
    damage(store.trace_path("abc"))
    assert RunIndex(store).lookup("abc") is None
    s = _fresh(store)
    q = Quarantine(s)
    got = s.verified("abc", quarantine=q, notify=lambda m: None)
    if got is None:  # the bytes changed: the full check sets the run aside
        assert q.moved and not s.record_path("abc").exists()
        assert s.index.lookup("abc") is None  # and forgets it
    else:  # same bytes under a new inode: verified again, indexed again
        assert got["checksum"] == json.loads(s.record_path("abc").read_text())["checksum"]


def test_a_file_modified_near_the_indexing_is_checked_again(tmp_path):
    s = StoreWriter(tmp_path)
    s.create()
    s.write_run({"run_id": "abc", "status": "ok", "summary": {}}, None, DF)
    assert s.verified("abc") is not None
    assert s.index.lookup("abc") is not None  # checked in this process: trusted here
    s.write_manifest({})
    # a file written less than RACY_NS before the index could change within its clock tick
    assert _fresh(s).index.lookup("abc") is None
    _age(s, "abc", 2 * RACY_NS / 1e9)
    assert _fresh(s).index.lookup("abc") is None  # its signature (mtime) changed meanwhile


def test_a_damaged_or_hostile_index_is_ignored(store):
    path = store.root / INDEX
    data = bytearray(path.read_bytes())
    data[-5] ^= 0x01  # inside the body: its sha256 no longer matches the header
    path.write_bytes(bytes(data))
    assert len(RunIndex(store)) == 0
    path.write_text("not json\n{}")
    assert len(RunIndex(store)) == 0
    path.unlink()
    os.mkfifo(path)  # never opened (a FIFO would block a reader)
    assert len(RunIndex(store)) == 0
    s = _fresh(store)
    assert s.verified("abc") is not None  # checked in full instead


def test_a_record_that_is_a_link_is_never_indexed(store):
    rec = store.record_path("abc")
    os.replace(rec, store.root / "elsewhere.json")
    rec.symlink_to(store.root / "elsewhere.json")
    assert signature(rec) is None and index_entry(store, {"run_id": "abc"}) is None
    assert RunIndex(store).lookup("abc") is None


def test_an_adopted_run_is_indexed_in_the_new_store(store, tmp_path, monkeypatch):
    other = StoreWriter(tmp_path / "other")
    other.create()
    _no_full_check(monkeypatch)  # the source's index answers for it; hard links keep it
    assert other.adopt_run(store, "abc")
    assert other.index.lookup("abc") is not None
    assert not other.adopt_run(store, "abc")  # it has the record now: nothing read


def _rewrite_index(path, edit) -> None:
    """Edit the index's entries and give it a header that checks (an edit behind its
    checksum)."""
    import hashlib

    head, _, body = path.read_bytes().partition(b"\n")
    entries = json.loads(body)
    edit(entries)
    body = json.dumps(entries).encode()
    head = dict(json.loads(head), sha256=hashlib.sha256(body).hexdigest())
    path.write_bytes(json.dumps(head).encode() + b"\n" + body)


def test_verify_finds_an_index_edited_behind_its_checksum(store):
    from carrynet.store.verify import verify_store

    assert verify_store(store.root).clean
    path = store.root / INDEX
    _rewrite_index(path, lambda e: e["abc"]["rec"]["summary"].update(m=0.9))
    rep = verify_store(store.root)
    assert [p.line(store.root) for p in rep.problems] == [
        "index.json: 1 entries disagree with their verified records (first abc: edited "
        "behind its checksum); delete it, the next study writes it again"
    ]
    path.write_bytes(path.read_bytes()[:-3])  # torn: its sha256 fails, a study ignores it
    rep = verify_store(store.root)
    assert rep.clean and any(n.startswith("index.json does not check") for n in rep.notes)
