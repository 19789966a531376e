"""OS errors in words with their path, never ``[Errno N]``; a disk that fills up mid-study
(an injected fault: ``os.fsync`` fails with ENOSPC after k files) stops the study in one line
naming the file, leaves a consistent store, and the same command then resumes it."""

from __future__ import annotations

import errno
import os
import re

import pandas as pd

from carrynet.cli import main
from carrynet.store.oserrors import cause, describe, with_path
from carrynet.store.verify import verify_store

SWEEP = ["sweep", "--scenario", "S0", "--grid", "channel.p_loss=0.01,0.05,0.1", "--seeds", "1",
         "--comm-only", "--horizon-s", "10", "--jobs", "1"]  # fmt: skip


def test_an_os_error_is_said_in_words_with_its_path():
    e = OSError(errno.ENOSPC, "No space left on device", "/r/runs/x.json")
    assert describe(e) == "/r/runs/x.json: no space left on device"
    assert describe(OSError(errno.EROFS, "Read-only file system")) == "read-only file system"
    assert cause(OSError("[Errno 27] File too large")) == "file too large"
    ren = OSError(errno.EXDEV, "Invalid cross-device link", "/a", None, "/b")
    assert describe(ren) == "/a -> /b: invalid cross-device link"
    # a write to an open file has no path: the writer adds it
    assert with_path(OSError(errno.EFBIG, "File too large"), "/t.parquet").filename == (
        "/t.parquet"
    )
    assert describe(OSError(errno.ENOSPC, "x", "/a\nb")) == "/a\\nb: x"  # shown escaped


def _runs(out) -> pd.DataFrame:
    df = pd.read_parquet(out / "runs.parquet").drop(columns=["wall_s"])
    return df.sort_values(["cell", "seed"]).reset_index(drop=True)


def test_a_full_disk_mid_study_is_one_line_and_the_study_resumes(tmp_path, monkeypatch, capsys):
    ref = tmp_path / "ref"
    assert main([*SWEEP, "--out", str(ref)]) == 0
    out = tmp_path / "full"
    real_replace, calls = os.replace, {"n": 0}

    def replace_filling_up(src, dst):  # the disk fills mid-way through run 2: its second file
        # (a run's own files are not fsynced, so the fault is injected where every file of
        # the store is put in place: the rename of its temporary file)
        if any((out / "runs").glob("*.json")):
            calls["n"] += 1
            if calls["n"] > 1:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_replace(src, dst)

    capsys.readouterr()
    monkeypatch.setattr(os, "replace", replace_filling_up)
    assert main([*SWEEP, "--out", str(out)]) == 1
    monkeypatch.setattr(os, "replace", real_replace)
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert re.fullmatch(
        rf"carrynet: error: {re.escape(str(out))}/(traces|series|packets|runs)/\S+: no space "
        r"left on device \(the store is consistent; rerun the same command to resume once you free "
        r"some space\)",
        err,
    ), err
    assert "[Errno" not in err
    assert not list(out.rglob("*.tmp"))  # no half-written file
    rep = verify_store(out)  # what was written is whole
    assert rep.clean, rep.lines()
    assert rep.n_runs_ok == 1
    # the same command resumes: the store equals an uninterrupted one
    assert main([*SWEEP, "--out", str(out)]) == 0
    assert verify_store(out).clean
    pd.testing.assert_frame_equal(_runs(out), _runs(ref))


def test_an_output_cut_short_leaves_no_file(tmp_path, monkeypatch, capsys):
    # the trace writer fails half-way (a file-size limit): no truncated t.parquet is left
    def half_then_too_large(self, path, *a, **k):
        path.write(b"PAR1" + b"x" * 1000)
        raise OSError(errno.EFBIG, os.strerror(errno.EFBIG))

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(pd.DataFrame, "to_parquet", half_then_too_large)
    assert main(["run", "S0", "--comm-only", "--trace", "t.parquet", "--json", "s.json"]) == 1
    assert capsys.readouterr().err.strip() == "carrynet: error: t.parquet: file too large"
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no t.parquet, no temporary file
