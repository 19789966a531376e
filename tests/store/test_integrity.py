"""Verified results: the checksums in a record, what makes a run finished, the quarantine."""

from __future__ import annotations

import hashlib
import json

import pandas as pd
import pytest

from carrynet.store.integrity import (
    Quarantine,
    check_run,
    record_checksum,
    seal,
    sha256_file,
)
from carrynet.store.writer import StoreWriter, satisfies

DF = pd.DataFrame({"time_s": [0.0, 0.01, 0.02], "x": [1.0, 2.0, 3.0]})


@pytest.fixture
def store(tmp_path) -> StoreWriter:
    s = StoreWriter(tmp_path)
    s.create()
    s.write_run({"run_id": "abc", "status": "ok", "summary": {"loss_rate": 0.05}}, DF, DF, DF)
    return s


def _edit(path, fn) -> None:
    rec = json.loads(path.read_text())
    fn(rec)
    path.write_text(json.dumps(rec, indent=1))


def test_record_checksum_is_sha256_of_canonical_json_without_itself():
    # canonical JSON of {"b": [1, 2.5], "a": None} without "checksum": sorted keys, no spaces
    expected = hashlib.sha256(b'{"a":null,"b":[1,2.5]}').hexdigest()
    assert record_checksum({"b": (1, 2.5), "a": float("nan"), "checksum": "x"}) == expected
    assert seal({"b": [1, 2.5], "a": None})["checksum"] == expected


def test_a_written_run_carries_the_sha256_of_each_file_and_verifies(store):
    rec = json.loads(store.record_path("abc").read_text())
    assert rec["record_format"] == 3 and rec["files"] == ["trace", "series", "packets"]
    for kind in rec["files"]:
        path = store.file_path(kind, "abc")
        assert rec["sha256"][kind] == hashlib.sha256(path.read_bytes()).hexdigest()
        assert rec["bytes"][kind] == path.stat().st_size
    assert rec["checksum"] == record_checksum(rec)
    chk = check_run(store, "abc")
    assert chk.ok and chk.problems == [] and chk.record == rec
    assert store.is_done("abc")


def test_a_run_without_record_is_not_a_problem(store):
    chk = check_run(store, "nope")
    assert chk.record is None and chk.problems == [] and not chk.ok


def test_a_truncated_file_is_found_by_its_size(store):
    path = store.packets_path("abc")
    n = path.stat().st_size
    path.write_bytes(path.read_bytes()[: n // 2])
    chk = check_run(store, "abc", hash_files=False)
    assert not chk.ok and [p.path for p in chk.problems] == [path]
    assert chk.problems[0].reason == (
        f"packets file has {n // 2} bytes, the record says {n} (truncated or corrupt)"
    )
    assert not store.is_done("abc")


def test_a_changed_byte_is_found_by_the_sha256_only(store):
    path = store.trace_path("abc")
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF  # same size, one bit pattern changed
    path.write_bytes(bytes(data))
    assert check_run(store, "abc", hash_files=False).ok  # the cheap check sees sizes only
    chk = check_run(store, "abc")
    assert chk.problems[0].line(store.root) == (
        "traces/abc.parquet: trace file does not match its checksum (corrupt)"
    )


def test_an_edited_record_is_found(store):
    _edit(store.record_path("abc"), lambda r: r["summary"].update(loss_rate=0.999))
    chk = check_run(store, "abc", hash_files=False)
    assert chk.record is None
    assert chk.problems[0].line(store.root) == (
        "runs/abc.json: record does not match its checksum (edited or corrupt)"
    )


@pytest.mark.parametrize(
    ("edit", "reason"),
    [
        (lambda r: r.pop("checksum"), "record has no checksum (record format 3, written "
         "before checksums)"),
        (lambda r: r.update(complete=False), "record is not marked complete"),
        (lambda r: r.update(run_id="zzz"), "record is the record of another run ('zzz')"),
    ],
)  # fmt: skip
def test_records_that_do_not_finish_the_run(store, edit, reason):
    _edit(store.record_path("abc"), edit)
    assert check_run(store, "abc").problems[0].reason == reason


def test_a_torn_record_and_a_missing_file(store):
    store.series_path("abc").unlink()
    assert (
        check_run(store, "abc").problems[0].reason == "series file missing (listed in the record)"
    )
    store.record_path("abc").write_text('{"run_id": "abc", "sta')
    assert check_run(store, "abc").problems[0].reason.startswith("record cannot be read")


def test_quarantine_moves_every_file_of_the_run_and_deletes_nothing(store):
    sums = {p.name + p.parent.name: sha256_file(p) for p in store.root.rglob("*.*")}
    path = store.trace_path("abc")
    path.write_bytes(path.read_bytes()[:10])
    chk = check_run(store, "abc")
    q = Quarantine(store)
    moved = q.put_run(chk)
    assert len(moved) == 4  # the record, the trace, the series, the packet log
    assert not any(p.exists() for p in (store.record_path("abc"), path))
    assert sorted(p.relative_to(q.dir).as_posix() for p in moved) == [
        "packets/abc.parquet", "runs/abc.json", "series/abc.parquet", "traces/abc.parquet"
    ]  # fmt: skip
    reasons = {m["path"]: m["reason"] for m in json.loads((q.dir / "reasons.json").read_text())}
    assert reasons["traces/abc.parquet"].startswith("trace file has 10 bytes")
    assert reasons["runs/abc.json"] == "moved with traces/abc.parquet"
    # the good files are moved unchanged
    assert sha256_file(q.dir / "packets" / "abc.parquet") == sums["abc.parquetpackets"]
    # a second quarantine (the same second) gets a folder of its own
    store.write_run({"run_id": "abc", "status": "ok"}, None, DF)
    q2 = Quarantine(store)
    q2.put(store.packets_path("abc"), "test")
    assert q2.dir != q.dir and q2.dir.parent == q.dir.parent == store.root / "quarantine"
    assert (q.dir / "packets" / "abc.parquet").is_file()


def test_satisfies():
    ok_lean = {"status": "ok", "files": ["series", "packets"]}
    failed = {"status": "failed", "files": []}
    assert satisfies(ok_lean, retry_failed=True, need_trace=False)
    assert not satisfies(ok_lean, retry_failed=False, need_trace=True)
    assert satisfies(failed, retry_failed=False, need_trace=True)
    assert not satisfies(failed, retry_failed=True, need_trace=False)
