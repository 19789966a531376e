"""Hostile files in a store: FIFOs, devices and links out of the store are refused (stat
before open, bounded reads; nothing hangs), a manifest of the wrong shape or a directory that
is not a store is one line and exit 2, ``verify`` covers the sub-stores (``readings/<name>/``)
and ``report`` names a damaged sub-store file before it draws anything."""

from __future__ import annotations

import json
import os
import shutil

import pytest

from carrynet.cli import main
from carrynet.store.safeio import UnsafeFile, file_problem, read_bytes
from carrynet.store.verify import verify_store

SWEEP = ["sweep", "--scenario", "S0", "--grid", "channel.p_loss=0.01,0.05", "--seeds", "1",
         "--comm-only", "--horizon-s", "10", "--jobs", "1"]  # fmt: skip
pytestmark = pytest.mark.timeout(300)  # a hang fails the test instead of the CI run


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("made") / "store"
    assert main([*SWEEP, "--out", str(out)]) == 0
    return out


@pytest.fixture
def store(made, tmp_path):
    out = tmp_path / "store"
    shutil.copytree(made, out, symlinks=True)
    return out


def _a_record(store):
    return sorted((store / "runs").glob("*.json"))[0]


def test_file_problem_names_each_kind(tmp_path):
    (tmp_path / "f").write_text("x")
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "to_zero").symlink_to("/dev/zero")
    (tmp_path / "to_fifo").symlink_to(tmp_path / "fifo")
    (tmp_path / "dangling").symlink_to(tmp_path / "nothing")
    (tmp_path / "to_f").symlink_to(tmp_path / "f")
    assert file_problem(tmp_path / "f", tmp_path) is None
    assert file_problem(tmp_path / "to_f", tmp_path) is None  # a link inside the store
    assert file_problem(tmp_path / "fifo") == "is a FIFO, not a regular file"
    assert file_problem(tmp_path / "to_zero", tmp_path).startswith(
        "is a symbolic link out of the store (to /dev/zero)"
    )
    assert file_problem(tmp_path / "to_zero") == (
        "is a symbolic link to a character device, not a regular file"
    )
    assert file_problem(tmp_path / "to_fifo", tmp_path) == (
        "is a symbolic link to a FIFO, not a regular file"
    )
    assert file_problem(tmp_path / "dangling", tmp_path) == "is a dangling symbolic link"
    assert file_problem(tmp_path / "nothing") == "missing"
    with pytest.raises(UnsafeFile, match="is a FIFO"):
        read_bytes(tmp_path / "fifo")  # refused, not waited on
    (tmp_path / "big").write_bytes(b"x" * 101)
    with pytest.raises(UnsafeFile, match="more than 100 bytes"):
        read_bytes(tmp_path / "big", limit=100)


def test_a_fifo_record_is_found_by_verify_and_redone_by_the_study(store, capsys):
    rec = _a_record(store)
    rec.unlink()
    os.mkfifo(rec)
    rep = verify_store(store)
    assert not rep.clean
    assert any(p.path == rec and "is a FIFO, not a regular file" in p.reason for p in rep.problems)
    assert main(["verify", str(store)]) == 1
    # the study sets it aside (moved, never read) and redoes the run
    assert main([*SWEEP, "--out", str(store)]) == 0
    assert "is a FIFO" in capsys.readouterr().err
    assert verify_store(store).clean


def test_a_record_linked_to_dev_zero_is_refused_not_read(store):
    rec = _a_record(store)
    rec.unlink()
    rec.symlink_to("/dev/zero")
    rep = verify_store(store)
    assert any("symbolic link out of the store" in p.reason for p in rep.problems)


def test_run_files_and_tables_that_are_fifos_or_links_out_are_refused(store, tmp_path):
    series = sorted((store / "series").iterdir())[0]
    series.unlink()
    os.mkfifo(series)
    outside = tmp_path / "elsewhere.parquet"
    shutil.copy(store / "summary.parquet", outside)
    (store / "summary.parquet").unlink()
    (store / "summary.parquet").symlink_to(outside)
    reasons = [p.line(store) for p in verify_store(store).problems]
    assert any(r.startswith(f"series/{series.name}: series file is a FIFO") for r in reasons)
    assert any(
        r.startswith("summary.parquet: is a symbolic link out of the store") for r in reasons
    )


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        ({"tables": []}, "has 'tables' as a list, not an object"),
        ({"sessions": 5}, "has 'sessions' as a number, not a list"),
        ({"binding": "x"}, "has 'binding' as a string, not an object"),
        ({"sessions": [1]}, "has sessions[0] as a number, not an object"),
    ],
)
def test_a_manifest_of_the_wrong_shape_is_one_line_exit_2(store, capsys, edit, needle):
    path = store / "manifest.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), **edit}))
    for args in (["verify", str(store)], ["report", str(store)], [*SWEEP, "--out", str(store)]):
        capsys.readouterr()
        assert main(args) == 2, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0] and "internal error" not in err[0], (args, err)
    assert not (store / "report").exists()  # the report drew nothing


def test_a_directory_holding_only_an_empty_manifest_is_not_a_store(tmp_path, capsys):
    (tmp_path / "manifest.json").write_text("{}")
    assert main(["verify", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has none of a store manifest's keys" in err[0]
    assert main(["verify", str(tmp_path / "nothing")]) == 2
    assert "is not a carrynet result store" in capsys.readouterr().err


def test_verify_covers_the_readings_sub_stores(made, tmp_path):
    out = tmp_path / "store"
    shutil.copytree(made, out)
    shutil.copytree(made, out / "readings" / "alt")
    rep = verify_store(out)
    assert rep.clean and [s.root for s in rep.subs] == [out / "readings" / "alt"]
    assert rep.subs[0].n_runs_ok == rep.n_runs_ok == verify_store(made).n_runs_ok
    rec = _a_record(out / "readings" / "alt")
    rec.write_text(rec.read_text().replace('"ok"', '"bad"', 1))
    rep = verify_store(out)
    assert not rep.clean and rep.problems == []  # the main store is fine, its reading is not
    assert (
        f"readings/alt/runs/{rec.name}: record does not match its checksum (edited or "
        "corrupt)" in [p.line(out) for p in rep.all_problems]
    )
    assert main(["verify", str(out)]) == 1


def test_report_names_a_damaged_sub_store_file_before_drawing(made, tmp_path, capsys):
    out = tmp_path / "store"
    shutil.copytree(made, out)
    shutil.copytree(made, out / "readings" / "alt")
    summary = out / "readings" / "alt" / "summary.parquet"
    summary.write_bytes(summary.read_bytes()[:100])  # half-written
    assert main(["report", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(summary) in err[0], err
    assert not (out / "report").exists() and not (out / "report.html").exists()
