"""One writer per store (:mod:`carrynet.store.lock`): a second writer is refused in one line
naming the holder, a stale lock is taken over and said so, two writers started at once end
with one store and every session kept, readers work while a study writes."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

import pytest

from carrynet.cli import main
from carrynet.errors import ConfigError
from carrynet.store.lock import HOLDER_NAME, LOCK_NAME, StoreLock
from carrynet.store.verify import verify_store

SWEEP = ["sweep", "--scenario", "S0", "--grid", "channel.p_loss=0.01,0.05", "--seeds", "1",
         "--comm-only", "--horizon-s", "10", "--jobs", "1"]  # fmt: skip

HOLD = """
import sys, time
from carrynet.store.lock import StoreLock
with StoreLock(sys.argv[1], command=["reproduce", "--out", sys.argv[1]]):
    print("held", flush=True)
    sys.stdin.readline()
"""


@pytest.fixture
def holder(tmp_path):
    """A process holding the lock on tmp_path/store until its stdin closes."""
    root = tmp_path / "store"
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(root)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)  # fmt: skip
    assert proc.stdout.readline().strip() == "held"
    yield root, proc
    proc.stdin.close()
    proc.wait(timeout=60)


def test_a_second_writer_is_refused_naming_the_holder(holder, capsys):
    root, proc = holder
    assert main([*SWEEP, "--out", str(root)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    line = err[0]
    assert line.startswith(f"carrynet: error: {root} is being written by another carrynet")
    assert f"pid {proc.pid} on {socket.gethostname()}" in line
    assert "carrynet reproduce --out" in line  # the holder's command
    assert not (root / "runs").exists()  # refused before anything was written


def test_readers_work_while_a_writer_holds_the_store(holder, tmp_path, capsys):
    root, _proc = holder
    # verify reads without the lock (here: a directory that is not a store yet: exit 2)
    assert main(["verify", str(root)]) == 2
    assert "not a carrynet result store" in capsys.readouterr().err


def test_the_lock_is_released_and_the_holder_file_removed(tmp_path):
    root = tmp_path / "s"
    with StoreLock(root, command=["sweep"]):
        holder = json.loads((root / HOLDER_NAME).read_text())
        assert holder["pid"] == os.getpid() and holder["command"] == "carrynet sweep"
        with StoreLock(root / "readings" / "x"):  # re-entrant for the stores under it
            pass
    assert not (root / HOLDER_NAME).exists()
    with StoreLock(root):  # free again
        pass


def test_a_stale_lock_of_a_dead_process_is_taken_over_and_said(tmp_path):
    root = tmp_path / "s"
    root.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = {"pid": dead.pid, "host": socket.gethostname(), "command": "carrynet sweep",
             "started": "2026-12-17 10:00:00 UTC"}  # fmt: skip
    (root / HOLDER_NAME).write_text(json.dumps(stale))
    (root / LOCK_NAME).write_text("")
    said: list[str] = []
    with StoreLock(root, notify=said.append):
        assert json.loads((root / HOLDER_NAME).read_text())["pid"] == os.getpid()
    assert len(said) == 1
    assert f"took over the lock left by pid {dead.pid}" in said[0]
    assert "which is no longer running" in said[0]


def test_a_refused_command_leaves_no_directory(tmp_path):
    root = tmp_path / "new" / "store"
    with pytest.raises(ConfigError), StoreLock(root):
        raise ConfigError("refused after the lock")
    assert not (tmp_path / "new").exists()


@pytest.mark.slow
def test_two_writers_started_at_once(tmp_path):
    # the same command twice, started together on one --out: one writes the store, the other
    # is refused in one line (exit 2) naming the first; the store verifies, one session
    out = tmp_path / "store"
    env = dict(os.environ, CARRYNET_LOG_DIR=str(tmp_path / "logs"))
    cmd = [sys.executable, "-m", "carrynet", *SWEEP, "--out", str(out)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=env) for _ in range(2)]  # fmt: skip
    t0 = time.monotonic()
    results = [(p.pid, *p.communicate(timeout=600)[1:], p.returncode) for p in procs]
    statuses = sorted(r[2] for r in results)
    print(f"two writers at once: statuses {statuses}, {time.monotonic() - t0:.1f} s")
    assert statuses == [0, 2], results
    (winner,) = [r for r in results if r[2] == 0]
    (loser,) = [r for r in results if r[2] == 2]
    lines = loser[1].strip().splitlines()
    assert len(lines) == 1 and "is being written by another carrynet" in lines[0], lines
    assert f"pid {winner[0]} on {socket.gethostname()}" in lines[0]
    manifest = json.loads((out / "manifest.json").read_text())
    assert len(manifest["sessions"]) == 1
    assert verify_store(out).clean
    assert not (out / HOLDER_NAME).exists()


def test_sessions_of_commands_one_after_another_are_all_kept(tmp_path):
    out = tmp_path / "store"
    for _ in range(3):
        assert main([*SWEEP, "--out", str(out)]) == 0
    assert len(json.loads((out / "manifest.json").read_text())["sessions"]) == 3


def test_verify_quarantine_waits_for_no_writer(holder, capsys):
    root, _proc = holder
    (root / "runs").mkdir()
    assert main(["verify", str(root), "--quarantine"]) == 2
    assert "is being written by another carrynet" in capsys.readouterr().err
