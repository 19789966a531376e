"""``carrynet optimize``: a front known by construction, the same command -> the same trials,
the total held across processes, resume after SIGKILL, the held-out pairing, bad input and
the dashboard.

Every optimisation here is communication-only S0 with a 20 s mission (0.05 s a run) and the
sampling period ``sampling.t_fixed_s`` as its one parameter. Its objectives J_rate (the
sampling rate's cost, ``w_rate * frame_s / T`` for a fixed period T) and mean_ts_s (= T, the
staleness of the control) move in opposite directions by construction, so every trial is on
the front and the front is monotone. (J_rate and C_comm, the issue's example, do not: both
fall from T = 0.022 s to 0.06 s, measured on 3 seeds, so the front would be one point.)
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import signal
import socket
import sqlite3
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import optuna
import pandas as pd
import pytest

from carrynet.cli import main
from carrynet.experiments.evaluate import OptimizeSpec
from carrynet.experiments.optimize import RunOptions, optimize
from carrynet.experiments.options import StudyOptions
from carrynet.experiments.pareto import dominates_95, non_dominated, paired_verdict
from carrynet.experiments.space import (
    COMM_METRICS,
    PLANT_METRICS,
    parse_objectives,
    parse_params,
)
from carrynet.experiments.trials import ask_trials, is_surplus, quiet_optuna
from carrynet.scenarios import scenario_config
from carrynet.store.files import read_json

SHORT = {"mission.n_segments": 2}  # --horizon-s 20
#: one worker, in this process (the study options every optimisation here runs with)
ONE_JOB = StudyOptions(jobs=1)
CLI = [
    "optimize",
    "--scenario",
    "S0",
    "--comm-only",
    "--horizon-s",
    "20",
    "--param",
    "sampling.t_fixed_s=0.03:0.12",
    "--objective",
    "J_rate:min",
    "--objective",
    "mean_ts_s:min",
    "--jobs",
    "1",
    "--no-report",
]


def known_spec(seeds: int = 2) -> OptimizeSpec:
    params = parse_params(["sampling.t_fixed_s=0.03:0.12"], "S0", overrides=SHORT)
    objectives = parse_objectives(["J_rate:min", "mean_ts_s:min"], comm_only=True)
    return OptimizeSpec("S0", params, objectives, seeds=seeds, comm_only=True, overrides=SHORT)


@pytest.fixture(scope="module")
def known(tmp_path_factory):
    out = tmp_path_factory.mktemp("known")
    spec = known_spec()
    opts = RunOptions(
        trials=6,
        out_dir=out,
        study=ONE_JOB,
        sampler="tpe",
        sampler_seed=3,
        verify_seeds=3,
    )
    return spec, opts, optimize(spec, opts)


def test_known_front_every_trial_on_it_and_monotone(known):
    spec, opts, res = known
    done = res.trials[res.trials["state"] == "COMPLETE"]
    assert len(done) == 6 and len(res.pareto) == 6
    front = res.pareto.sort_values("J_rate")
    assert front["mean_ts_s"].is_monotonic_decreasing
    assert front["param.sampling.t_fixed_s"].is_monotonic_decreasing
    # J_rate = w_rate * frame_s / T on every seed, so mean J_rate * T is that constant:
    # frame_s = 4 slots x (slot + guard) and w_rate from the defaults (0.00136 for N = 4)
    cfg = scenario_config("S0")
    const = cfg.metrics.w_rate * cfg.frame_s
    for _, r in front.iterrows():
        t = r["param.sampling.t_fixed_s"]
        assert r["mean_ts_s"] == pytest.approx(t, rel=1e-12)
        assert r["J_rate"] * t == pytest.approx(const, rel=1e-9)
        # constant over seeds: a zero-width interval
        assert r["J_rate_ci95_lo"] == pytest.approx(r["J_rate"], rel=1e-9)


def test_outputs_and_store(known):
    spec, opts, res = known
    out = res.out_dir
    for name in ("trials", "pareto", "references", "importances", "verify", "runs", "summary"):
        assert (out / f"{name}.parquet").is_file(), name
    refs = pd.read_parquet(out / "references.parquet")
    assert list(refs["scenario"]) == ["S0", "S1", "S2", "S2-RR"]
    assert (refs["status"] == "ok").all()
    runs = pd.read_parquet(out / "runs.parquet")
    train = runs[runs["experiment"] == "optimize"]
    assert set(train["seed"]) == {0, 1}
    # 6 trials + 4 paper designs, 2 seeds each, all verified records
    assert train["cell"].nunique() == 10 and (train["status"] == "ok").all()
    m = read_json(out / "manifest.json")
    assert m["study"] == "optimize" and m["status"] == "complete"
    assert m["runs_per_process"][-1]["trials_evaluated"] == 6


def test_verification_seeds_disjoint_and_paired(known):
    spec, opts, res = known
    runs = pd.read_parquet(res.out_dir / "runs.parquet")
    held = runs[runs["experiment"] == "verify"]
    assert set(held["seed"]) == {2, 3, 4}  # right after the training seeds 0, 1
    assert set(held["seed"]).isdisjoint(runs[runs["experiment"] == "optimize"]["seed"])
    v = res.verify
    assert len(v) == 6 * 2  # every front design x every objective
    # recompute one design's paired difference from the runs, by seed
    row = v[v["objective"] == "J_rate"].iloc[0]
    d = held[held["cell"] == f"verify:{row['cell']}"].set_index("seed")["J_rate"]
    r = held[held["cell"] == "verify:paper:S2"].set_index("seed")["J_rate"]
    assert row["diff_mean"] == pytest.approx(float((d - r.loc[d.index]).mean()), rel=1e-12)
    # a front design trades one objective for the other: none dominates S2 on both
    assert not v["dominates_95"].any() or v.groupby("number")["better_95"].all().any()


def test_paired_verdict_by_hand():
    # design - reference per seed: -0.5, -0.6, -0.4 -> mean -0.5, sd 0.1,
    # t_{0.975, 2} = 4.302653 -> half-width 4.302653 * 0.1 / sqrt(3) = 0.248414
    design = {7: 3.0, 5: 1.0, 6: 2.0}  # the order of the seeds does not matter: by seed
    ref = {5: 1.5, 6: 2.6, 7: 3.4}
    v = paired_verdict(design, ref, sign=1.0)
    assert v["diff_mean"] == pytest.approx(-0.5)
    assert v["diff_ci95_lo"] == pytest.approx(-0.748414, abs=1e-6)
    assert v["diff_ci95_hi"] == pytest.approx(-0.251586, abs=1e-6)
    assert v["better_95"] and not v["tie"]
    # maximised, the same difference is worse
    assert not paired_verdict(design, ref, sign=-1.0)["better_95"]
    # unpaired the means differ by -0.5 too, but the between-seed spread (sd 1) would hide
    # it; paired it is significant. Pairing by a shifted seed breaks it:
    shifted = {6: 1.5, 7: 2.6, 5: 3.4}
    assert not paired_verdict(design, shifted, sign=1.0)["better_95"]
    tie = paired_verdict({1: 0.9, 2: 0.8}, {1: 0.9, 2: 0.8}, sign=-1.0)
    assert tie["tie"] and not tie["better_95"]
    assert dominates_95([v, tie]) and not dominates_95([tie, tie])
    assert not dominates_95([v, paired_verdict(design, ref, sign=-1.0)])


def test_non_dominated_by_hand():
    vals = [[1.0, 5.0], [2.0, 4.0], [2.0, 6.0], [3.0, 3.0], [float("nan"), 0.0]]
    # row 2 is dominated by row 1 (2 <= 2, 4 < 6); row 4 has a nan
    assert list(non_dominated(vals, [1.0, 1.0])) == [True, True, False, True, False]
    # maximising the second: row 2 (2, 6) dominates rows 1 and 3? (2,6) vs (3,3): 2 < 3 in
    # the first (min), 6 > 3 in the second (max): (2, 6) dominates (3, 3) and (2, 4)
    assert list(non_dominated(vals, [1.0, -1.0])) == [True, False, True, False, False]


def test_same_command_same_trials_and_front(tmp_path, known):
    spec, opts, res = known
    again = optimize(
        known_spec(),
        RunOptions(trials=6, out_dir=tmp_path, study=ONE_JOB, sampler="tpe", sampler_seed=3),
    )
    cols = ["number", "param.sampling.t_fixed_s", "J_rate", "mean_ts_s"]
    pd.testing.assert_frame_equal(again.trials[cols], res.trials[cols])
    pd.testing.assert_frame_equal(again.pareto[cols], res.pareto[cols])


def test_total_held_and_surplus_told_fail():
    quiet_optuna()
    study = optuna.create_study(directions=["minimize"], sampler=optuna.samplers.RandomSampler(0))
    params = known_spec().params
    assert len(ask_trials(study, params, n_trials=3, batch=5)) == 3
    assert ask_trials(study, params, n_trials=3, batch=5) == []  # 3 RUNNING: the total
    # another process asked past the count: its trial has 3 lower RUNNING/COMPLETE trials
    late = study.ask()
    assert is_surplus(study, late, 3)


def _cli(args: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(args)
    return rc, err.getvalue()


BAD = [
    (["--param", "sampling.t_fixd_s=0.03:0.12"], "t_fixd_s"),
    (["--param", "sampling.t_fixed_s=0.05:0.05"], "empty"),
    (["--param", "sampling.t_fixed_s=0.12:0.03"], "inverted"),
    (["--param", "sampling.t_fixed_s=-1:0.1"], "sampling.t_fixed_s"),
    (["--param", "leadership.policy=random,bogus"], "bogus"),
    (["--param", "leadership.handover=shared,sideways"], "sideways"),
    (["--objective", "J_nothing:min"], "not a metric"),
    (["--objective", "J_imb_mean:min"], "plant"),
    (["--objective", "jain:up"], "METRIC:min"),
    (["--constraint", "loss_rate<0.2"], "METRIC<=VALUE"),
    (["--storage", "sqlite:////nonexistent-dir/x.db"], "cannot be opened"),
    (["--storage", "nosuchscheme"], "RDB URL"),
    (["--sampler", "annealing"], "annealing"),
    (["--trials", "0"], "--trials"),
]


@pytest.mark.parametrize("extra,needle", BAD)
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, extra, needle):
    out = tmp_path / "out"
    name = extra[0]  # a bad --param or --objective replaces the good ones
    base = _without(CLI, name) if name in ("--param", "--objective") else CLI
    trials = [] if name == "--trials" else ["--trials", "2"]
    rc, err = _cli([*base, *extra, *trials, "--out", str(out)])
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1, err
    assert lines[0].startswith("carrynet: error: ") and needle in lines[0], lines[0]
    assert not out.exists()


def _without(args: list[str], option: str) -> list[str]:
    out, skip = [], False
    for a in args:
        if skip:
            skip = False
        elif a == option:
            skip = True
        else:
            out.append(a)
    return out


def test_study_with_other_params_refused(known, tmp_path):
    spec, opts, res = known
    before = sorted(p.name for p in res.out_dir.iterdir())
    n = len(res.trials)
    other = [*_without(CLI, "--param"), "--param", "sampling.t_fixed_s=0.03:0.1"]
    rc, err = _cli([*other, "--trials", "6", "--out", str(res.out_dir)])
    assert rc == 2 and "study 'carrynet' exists with other" in err and "params" in err, err
    assert sorted(p.name for p in res.out_dir.iterdir()) == before
    st = optuna.load_study(study_name="carrynet", storage=f"sqlite:///{res.out_dir / 'optuna.db'}")
    assert len(st.trials) == n


def test_metric_catalogue_is_the_summary():
    from carrynet.api import run

    comm = run("S0", comm_only=True, overrides=SHORT).summary
    numeric = {
        k for k, v in comm.items() if isinstance(v, (int, float)) and not isinstance(v, bool)
    }
    assert set(COMM_METRICS) == numeric - {"seed", "n_robots", "wall_s"}
    assert not set(PLANT_METRICS) & set(comm)


def _popen(args: list[str]) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2] / "src")}
    return subprocess.Popen(
        [sys.executable, "-m", "carrynet.cli", *args],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )


def _study(out: Path) -> optuna.Study:
    return optuna.load_study(study_name="carrynet", storage=f"sqlite:///{out / 'optuna.db'}")


def test_resume_after_sigkill_no_trial_lost_none_twice(tmp_path):
    out = tmp_path / "opt"
    n = 12
    args = [*CLI, "--seeds", "3", "--trials", str(n), "--sampler", "random", "--out", str(out)]
    p = _popen(args)
    running = None
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and p.poll() is None:
        if (out / "optuna.db").exists():
            with contextlib.suppress(sqlite3.Error):  # a cheap look, not Optuna's full load
                with contextlib.closing(sqlite3.connect(out / "optuna.db", timeout=1)) as db:
                    states = db.execute("SELECT number, state FROM trials").fetchall()
                done = [k for k, s in states if s == "COMPLETE"]
                run_ = [k for k, s in states if s == "RUNNING"]
                if len(done) >= 2 and run_:
                    os.kill(p.pid, signal.SIGKILL)
                    running = run_[0]
                    break
        time.sleep(0.01)
    p.wait(timeout=60)
    assert running is not None, "the optimisation ended before it could be killed"
    q = _popen(args)
    assert q.wait(timeout=300) == 0, q.stderr.read().decode()
    trials = _study(out).trials
    done = [t for t in trials if t.state.name == "COMPLETE"]
    assert len(done) == n  # no trial lost
    killed = trials[running]
    if killed.state.name == "FAIL":  # killed mid-trial: taken back, its design evaluated once
        assert killed.user_attrs["fail_reason"] == "stale"
        retry = [t for t in done if t.user_attrs.get("retry_of") == running]
        if killed.params:
            assert len(retry) == 1 and retry[0].params == killed.params
        else:  # killed between the ask and the draw: no design to take back
            assert retry == []
    designs = [t.params["sampling.t_fixed_s"] for t in done]
    assert len(set(designs)) == n  # none evaluated twice
    # no run ran twice: every record the resumed process wrote is one its trials counted
    recs = [json.loads(f.read_text()) for f in (out / "runs").glob("*.json")]
    assert len(recs) == (4 + n) * 3
    mine = sum(r["pid"] == q.pid for r in recs)
    counted = sum(
        t.user_attrs["n_executed"] for t in done if t.user_attrs["carrynet_worker"]["pid"] == q.pid
    )
    assert mine == counted


def test_two_processes_reach_the_total_exactly(tmp_path):
    out = tmp_path / "opt"
    args = [*CLI, "--seeds", "2", "--trials", "8", "--sampler", "random", "--out", str(out)]
    ps = [_popen(args), _popen(args)]
    for p in ps:
        assert p.wait(timeout=400) == 0, p.stderr.read().decode()
    trials = _study(out).trials
    assert [t.state.name for t in trials].count("COMPLETE") == 8
    assert all(t.state.name == "COMPLETE" for t in trials)  # the lock: no surplus trial
    # each process draws its own stream: no design proposed by both
    assert len({t.params["sampling.t_fixed_s"] for t in trials}) == 8


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_dashboard_answers_on_localhost(known):
    pytest.importorskip("optuna_dashboard")
    spec, opts, res = known
    port = _free_port()
    url = f"sqlite:///{res.out_dir / 'optuna.db'}"
    # the server stops itself after 120 s whatever happens to this test
    code = (
        "import os, sys, threading; threading.Timer(120, lambda: os._exit(0)).start(); "
        "from optuna_dashboard._cli import main; "
        f"sys.argv = ['optuna-dashboard', {url!r}, '--host', '127.0.0.1', '--port', "
        f"'{port}', '--quiet']; main()"
    )
    p = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        body = None
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and p.poll() is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/studies", timeout=5) as r:
                    body = json.loads(r.read())
                break
            except OSError:
                time.sleep(0.3)
        assert body is not None, "the dashboard did not answer"
        names = [s["study_name"] for s in body["study_summaries"]]
        assert names == ["carrynet"]
    finally:
        p.terminate()
        p.wait(timeout=30)


def test_report_of_an_optimize_store(known):
    from carrynet.report.build import build_report

    spec, opts, res = known
    html = build_report(res.out_dir)
    md = (res.out_dir / "report.md").read_text()
    assert html.name == "report.html" and "Pareto front" in md
    # the shared layout: the headline section first, the finding on held-out seeds in it
    sections = re.findall(r"^## (.+)$", md, flags=re.M)
    assert sections[0] == "What the study shows" and "Every trial" in sections
    head = md.split("## What the study shows")[1].split("\n## ")[0]
    assert f"On the held-out seeds {opts_seeds(res)}, paired per seed: " in head
    assert res.manifest["verify"]["finding"] in head
    trials = pd.read_csv(res.out_dir / "report" / "tables" / "optimize_trials.csv")
    assert sorted(trials["trial"]) == sorted(res.trials["number"])
    assert (trials["on the front"] == "yes").sum() == len(res.pareto)
    figs = res.out_dir / "report" / "figures"
    assert (figs / "front_J_rate_mean_ts_s.png").is_file()
    assert (figs / "importances.png").is_file()
    # every front design is a row of the report's front table
    front = pd.read_csv(res.out_dir / "report" / "tables" / "optimize_front.csv")
    assert sorted(front["trial"]) == sorted(res.pareto["number"])


def opts_seeds(res) -> str:
    seeds = res.manifest["verify"]["seeds"]
    return f"{seeds[0]}..{seeds[-1]}"


def test_dry_run_prints_the_plan_and_writes_nothing(tmp_path):
    out = tmp_path / "dry"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(
            [
                *CLI,
                "--trials",
                "5",
                "--seeds",
                "3",
                "--verify-seeds",
                "4",
                "--out",
                str(out),
                "--dry-run",
            ]
        )
    text = buf.getvalue()
    assert rc == 0 and not out.exists()
    assert "sampling.t_fixed_s: float in [0.03, 0.12]" in text
    assert "seeds 0..2" in text and "on seeds 3..6" in text


def test_constraint_keeps_infeasible_trials_off_the_front(tmp_path):
    from dataclasses import replace

    from carrynet.experiments.space import parse_constraints

    spec = replace(known_spec(seeds=2), constraints=parse_constraints(["mean_ts_s<=0.08"], True))
    res = optimize(spec, RunOptions(trials=6, out_dir=tmp_path, study=ONE_JOB, sampler="random"))
    t = res.trials
    assert (t["feasible"] == (t["mean_ts_s"] <= 0.08)).all()
    assert len(res.pareto) == int(t["feasible"].sum()) >= 1
    assert (res.pareto["mean_ts_s"] <= 0.08).all()


def test_stale_trial_of_a_dead_process_is_enqueued_again():
    from carrynet.experiments.trials import WORKER_ATTR, recover_stale, worker

    quiet_optuna()
    study = optuna.create_study(directions=["minimize"], sampler=optuna.samplers.RandomSampler(0))
    params = known_spec().params
    (trial, design), (other, _) = ask_trials(study, params, n_trials=2, batch=2)
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    trial.set_user_attr(WORKER_ATTR, {**worker(), "pid": gone.pid})  # its process is dead
    other.set_user_attr(WORKER_ATTR, {"host": "elsewhere", "pid": 1})  # alive, elsewhere
    assert recover_stale(study) == [trial.number]
    states = [t.state.name for t in study.trials]
    assert states == ["FAIL", "RUNNING", "WAITING"]
    assert study.trials[2].user_attrs["retry_of"] == 0
    # the next ask takes the enqueued design
    ((retry, again),) = ask_trials(study, params, n_trials=2, batch=5)
    assert retry.number == 2 and again == design
    # --reclaim: another host's RUNNING trial too (never this process's own)
    assert recover_stale(study, reclaim=True) == [other.number]
