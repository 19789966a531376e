"""Benchmark: a study's planning and bookkeeping at 1,000, 5,000 and 10,000 comm-only runs.

Usage: python bench/plan.py [--runs 1000,5000,10000] [--jobs 2] [--keep DIR] [--no-sweep]

For each size, the study is ``carrynet sweep --scenario S1 --comm-only --horizon-s 10
--grid channel.p_loss=<20 values> --seeds runs/20`` (psutil samples the study process's
memory every 50 ms). Columns:

- ``plan ms/run``: :func:`carrynet.experiments.study.plan` of that grid in this process,
  per planned run (target <= 1 ms);
- ``fresh s``: the sweep into an empty store, wall; ``floor s``: the sum of its runs'
  simulation times (each record's ``wall_s``) / the workers + ``start s``, the time from the
  command's launch to its first run's start (target: fresh <= 2 x that floor);
- ``resume s``: the same command again on the finished store (nothing to run; target
  <= 20 s at 10,000 runs); ``import s``: its floor, a fresh process importing what a sweep
  imports (``carrynet.cli`` and ``carrynet.experiments.study``), measured in the same run;
- ``redo1% s``: the same command once 1 % of the records are deleted (those runs are run
  again and the tables updated);
- ``RSS MiB``: the study process's peak; the growth per run between the smallest and the
  largest size is printed last (target <= 10 KiB per run).

Printed first: one run's bookkeeping in a worker, :func:`execute_run` minus the simulation
it times (the record's ``wall_s``: the run, its series), as wall time and as the worker's
CPU time (``time.process_time``, which a loaded machine does not inflate; target <= 5 ms).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

N_VALUES = 20


def grid_values() -> str:
    return ",".join(f"{0.01 + 0.01 * i:.2f}" for i in range(N_VALUES))


def plan_ms_per_run(runs: int) -> float:
    """Best of 3 of planning the sweep in this process, ms per planned run."""
    from carrynet.experiments.definitions import grid_experiment
    from carrynet.experiments.study import horizon_overrides, plan

    grid = {"channel.p_loss": [0.01 + 0.01 * i for i in range(N_VALUES)]}
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        exp = grid_experiment("S1", grid)
        rows = plan([exp], runs // N_VALUES, comm_only=True, overrides=horizon_overrides(10.0))
        best = min(best, time.perf_counter() - t0)
    assert len(rows) == runs
    return 1e3 * best / runs


def bookkeeping_ms_per_run(n: int = 100) -> tuple[float, float, float]:
    """``(wall ms, CPU ms, simulation wall ms)`` per run: the mean worker time of
    :func:`execute_run` beyond its simulation (what the record's ``wall_s`` does not hold:
    the files, checksums and record), over ``n`` comm-only S1 runs of 10 s after one
    warm-up run. The CPU time of the simulation is measured around the calls that
    ``wall_s`` covers (the configuration, the run, its series)."""
    import carrynet.experiments.executors as ex
    from carrynet.scenarios import scenario_config

    sim_cpu = [0.0]

    def timed(fn):
        def inner(*a, **k):
            t0 = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                sim_cpu[0] += time.process_time() - t0

        return inner

    patched = {name: getattr(ex, name) for name in ("run_config", "from_dict", "series_of")}
    with tempfile.TemporaryDirectory(prefix="carrynet-book-") as tmp:
        cfgs = [
            scenario_config("S1", seed=s, overrides={"mission.n_segments": 1}).to_dict()
            for s in range(n + 1)
        ]
        ex.execute_run(cfgs[0], True, tmp, (), False)
        extra = cpu = sim = 0.0
        try:
            for name, fn in patched.items():
                setattr(ex, name, timed(fn))
            for cfg in cfgs[1:]:
                sim_cpu[0] = 0.0
                t0, c0 = time.perf_counter(), time.process_time()
                rec = ex.execute_run(cfg, True, tmp, (), False)
                extra += (time.perf_counter() - t0) - rec["wall_s"]
                cpu += (time.process_time() - c0) - sim_cpu[0]
                sim += rec["wall_s"]
        finally:
            for name, fn in patched.items():
                setattr(ex, name, fn)
    return 1e3 * extra / n, 1e3 * cpu / n, 1e3 * sim / n


def import_s() -> float:
    """Best of 3: a fresh process importing what a sweep command imports."""
    code = "import carrynet.cli, carrynet.experiments.study"
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        best = min(best, time.perf_counter() - t0)
    return best


def measure(cmd: list[str]) -> tuple[float, float, float]:
    """(wall s, launch unix s, peak RSS MiB of the study process) of ``cmd``."""
    launch = time.time()
    t0 = time.perf_counter()
    with tempfile.TemporaryFile() as log:
        proc = psutil.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log)
        peak = 0
        while proc.poll() is None:
            with contextlib.suppress(psutil.Error):
                peak = max(peak, proc.memory_info().rss)
            time.sleep(0.05)
        log.seek(0)
        err = log.read().decode(errors="replace")
    if proc.returncode != 0:
        sys.exit(f"the sweep failed ({proc.returncode}): {err.strip().splitlines()[-3:]}")
    return time.perf_counter() - t0, launch, peak / (1 << 20)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="1000,5000,10000")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--keep", type=Path, default=None, help="keep the stores under DIR")
    ap.add_argument("--no-sweep", action="store_true", help="planning and bookkeeping only")
    a = ap.parse_args()
    sizes = [int(x) for x in a.runs.split(",")]
    book, book_cpu, sim = bookkeeping_ms_per_run()
    print(
        f"bookkeeping of one run in a worker: {book:.2f} ms wall, {book_cpu:.2f} ms CPU "
        f"(execute_run - simulation; the simulation: {sim:.2f} ms wall)"
    )
    head = (
        f"{'runs':>6} {'plan ms/run':>11} {'fresh s':>8} {'start s':>8} {'floor s':>8} "
        f"{'fresh/floor':>11} {'resume s':>9} {'import s':>8} {'redo1% s':>8} "
        f"{'RSS MiB':>8} {'resume RSS':>10}"
    )
    print(head, flush=True)
    rss: dict[int, float] = {}
    tmp = Path(tempfile.mkdtemp(prefix="carrynet-plan-"))
    try:
        for runs in sizes:
            per = plan_ms_per_run(runs)
            if a.no_sweep:
                print(f"{runs:6d} {per:11.3f}", flush=True)
                continue
            out = (a.keep or tmp) / f"sweep{runs}"
            cmd = [sys.executable, "-m", "carrynet.cli", "sweep", "--scenario", "S1",
                   "--comm-only", "--horizon-s", "10", "--grid", f"channel.p_loss={grid_values()}",
                   "--seeds", str(runs // N_VALUES), "--jobs", str(a.jobs), "--out", str(out),
                   "--quiet"]  # fmt: skip
            if (
                "--quiet"
                not in subprocess.run(
                    [sys.executable, "-m", "carrynet.cli", "sweep", "--help"],
                    capture_output=True,
                    text=True,
                ).stdout
            ):
                cmd.remove("--quiet")
            fresh, launch, peak = measure(cmd)
            recs = [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]
            sim = sum(r["wall_s"] for r in recs)
            start = min(r["started_unix_s"] for r in recs) - launch
            floor = sim / a.jobs + start
            resume, _, peak_resume = measure(cmd)
            imp = import_s()
            for p in sorted((out / "runs").glob("*.json"))[: max(runs // 100, 1)]:
                p.unlink()  # 1 %: run again, the tables updated
            redo, _, _ = measure(cmd)
            rss[runs] = peak
            print(
                f"{runs:6d} {per:11.3f} {fresh:8.1f} {start:8.1f} {floor:8.1f} "
                f"{fresh / floor:11.2f} {resume:9.1f} {imp:8.1f} {redo:8.1f} {peak:8.0f} "
                f"{peak_resume:10.0f}",
                flush=True,
            )
            if a.keep is None:
                shutil.rmtree(out, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if len(rss) >= 2:
        lo, hi = min(rss), max(rss)
        growth = (rss[hi] - rss[lo]) * 1024 / (hi - lo)
        print(f"study process memory growth: {growth:.1f} KiB per run ({lo} -> {hi} runs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
