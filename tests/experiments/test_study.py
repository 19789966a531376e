"""End to end through the real command: files, executors, resume, failures.

All runs are communication-only with a shortened mission (``--horizon-s 20``) except
:func:`test_full_run_with_plant`, which is skipped when the physics plant is missing.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from carrynet.cli import main
from carrynet.errors import SimulationError
from carrynet.experiments.study import sweep
from carrynet.net.sampling import FixedPeriod, register_sampling
from carrynet.store.tables import metric_columns

QUICK = ["--comm-only", "--horizon-s", "20", "--seeds", "2", "--no-report"]
# the reduced study: main + sens_kp, quick
REDUCED = ["reproduce", *QUICK, "--only", "main", "--only", "sens_kp"]
# wall-clock time is the one metric that legitimately differs between identical runs
NONDETERMINISTIC = ["wall_s"]


def _metrics(out: Path) -> pd.DataFrame:
    df = pd.read_parquet(out / "runs.parquet")
    cols = ["experiment", "cell", "seed", "run_id", "status"] + [
        c for c in metric_columns(df) if c not in NONDETERMINISTIC
    ]
    return df[cols].sort_values(["run_id", "experiment", "cell"]).reset_index(drop=True)


def _no_temp_files(out: Path) -> bool:
    return not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


def _reduced(out: Path, *options: str) -> int:
    """``carrynet reproduce`` of the reduced study into ``out``; its exit status."""
    return main([*REDUCED, *options, "--out", str(out)])


@pytest.fixture(scope="module")
def reduced_study(tmp_path_factory) -> Path:
    """main + sens_kp, 2 seeds, 20 s, through ``carrynet reproduce`` on the local pool."""
    out = tmp_path_factory.mktemp("local")
    rc = _reduced(out, "--jobs", "2")
    assert rc == 0
    return out


def test_reproduce_writes_every_file(reduced_study):
    out = reduced_study
    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == (8 + 4) * 2  # one row per (experiment, cell, seed)
    assert not runs.duplicated(["experiment", "cell", "seed"]).any()
    assert (runs["status"] == "ok").all()
    # S2 nominal N=4 is both main's S2/nominal and sens_kp's default value: one run
    assert runs["run_id"].nunique() == (8 + 3) * 2
    for col in (
        "J_combined",
        "loss_rate",
        "airtime_s_r0",
        "airtime_s_r3",
        "jain",
        "cfg.sampling.params.kp",
        "cfg.channel.p_loss",
        "cfg.mission.n_segments",
        "param",
        "param_value",
        "error",
    ):
        assert col in runs.columns, col
    assert (runs["cfg.mission.n_segments"] == 2).all()
    for rid in runs["run_id"].unique():
        rec = json.loads((out / "runs" / f"{rid}.json").read_text())
        assert rec["status"] == "ok" and rec["complete"]
        assert len(rec["summary"]["airtime_s"]) == 4 and rec["config"]["seed"] in (0, 1)
        # the lean store (--traces first): the full trace for seed 0, the 0.1 s series and
        # the packet log for every run, and the record says which it wrote
        seed0 = rec["config"]["seed"] == 0
        assert rec["files"] == (["trace"] if seed0 else []) + ["series", "packets"]
        assert (out / "traces" / f"{rid}.parquet").is_file() == seed0
        series = pd.read_parquet(out / "series" / f"{rid}.parquet")
        assert len(series) == 200 and list(series.columns[:3]) == ["time_s", "ts_s", "ts_s_max"]
        assert "status" in pd.read_parquet(out / "packets" / f"{rid}.parquet").columns
    summary = pd.read_parquet(out / "summary.parquet")
    row = summary[(summary.cell == "S2/nominal") & (summary.metric == "loss_rate")].iloc[0]
    assert row["n"] == 2 and row["ref_cell"] == "S0/nominal"
    assert row["ci95_lo"] <= row["mean"] <= row["ci95_hi"]
    ref = summary[(summary.cell == "sampling.params.kp=1.2") & (summary.metric == "J_combined")]
    assert ref["diff_mean"].iloc[0] == 0.0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["seeds"] == [0, 1]
    assert set(manifest["experiments"]) == {"main", "sens_kp"}
    assert manifest["mujoco_version"] and manifest["carrynet_version"]
    assert _no_temp_files(out)


def test_rerun_skips_finished_runs(reduced_study, tmp_path):
    before = {p.name: p.stat().st_mtime_ns for p in (reduced_study / "runs").iterdir()}
    rc = _reduced(reduced_study, "--jobs", "2")
    assert rc == 0
    after = {p.name: p.stat().st_mtime_ns for p in (reduced_study / "runs").iterdir()}
    assert before == after
    manifest = json.loads((reduced_study / "manifest.json").read_text())
    assert manifest["n_executed"] == 0 and manifest["n_resumed"] == 22


def test_dask_cluster_gives_identical_results(reduced_study, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        scheduler_port=0,
        dashboard_address=None,
        protocol="tcp",
    ) as cluster:
        port = cluster.scheduler_address.rsplit(":", 1)[1]
        rc = _reduced(tmp_path, "--executor", f"dask://127.0.0.1:{port}")
    assert rc == 0
    pd.testing.assert_frame_equal(_metrics(tmp_path), _metrics(reduced_study))


def test_inline_executor_gives_identical_results(reduced_study, tmp_path):
    rc = _reduced(tmp_path, "--jobs", "1")
    assert rc == 0
    pd.testing.assert_frame_equal(_metrics(tmp_path), _metrics(reduced_study))


def test_resume_after_sigkill(tmp_path):
    # enough full-length comm-only runs (about 50 ms each) that the kill lands partway
    args = [
        "reproduce",
        "--comm-only",
        "--seeds",
        "5",
        "--only",
        "main",
        "--only",
        "scalability",
        "--jobs",
        "2",
        "--no-report",
    ]
    n_unique = (8 + 5) * 5
    killed, fresh = tmp_path / "killed", tmp_path / "fresh"
    cmd = [sys.executable, "-m", "carrynet.cli", *args, "--out", str(killed)]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            runs = killed / "runs"
            if runs.is_dir() and sum(1 for p in runs.iterdir() if p.suffix == ".json") >= 8:
                break
            time.sleep(0.005)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the study finished before it could be killed"
    n_done = sum(1 for p in (killed / "runs").iterdir() if p.suffix == ".json")
    assert 8 <= n_done < n_unique
    assert not (killed / "runs.parquet").exists()

    assert subprocess.run(cmd, capture_output=True).returncode == 0
    assert main([*args, "--out", str(fresh)]) == 0
    resumed = _metrics(killed)
    assert len(resumed) == (8 + 6) * 5
    assert not resumed.duplicated(["experiment", "cell", "seed"]).any()
    pd.testing.assert_frame_equal(resumed, _metrics(fresh))
    manifest = json.loads((killed / "manifest.json").read_text())
    assert manifest["n_resumed"] >= n_done and manifest["n_executed"] <= n_unique - n_done
    assert len(list((killed / "runs").iterdir())) == n_unique
    assert _no_temp_files(killed)


def test_failing_configuration_is_recorded_and_others_go_on(tmp_path, capsys):
    # a 5 ms physics step makes the grasp spring unstable: the run fails when it runs (the
    # configuration itself is valid), and the study records it and goes on
    rc = main(
        [
            "sweep",
            "--scenario",
            "S2",
            "--grid",
            "plant.timestep_s=0.001,0.005",
            "--grid",
            "channel.p_loss=0.02,0.1",
            "--horizon-s",
            "10",
            "--seeds",
            "2",
            "--jobs",
            "2",
            "--out",
            str(tmp_path),
        ]
    )
    assert rc == 1
    assert "run failed" in capsys.readouterr().err
    runs = pd.read_parquet(tmp_path / "runs.parquet")
    assert len(runs) == 4 * 2
    bad = runs[runs["cfg.plant.timestep_s"] == 0.005]
    assert (bad["status"] == "failed").all() and len(bad) == 4
    assert bad["error"].str.contains("plant diverged").all()
    assert bad["cfg.channel.p_loss"].notna().all()  # the configuration is recorded
    good = runs[runs["cfg.plant.timestep_s"] == 0.001]
    assert (good["status"] == "ok").all() and good["J_combined"].notna().all()
    rec = json.loads((tmp_path / "runs" / f"{bad['run_id'].iloc[0]}.json").read_text())
    assert rec["status"] == "failed" and rec["config"]["plant"]["timestep_s"] == 0.005
    assert (tmp_path / "summary.parquet").exists() and (tmp_path / "manifest.json").exists()


def test_unknown_part_is_refused_before_any_run(tmp_path, capsys):
    rc = main(["sweep", "--scenario", "S2", "--grid", "sampling.policy=delay_aware,bogus",
               "--comm-only", "--out", str(tmp_path / "x")])  # fmt: skip
    assert rc == 2
    err = capsys.readouterr().err
    assert "sampling.policy='bogus' is not a registered sampling policy" in err
    assert not (tmp_path / "x" / "runs").exists()


class _Picky(FixedPeriod):
    """A user policy registered at run time (visible to the in-process executor) that refuses
    periods above 0.1 s when the run starts."""

    def constants(self, params, cfg):
        if cfg.sampling.t_fixed_s > 0.1:
            raise SimulationError(f"picky: period {cfg.sampling.t_fixed_s} too long")
        return super().constants(params, cfg)


def test_policy_that_raises_in_process(tmp_path):
    """One grid value makes the user policy raise: that cell fails with the message, the
    others succeed."""
    register_sampling("picky", _Picky())
    res = sweep(
        "S0",
        {"sampling.t_fixed_s": [0.04, 0.06, 0.2]},
        seeds=2,
        jobs=1,
        comm_only=True,
        horizon_s=20,
        overrides={"sampling.policy": "picky"},
        out_dir=tmp_path,
    )
    runs = res.runs
    assert res.n_failed == 2
    bad = runs[runs["param_value"] == 0.2]
    assert (bad["status"] == "failed").all()
    assert bad["error"].iloc[0] == "SimulationError: picky: period 0.2 too long"
    assert (runs[runs["param_value"] < 0.1]["status"] == "ok").all()
    s = res.summary
    assert s[(s.metric == "mean_ts_s") & (s.param_value == 0.2)]["n"].iloc[0] == 0


def test_the_study_writes_no_report_and_the_cli_does(tmp_path):
    from carrynet.experiments.study import reproduce

    quick = {"seeds": 1, "only": ["sens_kp"], "horizon_s": 20, "comm_only": True, "jobs": 1}
    res = reproduce(tmp_path / "py", **quick)
    assert (res.out_dir / "summary.parquet").is_file()
    assert not (res.out_dir / "report.html").exists() and not (res.out_dir / "report").exists()
    out = tmp_path / "cli"
    args = ["--seeds", "1", "--only", "sens_kp", "--horizon-s", "20", "--comm-only", "-j", "1"]
    assert main(["reproduce", *args, "--out", str(out)]) == 0
    assert (out / "report.html").is_file() and (out / "report" / "figures").is_dir()
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["scenarios"]) == {"S2"} and manifest["scenarios"]["S2"]


def test_usage_errors_exit_2(tmp_path, capsys):
    assert main(["reproduce", "--only", "nope", "--out", str(tmp_path)]) == 2
    assert main(["sweep", "--grid", "sampling.nope=1,2", "--out", str(tmp_path)]) == 2
    assert main(["reproduce", "--horizon-s", "15", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("carrynet: error:") == 3


def test_full_run_with_plant(tmp_path):
    pytest.importorskip("carrynet.physics.plant")
    rc = main(
        [
            "reproduce",
            "--only",
            "main",
            "--seeds",
            "1",
            "--horizon-s",
            "20",
            "--no-report",
            "--jobs",
            "2",
            "--out",
            str(tmp_path),
        ]
    )
    runs = pd.read_parquet(tmp_path / "runs.parquet")
    assert rc == 0, runs["error"].dropna().tolist()
    assert len(runs) == 8 and runs["V_ss_mean"].notna().all()
    assert not runs["comm_only"].any()
    trace = pd.read_parquet(tmp_path / "traces" / f"{runs['run_id'].iloc[0]}.parquet")
    assert "V" in trace.columns


def test_one_executor_serves_every_stage_and_a_finished_store_is_left_as_it_is(
    tmp_path, monkeypatch
):
    import carrynet.experiments.executors as executors
    from carrynet.experiments.study import reproduce
    from carrynet.store.readings import Reading

    made = []
    real = executors.make_executor

    def counting(spec, jobs=None):
        made.append(spec)
        return real(spec, jobs)

    monkeypatch.setattr(executors, "make_executor", counting)
    rr = Reading(name="rr_exec", summary="-", sentence="-", where="-",
                 overrides=(("leadership.policy", "round_robin"),), experiments=("main",),
                 scenarios=("S2",))  # fmt: skip
    kw = {"seeds": 1, "only": ["main"], "horizon_s": 10, "comm_only": True, "jobs": 1,
          "reading_list": (rr,)}  # fmt: skip
    res = reproduce(tmp_path / "r", **kw)
    assert made == ["local"]  # the main study and its reading: one executor
    sub = res.readings["rr_exec"]
    # main: 8 cells x 1 seed; the reading reruns S2's 2 cells and reuses the other 6
    assert (sub.manifest["n_executed"], sub.manifest["n_reused"]) == (2, 6)
    tables = [res.out_dir / "runs.parquet", res.out_dir / "summary.parquet"]
    stamps = [p.stat().st_mtime_ns for p in tables]
    again = reproduce(tmp_path / "r", **kw)
    assert made == ["local"]  # nothing to run: no executor started
    assert again.manifest["n_executed"] == 0 and again.manifest["tables"] == res.manifest["tables"]
    assert [p.stat().st_mtime_ns for p in tables] == stamps  # kept, not rebuilt
    pd.testing.assert_frame_equal(again.runs, res.runs)
    pd.testing.assert_frame_equal(again.summary, res.summary)


def test_dry_run_prints_the_plan_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "dry"
    args = ["sweep", "--scenario", "S0", "--comm-only", "--horizon-s", "10", "--seeds", "2",
            "--grid", "channel.p_loss=0.02,0.1", "--jobs", "1", "--out", str(out)]  # fmt: skip
    assert main([*args, "--dry-run"]) == 0
    assert not out.exists()  # nothing written, not even the directory
    line = capsys.readouterr().out.strip()
    # 2 cells x 2 seeds, none done; the model: 3 ms + 0.2 ms x 10 s = 5.0 ms a run
    assert line.startswith(
        "sweep: 2 cells, 4 rows, 4 distinct runs (0 already in the store, 4 to run)"
    )
    assert "(5.0 ms a run, modelled)" in line
    assert main(args) == 0
    records = sorted((out / "runs").glob("*.json"))
    records[0].unlink()  # one run lost
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    capsys.readouterr()
    assert main([*args, "--dry-run"]) == 0
    line = capsys.readouterr().out.strip()
    assert "4 distinct runs (3 already in the store, 1 to run)" in line and "measured" in line
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before
