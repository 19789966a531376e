"""Ctrl-C and SIGTERM: ``carrynet: interrupted``, exit 130 (143 for SIGTERM), no traceback, no
hang, no child process left, outputs whole or absent; and the store resumes clean.

The commands run as the installed ``carrynet`` does (``python -m carrynet``: the signal
handlers are set before the heavy imports) in their own session; a terminal's Ctrl-C is a
SIGINT to the whole process group, so that is what the tests send (``os.killpg``).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from carrynet import interrupts
from carrynet.cli import main
from carrynet.store.verify import verify_store

SMALL = ["reproduce", "--comm-only", "--seeds", "1", "--horizon-s", "10", "--only", "main",
         "--no-report", "--no-readings"]  # fmt: skip
#: The longest an interrupted command may take to end (the issue's bound).
BOUND_S = 15.0


def _start(args: list[str], tmp_path: Path) -> subprocess.Popen:
    env = dict(os.environ, CARRYNET_LOG_DIR=str(tmp_path / "logs"))
    return subprocess.Popen(
        [sys.executable, "-m", "carrynet", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
        start_new_session=True,
    )


def _wait_for(cond, timeout_s: float) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(0.05)
    return False


def _records(out: Path) -> int:
    runs = out / "runs"
    return sum(1 for p in runs.glob("*.json")) if runs.is_dir() else 0


def _descendants(proc: subprocess.Popen) -> list[psutil.Process]:
    with contextlib.suppress(psutil.Error):
        return psutil.Process(proc.pid).children(recursive=True)
    return []


def _end(proc: subprocess.Popen, timeout_s: float = BOUND_S) -> tuple[int, str, float]:
    """Wait for ``proc``; returns (status, stderr, seconds); kills it (and fails) on a hang."""
    t0 = time.monotonic()
    try:
        _out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"the command did not end within {timeout_s} s of the signal")
    return proc.returncode, err, time.monotonic() - t0


def _assert_interrupted(status: int, err: str, expected: int) -> None:
    assert status == expected, err
    assert "Traceback" not in err, err
    assert err.rstrip().splitlines()[-1] == "carrynet: interrupted", err
    assert err.count("carrynet: interrupted") == 1, err


@pytest.mark.slow
def test_two_sigints_during_reproduce_jobs_2_end_it_and_the_resume_verifies(tmp_path):
    out = tmp_path / "store"
    proc = _start([*SMALL, "--jobs", "2", "--out", str(out)], tmp_path)
    # mid-study: the workers are running (the first record, or two workers up)
    _wait_for(lambda: _records(out) >= 1 or len(_descendants(proc)) >= 2, 300)
    kids = _descendants(proc)
    os.killpg(proc.pid, signal.SIGINT)
    t0 = time.monotonic()
    time.sleep(0.3)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGINT)
    status, err, _ = _end(proc)
    print(f"two SIGINTs 0.3 s apart -> exit after {time.monotonic() - t0:.2f} s")
    _assert_interrupted(status, err, 130)
    assert not [k for k in kids if k.is_running() and k.status() != psutil.STATUS_ZOMBIE]
    # the resume finishes the study and the store verifies clean
    assert main([*SMALL, "--jobs", "1", "--out", str(out)]) == 0
    rep = verify_store(out)
    assert rep.clean, rep.lines()
    assert rep.n_runs_ok == 8  # main: 8 cells x 1 seed


def test_sigterm_during_a_study_with_jobs_1_is_143(tmp_path):
    out = tmp_path / "store"
    proc = _start([*SMALL, "--jobs", "1", "--out", str(out)], tmp_path)
    _wait_for(lambda: (out / "manifest.json").exists(), 300)  # the runs have started
    proc.send_signal(signal.SIGTERM)
    status, err, _ = _end(proc)
    _assert_interrupted(status, err, 143)
    assert not list(out.rglob("*.tmp"))  # the temporary files are removed
    rep = verify_store(out)  # what was written is whole: every record verifies
    assert rep.clean, rep.lines()


def test_sigint_during_the_import_is_one_line(tmp_path):
    # --version answers at once now; a run imports the simulator (numba, MuJoCo) for seconds
    proc = _start(["run", "S0", "--comm-only"], tmp_path)
    time.sleep(0.3)  # the import takes seconds
    os.killpg(proc.pid, signal.SIGINT)
    status, err, _ = _end(proc)
    if status == 0:  # pragma: no cover - a fast machine finished first
        pytest.skip("the import ended before the signal")
    _assert_interrupted(status, err, 130)


def test_sigint_during_a_report_is_one_line_and_leaves_no_report(tmp_path):
    out = tmp_path / "store"
    assert main([*SMALL, "--jobs", "1", "--out", str(out)]) == 0  # a store, no report yet
    proc = _start(["report", str(out)], tmp_path)
    # mid-report: its first figure or table is written (or, on a slow start, after 3 s)
    _wait_for(lambda: (out / "report").is_dir(), 3.0)
    os.killpg(proc.pid, signal.SIGINT)
    status, err, _ = _end(proc)
    if status == 0:  # pragma: no cover - a fast machine finished first
        pytest.skip("the report ended before the signal")
    _assert_interrupted(status, err, 130)
    assert not (out / "report.html").exists()  # written last, whole or not at all
    assert not list(out.rglob("*.tmp"))
    assert verify_store(out).clean  # the report never touches the runs


def test_keyboard_interrupt_inside_a_command_is_said(monkeypatch, capsys):
    # typer turns a KeyboardInterrupt into Exit(130); the line is said all the same
    def boom(*_a, **_k):
        raise KeyboardInterrupt

    monkeypatch.setattr("carrynet.api.run_config", boom)
    assert main(["run", "S0", "--comm-only"]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == "carrynet: interrupted"


def test_interrupted_carries_the_status():
    assert interrupts.Interrupted(signal.SIGINT).status == 130
    assert interrupts.Interrupted(signal.SIGTERM).status == 143
    assert not isinstance(interrupts.Interrupted(), Exception | KeyboardInterrupt)


def _stuck_process(tmp_path, grace_s: float) -> subprocess.Popen:
    """A process that swallows every :class:`~carrynet.interrupts.Interrupted` (a command stuck
    where the first interrupt cannot reach), started and ready for signals."""
    script = tmp_path / "stuck.py"
    script.write_text(
        f"import time\nfrom carrynet import interrupts\ninterrupts.install(grace_s={grace_s})\n"
        "ready = False\n"
        "while True:\n    try:\n"
        "        if not ready:\n            ready = True\n            print('ready', flush=True)\n"
        "        time.sleep(10)\n"
        "    except interrupts.Interrupted:\n        pass\n"
    )
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    assert proc.stdout.readline().strip() == "ready"
    return proc


def test_a_second_signal_ends_a_process_that_ignores_the_first(tmp_path):
    # a command stuck where the first interrupt cannot reach (here: swallowed) still ends
    proc = _stuck_process(tmp_path, grace_s=60)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    status, err, _ = _end(proc)
    _assert_interrupted(status, err, 130)


def test_the_watchdog_ends_a_process_that_ignores_the_first_signal(tmp_path):
    proc = _stuck_process(tmp_path, grace_s=0.5)
    proc.send_signal(signal.SIGTERM)
    status, err, _ = _end(proc)
    _assert_interrupted(status, err, 143)
