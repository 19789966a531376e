"""Crash tests: a study SIGKILLed at random moments five times in a row and then resumed, a
truncated trace, a truncated packet log and an edited record, and a Dask worker killed
mid-study all end in exactly the store an uninterrupted study writes.

"Exactly": the same rows in runs.parquet and summary.parquet (every column but the wall-clock
time ``wall_s``, the one metric that legitimately differs between identical runs), the same
per-run records (but host, pid, start time, wall time and so the checksum) and bit-identical
trace, series and packet files, with nothing lost and nothing duplicated.

The reduced form (CI, about 40 s on a quiet 2-core machine) runs communication-only 20 s
missions; ``CARRYNET_FULL=1`` runs full-length missions and ten seeds.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from carrynet.cli import main
from carrynet.errors import CarrynetError
from carrynet.experiments.study import reproduce
from carrynet.store.integrity import sha256_file
from carrynet.store.reader import StoreReader
from carrynet.store.verify import verify_store

FULL = os.environ.get("CARRYNET_FULL") == "1"
HORIZON = [] if FULL else ["--horizon-s", "20"]
SEEDS = 10 if FULL else 4
# main (8 cells) + scalability (5 cells, N = 2..10): 13 x SEEDS distinct runs
KILL_ARGS = ["reproduce", "--comm-only", "--seeds", str(SEEDS), *HORIZON, "--only", "main",
             "--only", "scalability", "--jobs", "2", "--no-report"]  # fmt: skip
N_UNIQUE = 13 * SEEDS
N_ROWS = (8 + 6) * SEEDS  # scalability's N = 4 cell is main's S2/nominal: one run, two rows
SMALL = ["reproduce", "--comm-only", "--seeds", "2", "--horizon-s", "20", "--only", "main",
         "--no-report"]  # fmt: skip
# what legitimately differs between two runs of one configuration
RECORD_VOLATILE = ("host", "pid", "started_unix_s", "wall_s", "checksum")


def _records(out: Path) -> dict[str, dict]:
    recs = {}
    for p in sorted((out / "runs").glob("*.json")):
        rec = json.loads(p.read_text())
        for k in RECORD_VOLATILE:
            rec.pop(k, None)
        rec["summary"].pop("wall_s", None)
        recs[p.name] = rec
    return recs


def _files(out: Path) -> dict[str, str]:
    return {
        f"{d}/{p.name}": sha256_file(p)
        for d in ("traces", "series", "packets")
        for p in sorted((out / d).iterdir())
    }


def _tables(out: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    runs = pd.read_parquet(out / "runs.parquet").drop(columns=["wall_s"])
    runs = runs.sort_values(["experiment", "cell", "seed"]).reset_index(drop=True)
    summary = pd.read_parquet(out / "summary.parquet")
    summary = summary[summary["metric"] != "wall_s"].reset_index(drop=True)
    return runs, summary


def assert_same_store(out: Path, ref: Path) -> None:
    """``out`` holds exactly the results of ``ref`` (see the module docstring)."""
    runs, summary = _tables(out)
    ref_runs, ref_summary = _tables(ref)
    assert not runs.duplicated(["experiment", "cell", "seed"]).any()
    pd.testing.assert_frame_equal(runs, ref_runs)
    pd.testing.assert_frame_equal(summary, ref_summary)
    assert _records(out) == _records(ref)
    assert _files(out) == _files(ref)
    assert not [p for p in out.rglob("*.tmp")]
    rep = verify_store(out)
    assert rep.clean, rep.lines()


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("uninterrupted")
    assert main([*KILL_ARGS, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("small")
    assert main([*SMALL, "--jobs", "1", "--out", str(out)]) == 0
    return out


def _n_records(out: Path) -> int:
    runs = out / "runs"
    return sum(1 for p in runs.iterdir() if p.suffix == ".json") if runs.is_dir() else 0


@pytest.mark.slow
def test_five_sigkills_in_a_row_then_resume(tmp_path, uninterrupted):
    rng = np.random.default_rng(20261212)  # the kill moments
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "carrynet.cli", *KILL_ARGS, "--out", str(out)]
    env = dict(os.environ, PYTHONHASHSEED="random")
    done_at_kill = []
    for _ in range(5):
        before = _n_records(out)
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True, env=env)  # fmt: skip
        deadline = time.monotonic() + 120
        try:
            # once this session has recorded a random 1..4 runs, wait a random 0..50 ms more,
            # then SIGKILL the whole process group (the study and its workers): a moment in
            # the middle of the runs, whatever the machine's speed
            target = before + int(rng.integers(1, 5))
            while proc.poll() is None and time.monotonic() < deadline:
                if _n_records(out) >= target:
                    time.sleep(rng.uniform(0.0, 0.05))
                    break
                time.sleep(0.002)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        assert proc.returncode == -signal.SIGKILL, "the study finished before it was killed"
        done_at_kill.append(_n_records(out))
    assert done_at_kill[-1] < N_UNIQUE
    assert not (out / "runs.parquet").exists()  # never got that far
    res = subprocess.run(cmd, capture_output=True, text=True, env=env)
    assert res.returncode == 0, res.stderr
    assert "set aside" not in res.stderr  # a kill never leaves a file that fails to verify
    assert_same_store(out, uninterrupted)
    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == N_ROWS and (runs["status"] == "ok").all()
    manifest = json.loads((out / "manifest.json").read_text())
    assert len(manifest["sessions"]) == 6 and manifest["mixed"] == []
    assert manifest["n_resumed"] == done_at_kill[-1]
    print(f"records at each kill: {done_at_kill}; after resume {len(runs)} rows, "
          f"{runs['run_id'].nunique()} runs, lost 0, duplicated 0")  # fmt: skip


def _damage(out: Path) -> tuple[Path, Path, Path]:
    """Truncate a trace and a packet log of two runs, edit the record of a third (valid JSON,
    a plausible loss rate); returns the three paths."""
    ids = sorted(p.stem for p in (out / "traces").iterdir())
    trace = out / "traces" / f"{ids[0]}.parquet"
    trace.write_bytes(trace.read_bytes()[: trace.stat().st_size // 2])
    packets = out / "packets" / f"{ids[1]}.parquet"
    packets.write_bytes(packets.read_bytes()[:-7])
    record = out / "runs" / f"{ids[2]}.json"
    rec = json.loads(record.read_text())
    rec["summary"]["loss_rate"] = 0.999
    record.write_text(json.dumps(rec, indent=1))
    return trace, packets, record


def test_damaged_files_are_found_set_aside_and_redone(tmp_path, small, capsys):
    out = tmp_path / "damaged"
    shutil.copytree(small, out)
    trace, packets, record = _damage(out)
    damaged = {p: p.read_bytes() for p in (trace, packets, record)}
    capsys.readouterr()
    assert main([*SMALL, "--jobs", "1", "--out", str(out)]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if "set aside" in line]
    assert len(err) == 3
    for p, why in ((trace, "trace file has"), (packets, "packets file has"),
                   (record, "record does not match its checksum")):  # fmt: skip
        (line,) = [e for e in err if e.startswith(f"carrynet: {p}: ")]
        assert why in line and "set aside in quarantine/" in line and "redone" in line
    assert_same_store(out, small)
    # the damaged files are kept, byte for byte, under their place in the store
    (q,) = (out / "quarantine").iterdir()
    for p, data in damaged.items():
        assert (q / p.relative_to(out)).read_bytes() == data
    reasons = json.loads((q / "reasons.json").read_text())
    assert len(reasons) == 3 * 4  # each run's record, trace, series and packet log moved
    moved = json.loads((out / "manifest.json").read_text())["quarantined"]
    assert moved["dir"] == f"quarantine/{q.name}"
    assert sorted(moved["files"]) == sorted(r["path"] for r in reasons)


def test_retry_failed_redoes_a_damaged_run_too(tmp_path, small, capsys):
    out = tmp_path / "damaged"
    shutil.copytree(small, out)
    _damage(out)
    assert main([*SMALL, "--jobs", "1", "--retry-failed", "--out", str(out)]) == 0
    assert capsys.readouterr().err.count("set aside") == 3
    assert_same_store(out, small)


def test_a_damaged_trace_read_by_the_report_names_its_file(tmp_path, small):
    out = tmp_path / "damaged"
    shutil.copytree(small, out)
    trace, _, _ = _damage(out)
    store = StoreReader(out)
    with pytest.raises(CarrynetError, match=f"cannot read {trace} .*carrynet verify {out}"):
        store.trace(trace.stem, ["time_s"])


@pytest.mark.slow
def test_a_dask_worker_killed_mid_study_loses_nothing(tmp_path, uninterrupted):
    distributed = pytest.importorskip("dask.distributed")
    out = tmp_path / "dask"
    args = {"seeds": SEEDS, "only": ["main", "scalability"], "comm_only": True,
            "horizon_s": None if FULL else 20.0}  # fmt: skip
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                 host="127.0.0.1", dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):  # fmt: skip
        result: dict = {}

        def study():
            try:
                result["res"] = reproduce(out, executor=cluster.scheduler_address, **args)
            except BaseException as exc:  # noqa: BLE001 - re-raised below
                result["exc"] = exc

        th = threading.Thread(target=study)
        th.start()
        deadline = time.monotonic() + 120
        while _n_records(out) < 10 and th.is_alive() and time.monotonic() < deadline:
            time.sleep(0.005)
        pids = client.run(os.getpid)  # worker address -> its process id
        victim = sorted(pids.values())[0]
        os.kill(victim, signal.SIGKILL)
        killed_at = _n_records(out)
        th.join(timeout=300)
        assert "exc" not in result, result.get("exc")
        assert victim not in client.run(os.getpid).values()  # it died; the nanny made another
    assert killed_at < N_UNIQUE, "the study finished before the worker was killed"
    res = result["res"]
    assert res.n_failed == 0 and len(res.runs) == N_ROWS
    assert_same_store(out, uninterrupted)
