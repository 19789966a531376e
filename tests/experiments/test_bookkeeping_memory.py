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
