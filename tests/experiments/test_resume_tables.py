"""A resumed store's tables equal a fresh store's whether the resume finds its runs by the
index, checks them in full, or runs some again: byte for byte when nothing runs again, and
else exactly but for the wall-clock metric ``wall_s`` of the runs run again (which is what
the tables rebuilt from every record give, byte for byte). The summary is updated (the cells
whose runs did not change keep their rows), not rebuilt."""

from __future__ import annotations

import shutil

import pandas as pd
import pytest

import carrynet.store.index as index_mod
import carrynet.store.tables as tables_mod
import carrynet.store.writer as writer_mod
from carrynet.experiments.definitions import grid_experiment
from carrynet.experiments.study import horizon_overrides, plan, sweep
from carrynet.store.files import parquet_bytes
from carrynet.store.index import INDEX

GRID = {"channel.p_loss": [0.02, 0.05, 0.1]}
TABLES = ("runs.parquet", "summary.parquet")


def _sweep(out):
    return sweep("S1", GRID, seeds=3, comm_only=True, horizon_s=10.0, out_dir=out, jobs=1)


def _tables(out) -> dict[str, bytes]:
    return {name: (out / name).read_bytes() for name in TABLES}


def _rebuilt(out) -> dict[str, bytes]:
    """The two tables built whole from the store's records (no index, no previous summary)."""
    exp = grid_experiment("S1", GRID)
    rows = plan([exp], 3, comm_only=True, overrides=horizon_overrides(10.0))
    runs = tables_mod.build_runs_table(writer_mod.StoreWriter(out), rows)
    summary = tables_mod.build_summary_table(runs, [exp])
    return {"runs.parquet": parquet_bytes(runs), "summary.parquet": parquet_bytes(summary)}


def _same_but_wall(out, fresh_out) -> None:
    """The tables of ``out`` equal ``fresh_out``'s exactly, the ``wall_s`` metric aside."""
    for name in TABLES:
        got, want = pd.read_parquet(out / name), pd.read_parquet(fresh_out / name)
        if name == "runs.parquet":
            got, want = got.drop(columns="wall_s"), want.drop(columns="wall_s")
        else:
            got = got[got["metric"] != "wall_s"].reset_index(drop=True)
            want = want[want["metric"] != "wall_s"].reset_index(drop=True)
        pd.testing.assert_frame_equal(got, want, check_exact=True)


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    out = tmp_path_factory.mktemp("fresh") / "s"
    res = _sweep(out)
    assert res.manifest["n_executed"] == 9
    return out, _tables(out)


@pytest.fixture
def computed(monkeypatch):
    """The cells whose summary rows are computed (not taken from the previous summary)."""
    cells: list[str] = []
    real = tables_mod._cell_rows

    def spy(exp, cell, *a, **k):
        cells.append(cell.name)
        return real(exp, cell, *a, **k)

    monkeypatch.setattr(tables_mod, "_cell_rows", spy)
    return cells


def _delete(out, runs, cells) -> list[str]:
    """Delete the first seed's record of each of ``cells``; returns their run ids."""
    rids = [runs.loc[runs["cell"] == c, "run_id"].iloc[0] for c in cells]
    for rid in rids:
        (out / "runs" / f"{rid}.json").unlink()
    return rids


def test_runs_run_again_update_the_summary_and_the_tables_equal_a_fresh_stores(
    fresh, tmp_path, monkeypatch, computed
):
    src, want = fresh
    out = tmp_path / "s"
    shutil.copytree(src, out)  # new inodes: the copy's index is checked once, in full
    res = _sweep(out)
    assert res.manifest["n_executed"] == 0 and _tables(out) == want
    monkeypatch.setattr(index_mod, "RACY_NS", 0)  # no clock tick to wait for in a test
    # the grid's first cell is every cell's reference (the paired differences)
    ref, mid, last = sorted(res.runs["cell"].unique(), key=lambda c: float(c.split("=")[1]))
    _delete(out, res.runs, [last])
    computed.clear()
    assert _sweep(out).manifest["n_executed"] == 1
    assert computed == [last]  # the other cells' rows are kept as they were
    assert _tables(out) == _rebuilt(out)  # what a rebuild gives, byte for byte
    _same_but_wall(out, src)
    _delete(out, res.runs, [ref, mid])
    computed.clear()
    assert _sweep(out).manifest["n_executed"] == 2
    assert computed == [ref, mid, last]  # the reference changed: every difference with it
    assert _tables(out) == _rebuilt(out)
    _same_but_wall(out, src)


def test_a_resume_without_its_index_checks_every_run_and_gives_the_same_tables(fresh, tmp_path):
    src, _ = fresh
    out = tmp_path / "s"
    shutil.copytree(src, out)
    (out / INDEX).unlink()
    runs = _sweep(out).runs
    _delete(out, runs, [runs["cell"].iloc[0]])
    res = _sweep(out)
    assert res.manifest["n_executed"] == 1
    assert _tables(out) == _rebuilt(out)
    _same_but_wall(out, src)
    assert (out / INDEX).is_file()


def test_a_no_op_resume_reads_no_record(fresh, tmp_path, monkeypatch):
    src, want = fresh
    out = tmp_path / "s"
    shutil.copytree(src, out)
    _sweep(out)  # the copy: checked in full once, indexed
    monkeypatch.setattr(index_mod, "RACY_NS", 0)

    def refuse(*a, **k):
        raise AssertionError("a record was checked in full")

    monkeypatch.setattr(writer_mod, "check_run", refuse)
    res = _sweep(out)
    assert res.manifest["n_executed"] == 0 and res.manifest["n_resumed"] == 9
    assert _tables(out) == want
