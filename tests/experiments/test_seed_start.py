"""``--seed-start S`` on ``reproduce`` and ``sweep``: the seeds are S..S+R-1 (held-out seeds),
the first of them keeps its trace, and the same (configuration, seed) is the same run
whatever S (run keys carry the seed, not its position)."""

from __future__ import annotations

import contextlib
import io

import pandas as pd

from carrynet.cli import main
from carrynet.experiments.definitions import select_experiments
from carrynet.experiments.study import plan, sweep

QUICK = ["--comm-only", "--horizon-s", "20", "--no-report"]


def test_plan_seeds_start_at_s():
    exps = select_experiments(["sens_kp"])
    rows = plan(exps, 3, comm_only=True, seed_start=7)
    assert sorted({r.seed for r in rows}) == [7, 8, 9]
    # seeds 7..9 planned from 0 or from 7 are the same runs (the key holds the seed)
    base = {(r.cell.name, r.seed): r.run_id for r in plan(exps, 10, comm_only=True)}
    assert all(base[(r.cell.name, r.seed)] == r.run_id for r in rows)


def test_sweep_seed_start(tmp_path):
    res = sweep(
        "S0",
        {"sampling.t_fixed_s": [0.05, 0.08]},
        seeds=2,
        seed_start=5,
        out_dir=tmp_path,
        comm_only=True,
        horizon_s=20,
        jobs=1,
    )
    assert sorted(res.runs["seed"].unique()) == [5, 6]
    assert res.manifest["seeds"] == [5, 6]
    assert res.manifest["binding"]["options"]["seed_start"] == 5
    traces = {p.stem for p in (tmp_path / "traces").glob("*.parquet")}
    first = set(res.runs.loc[res.runs["seed"] == 5, "run_id"])
    assert traces == first  # --traces first: seed S of each configuration


def test_reproduce_cli_seed_start(tmp_path):
    out = tmp_path / "r"
    with contextlib.redirect_stderr(io.StringIO()):
        rc = main(
            [
                "reproduce",
                *QUICK,
                "--only",
                "sens_kp",
                "--no-readings",
                "--seeds",
                "2",
                "--seed-start",
                "3",
                "--jobs",
                "1",
                "--out",
                str(out),
            ]
        )
    assert rc == 0
    runs = pd.read_parquet(out / "runs.parquet")
    assert sorted(runs["seed"].unique()) == [3, 4]
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(
            [
                "sweep",
                *QUICK[:-1],
                "--grid",
                "sampling.t_fixed_s=0.05",
                "--seed-start",
                "-1",
                "--out",
                str(tmp_path / "s"),
            ]
        )
    assert rc == 2 and "--seed-start must be at least 0" in err.getvalue()
    assert not (tmp_path / "s").exists()
