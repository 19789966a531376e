"""The study process's per-run memory: the runs table gathered column by column equals the
table built from every row's dict (the plain reference, ``pd.DataFrame(list_of_rows)``), and
the index entries a study keeps share their keys and short strings."""

from __future__ import annotations

import math
import pickle
import sys

import numpy as np
import pandas as pd
import pytest

from carrynet.store import tables
from carrynet.store.index import compact_entry
from carrynet.store.tables import build_runs_table

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1] / "store"))
from test_tables import _store  # noqa: E402  (the hand-made store of the tables' tests)


def _reference_runs_table(layout, rows, lost=None, records=None) -> pd.DataFrame:
    """The runs table as built before: every row's dict kept, then one DataFrame."""
    frames = []

    class Rows(tables._Columns):
        def add(self, row):
            frames.append(dict(row))

        def frame(self):
            return pd.DataFrame(frames)

    orig = tables._Columns
    tables._Columns = Rows
    try:
        return build_runs_table(layout, rows, lost, records)
    finally:
        tables._Columns = orig


def test_columns_equal_a_frame_of_the_rows():
    # keys first seen late (b at row 1, c at row 2), missing ones (nan), None, mixed kinds
    rows = [
        {"a": 1, "s": "x", "f": 0.5},
        {"a": 2, "b": None, "s": None, "f": None},
        {"a": 3, "c": True, "s": "y"},
        {"a": 4, "b": 2.5, "c": None, "f": float("nan")},
    ]
    cols = tables._Columns()
    for r in rows:
        cols.add(r)
    got, want = cols.frame(), pd.DataFrame(rows)
    assert list(got.columns) == ["a", "s", "f", "b", "c"]  # the order of first appearance
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    assert got["b"].isna().tolist() == [True, True, True, False]  # missing and None: nan
    assert got.dtypes.to_dict() == want.dtypes.to_dict()
    assert tables._Columns().frame().empty


def test_runs_table_equals_the_row_by_row_reference(tmp_path):
    store, rows = _store(tmp_path)
    lost = {"ref3": "BrokenProcessPool: worker died"}
    store.record_path("ref3").unlink()  # no record: a failed row without metrics
    got = build_runs_table(store, rows, lost)
    want = _reference_runs_table(store, rows, lost)
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    assert got.dtypes.to_dict() == want.dtypes.to_dict()
    assert got.loc[got["run_id"] == "x3", "status"].item() == "failed"
    assert math.isnan(got.loc[got["run_id"] == "ref3", "m"].item())


def test_compact_entry_shares_keys_and_strings():
    entry = {"sig": [[33188, 10, 5, 7]], "rec": {"run_id": "ab" * 8, "status": "ok",
             "files": ["series"], "summary": {"loss_rate": 0.25, "airtime_s": [1.0]}}}  # fmt: skip
    a, b = (compact_entry(pickle.loads(pickle.dumps(entry))) for _ in range(2))
    assert a == entry and b == entry  # the same values
    ka, kb = next(iter(a["rec"]["summary"])), next(iter(b["rec"]["summary"]))
    assert ka is kb  # one key object for every entry, not one per unpickled result
    assert a["rec"]["status"] is b["rec"]["status"]
    assert a["rec"]["files"][0] is b["rec"]["files"][0]
    assert compact_entry(None) is None


@pytest.mark.parametrize("value", [np.float64(0.5), 3, None, "x" * 200])
def test_compact_entry_keeps_values(value):
    entry = {"sig": [], "rec": {"summary": {"v": value}}}
    assert compact_entry(entry)["rec"]["summary"]["v"] == value


@pytest.mark.parametrize("n", [0, 1, 3])
def test_index_written_entry_by_entry_is_the_whole_dump(tmp_path, n):
    import io
    import json

    from carrynet.store.index import read_index, write_index

    entries = {f"r{i}": {"sig": [[1, 2, 3, i]], "rec": {"run_id": f"r{i}", "x": 0.1 * i, "é": None}}
               for i in range(n)}  # fmt: skip
    buf = io.BytesIO()
    write_index(buf, entries, 1_700_000_000_000_000_000)
    head, _, body = buf.getvalue().partition(b"\n")
    assert body == json.dumps(entries, separators=(",", ":"), allow_nan=False).encode()
    (tmp_path / "index.json").write_bytes(buf.getvalue())
    assert read_index(tmp_path / "index.json") == (entries, 1_700_000_000_000_000_000)


class _FakePool:
    """Runs each task at once in a Future; refuses submissions after ``break_after``."""

    def __init__(self, break_after: int | None = None):
        self.live: list = []
        self.most = 0
        self.n = 0
        self.break_after = break_after

    def submit(self, fn, *args):
        from concurrent.futures import Future
        from concurrent.futures.process import BrokenProcessPool

        if self.break_after is not None and self.n >= self.break_after:
            raise BrokenProcessPool("a worker died")
        self.n += 1
        fut: Future = Future()
        self.live = [f for f in self.live if not f.done()] + [fut]
        self.most = max(self.most, len(self.live))
        fut.set_result(fn(*args))
        return fut


def _runner(pool):
    from carrynet.experiments.executors import ProcessPoolRunner

    r = ProcessPoolRunner.__new__(ProcessPoolRunner)
    r.jobs, r.pool = 1, pool
    return r


def test_pool_keeps_a_window_of_tasks_and_yields_each_once():
    pool = _FakePool()
    runner = _runner(pool)
    got = dict(runner.run(lambda x: {"x": 2 * x}, [(i,) for i in range(50)]))
    assert got == {i: {"x": 2 * i} for i in range(50)}  # every task once, with its result
    assert runner.window == 8  # max(4 x 1 worker, 8)
    assert pool.most <= runner.window


def test_a_broken_pool_gives_its_error_for_every_task_left():
    runner = _runner(_FakePool(break_after=5))
    got = dict(runner.run(lambda x: x, [(i,) for i in range(12)]))
    assert sorted(got) == list(range(12))
    assert [got[i] for i in range(5)] == [0, 1, 2, 3, 4]
    assert all(type(got[i]).__name__ == "BrokenProcessPool" for i in range(5, 12))


def test_a_run_file_is_written_whole_with_no_temporary_left(tmp_path, monkeypatch):
    import errno
    import os

    from carrynet.store import files

    p = tmp_path / "a.parquet"
    files.atomic_write_bytes(p, b"x" * 100_000, durable=False)
    files.atomic_write_bytes(p, b"new", durable=False)  # over an older one
    assert p.read_bytes() == b"new"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["a.parquet"]
    assert (p.stat().st_mode & 0o777) == 0o666 & ~files._UMASK  # atomic_write's mode
    # its temporary name taken (a killed writer's, same pid and counter): the slow path
    nxt = next(files._counter) + 1
    stale = tmp_path / f".b.parquet.{os.getpid()}-{nxt}{files.TMP_SUFFIX}"
    stale.write_bytes(b"stale")
    files.atomic_write_bytes(tmp_path / "b.parquet", b"b", durable=False)
    assert (tmp_path / "b.parquet").read_bytes() == b"b"
    assert stale.read_bytes() == b"stale"  # never opened (clean_temp removes it later)
    stale.unlink()

    # a full disk at the rename: named, and no temporary left behind
    def full(src, dst):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "replace", full)
    with pytest.raises(OSError, match="c.parquet"):
        files.atomic_write_bytes(tmp_path / "c.parquet", b"c", durable=False)
    monkeypatch.undo()
    assert not (tmp_path / "c.parquet").exists()
    assert [q.name for q in tmp_path.iterdir() if q.name.startswith(".c.")] == []
