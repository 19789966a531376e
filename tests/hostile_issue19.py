"""Hostile cases of issue 19 (interrupts, writers, OS errors, stores, render, odds and ends),
each run as a user would: the command in a fresh interpreter (``python -m carrynet``, or the
``carrynet.cli:main`` entry of an older checkout), in a scratch directory, with a memory limit
(3 GiB) and a time limit, so that a hang or a read without bound is a broken promise, not a
stuck script. Run by ``tests/hostile_inputs.py`` (``--issue19``); not collected by pytest.

Each case returns the promises it breaks (an empty list: kept). The code under test is the
``carrynet`` found on ``PYTHONPATH``, so the same cases run against an older checkout:
``PYTHONPATH=/old/src python tests/hostile_inputs.py --issue19``.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ENTRY = (
    ["-m", "carrynet"]
    if importlib.util.find_spec("carrynet._entry") is not None
    else ["-c", "import sys; from carrynet.cli import main; sys.exit(main())"]
)
SWEEP = ["sweep", "--scenario", "S0", "--grid", "channel.p_loss=0.01,0.05", "--seeds", "1",
         "--comm-only", "--horizon-s", "10", "--jobs", "1"]  # fmt: skip
REPRO = ["reproduce", "--comm-only", "--seeds", "1", "--horizon-s", "10", "--only", "main",
         "--no-report", "--no-readings"]  # fmt: skip
MEM_BYTES = 3 << 30


def _limits() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEM_BYTES, MEM_BYTES))


class Proc:
    """A carrynet command started in ``cwd`` (its own session, a memory limit)."""

    def __init__(self, args: list[str], cwd: Path, entry: list[str] | None = None) -> None:
        env = dict(os.environ, CARRYNET_LOG_DIR=str(cwd / "logs"))
        self.p = subprocess.Popen([sys.executable, *(entry or ENTRY), *args], cwd=cwd, env=env,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  start_new_session=True, preexec_fn=_limits)  # fmt: skip
        self.status: int | None = None
        self.err = self.out = ""
        self.hung = False
        self.wall_s = 0.0

    def wait(self, timeout_s: float) -> Proc:
        t0 = time.monotonic()
        try:
            self.out, self.err = self.p.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.hung = True
            os.killpg(self.p.pid, signal.SIGKILL)
            self.out, self.err = self.p.communicate()
        self.status, self.wall_s = self.p.returncode, time.monotonic() - t0
        return self

    def signal(self, sig: int, group: bool = True) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.p.pid, sig) if group else self.p.send_signal(sig)


def run(args: list[str], cwd: Path, timeout_s: float = 120) -> Proc:
    return Proc(args, cwd).wait(timeout_s)


def one_line_error(p: Proc, status: int, *needles: str) -> list[str]:
    """The promises of a refused or failed command: ``status``, one line, no traceback, no
    ``[Errno``, no internal error, no hang; the line holds every needle."""
    bad = []
    lines = [line for line in p.err.splitlines() if not line.startswith("runs ")]
    if p.hung:
        return ["hang"]
    if p.status != status:
        bad.append(f"status {p.status}")
    if len(lines) != 1:
        bad.append(f"{len(lines)} lines")
    if "Traceback" in p.err:
        bad.append("traceback")
    if "[Errno" in p.err or "internal error" in p.err:
        bad.append("unclear")
    for n in needles:
        if n.lower() not in p.err.lower():
            bad.append(f"no {n!r}")
    return bad


def interrupted(p: Proc, status: int, bound_s: float = 15.0) -> list[str]:
    if p.hung:
        return ["hang"]
    bad = []
    if p.status != status:
        bad.append(f"status {p.status}")
    if "Traceback" in p.err:
        bad.append("traceback")
    if not p.err.rstrip().endswith("carrynet: interrupted"):
        bad.append("no 'carrynet: interrupted'")
    if p.wall_s > bound_s:
        bad.append(f"{p.wall_s:.1f} s to end")
    return bad


def _records(out: Path) -> int:
    return len(list((out / "runs").glob("*.json"))) if (out / "runs").is_dir() else 0


def _until(cond: Callable[[], bool], timeout_s: float) -> None:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end and not cond():
        time.sleep(0.05)


# ---- interrupts -------------------------------------------------------------------------------
def ctrl_c_during_import(w: Path) -> list[str]:
    p = Proc(["--version"], w)
    time.sleep(0.3)
    p.signal(signal.SIGINT)
    return interrupted(p.wait(30), 130)


def two_ctrl_c_during_reproduce_jobs_2(w: Path) -> list[str]:
    out = w / "r2"
    p = Proc([*REPRO, "--jobs", "2", "--out", str(out)], w)
    _until(lambda: (out / "manifest.json").exists(), 240)
    time.sleep(1.0)
    p.signal(signal.SIGINT)
    time.sleep(0.3)
    p.signal(signal.SIGINT)
    bad = interrupted(p.wait(30), 130)
    MEASURED["two Ctrl-Cs to exit (s)"] = round(p.wall_s + 0.3, 2) if not p.hung else "hang"
    resumed = run([*REPRO, "--jobs", "1", "--out", str(out)], w, 600)
    if resumed.status != 0 or run(["verify", str(out)], w).status != 0:
        bad.append("the resume does not verify clean")
    return bad


def ctrl_c_during_reproduce_jobs_1(w: Path) -> list[str]:
    out = w / "r1"
    p = Proc([*REPRO, "--jobs", "1", "--out", str(out)], w)
    _until(lambda: (out / "manifest.json").exists(), 240)
    time.sleep(0.5)
    p.signal(signal.SIGINT)
    return interrupted(p.wait(30), 130)


def ctrl_c_during_dask(w: Path) -> list[str]:
    out = w / "rd"
    p = Proc([*REPRO, "--executor", "dask", "--jobs", "2", "--out", str(out)], w)
    _until(lambda: (out / "manifest.json").exists(), 240)
    time.sleep(3.0)
    p.signal(signal.SIGINT)
    bad = interrupted(p.wait(30), 130)
    if p.err.count("\n") > 2:  # the progress bar and the line
        bad.append(f"{p.err.count(chr(10))} lines (worker tracebacks or warnings)")
    return bad


def sigterm_during_a_run(w: Path) -> list[str]:
    p = Proc(["run", "S0", "--comm-only", "--json", "out.json"], w)
    time.sleep(6.0)
    p.signal(signal.SIGTERM, group=False)
    bad = interrupted(p.wait(30), 143)
    if p.status == 0:
        return []  # finished before the signal: nothing to judge
    if (w / "out.json").exists():
        bad.append("out.json written")
    return bad


def sigterm_during_render_stops_its_child(w: Path) -> list[str]:
    p = Proc(["render", "S0", "--seconds", "20", "--out", "v.mp4"], w)
    time.sleep(20.0)
    p.signal(signal.SIGTERM, group=False)
    bad = interrupted(p.wait(30), 143)
    time.sleep(1.0)
    left = subprocess.run(["pgrep", "-f", f"carrynet.render.*{w}"], capture_output=True,
                          text=True).stdout.split()  # fmt: skip
    left += subprocess.run(["pgrep", "-s", str(p.p.pid)], capture_output=True,
                           text=True).stdout.split()  # fmt: skip
    if left:
        bad.append(f"{len(left)} child processes still running")
        for pid in left:
            with_suppress(lambda pid=pid: os.kill(int(pid), signal.SIGKILL))
    if (w / "v.mp4").exists() and p.status != 0:
        bad.append("a truncated v.mp4 left")
    return bad


def with_suppress(fn: Callable[[], object]) -> None:
    with contextlib.suppress(OSError, ValueError):
        fn()


# ---- one writer per store --------------------------------------------------------------------
HOLD = """
import sys, time
try:
    from carrynet.store.lock import StoreLock
except ImportError:
    StoreLock = None
if StoreLock is None:
    import pathlib; pathlib.Path(sys.argv[1]).mkdir(parents=True, exist_ok=True)
    print("held", flush=True); time.sleep(600)
else:
    with StoreLock(sys.argv[1], command=["sweep", "--out", sys.argv[1]]):
        print("held", flush=True); time.sleep(600)
"""


def second_writer_is_refused(w: Path) -> list[str]:
    out = w / "locked"
    h = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE,
                         text=True, start_new_session=True)  # fmt: skip
    try:
        h.stdout.readline()
        p = run([*SWEEP, "--out", str(out)], w, 300)
    finally:
        os.killpg(h.pid, signal.SIGKILL)
        h.wait()
    bad = one_line_error(p, 2, f"pid {h.pid}", socket.gethostname())
    if _records(out):
        bad.append("the second writer wrote runs")
    return bad


def two_writers_at_once(w: Path) -> list[str]:
    out = w / "twice"
    ps = [Proc([*SWEEP, "--out", str(out)], w) for _ in range(2)]
    for p in ps:
        p.wait(600)
    statuses = sorted(p.status for p in ps)
    loser = [p for p in ps if p.status == 2]
    MEASURED["two writers at once"] = (
        f"statuses {statuses}; the refused one said: {loser[0].err.strip()}"
        if loser
        else f"statuses {statuses} (none refused)"
    )
    bad = [] if statuses == [0, 2] else [f"statuses {statuses}"]
    try:
        sessions = len(json.loads((out / "manifest.json").read_text())["sessions"])
    except (OSError, ValueError, KeyError, TypeError):
        sessions = -1
    if sessions != 1 + (statuses == [0, 0]):
        bad.append(f"{sessions} sessions in the manifest")
    return bad


def stale_lock_is_taken_over_and_said(w: Path) -> list[str]:
    out = w / "stale"
    shutil.copytree(MADE, out)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    holder = {"pid": dead.pid, "host": socket.gethostname(), "command": "carrynet sweep"}
    (out / ".carrynet.lock.json").write_text(json.dumps(holder))
    p = run([*SWEEP, "--out", str(out)], w, 300)
    bad = [] if p.status == 0 else [f"status {p.status}"]
    if "took over the lock" not in p.err:
        bad.append("the take-over is not said")
    return bad


# ---- OS errors -------------------------------------------------------------------------------
ENOSPC_PLUGIN = """
import errno, os
_real, _n = os.fsync, [0]
def _fsync(fd):
    _n[0] += 1
    if _n[0] > 6:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    return _real(fd)
os.fsync = _fsync
"""


def full_disk_mid_study(w: Path) -> list[str]:
    (w / "enospc.py").write_text(ENOSPC_PLUGIN)
    out = w / "full"
    p = run([*SWEEP, "--plugin", str(w / "enospc.py"), "--out", str(out)], w, 300)
    bad = one_line_error(p, 1, str(out), "no space left on device", "rerun")
    if list(out.rglob("*.tmp")):
        bad.append("temporary files left")
    return bad


EROFS_PLUGIN = """
import errno
import carrynet.cli.run as r
def _boom(*a, **k):
    raise OSError(errno.EROFS, "Read-only file system")
r.run_config = _boom
"""


def os_error_without_a_path(w: Path) -> list[str]:
    (w / "erofs.py").write_text(EROFS_PLUGIN)
    p = run(["run", "S0", "--comm-only", "--plugin", str(w / "erofs.py")], w)
    return one_line_error(p, 1, "read-only file system")


EFBIG_PLUGIN = """
import errno
import pandas as pd
def _big(self, *a, **k):
    raise OSError(errno.EFBIG, "File too large")
pd.DataFrame.to_parquet = _big
"""


def file_too_large_for_the_trace(w: Path) -> list[str]:
    (w / "efbig.py").write_text(EFBIG_PLUGIN)
    p = run(["run", "S0", "--comm-only", "--trace", "t.parquet", "--plugin",
             str(w / "efbig.py")], w)  # fmt: skip
    bad = one_line_error(p, 1, "t.parquet", "file too large")
    if (w / "t.parquet").exists():
        bad.append("a truncated t.parquet left")
    return bad


# ---- stores ----------------------------------------------------------------------------------
MADE = Path()


def _store(w: Path, name: str) -> Path:
    out = w / name
    shutil.copytree(MADE, out, symlinks=True)
    return out


def _a_record(out: Path) -> Path:
    return sorted((out / "runs").glob("*.json"))[0]


def fifo_record_verify(w: Path) -> list[str]:
    out = _store(w, "fifo")
    rec = _a_record(out)
    rec.unlink()
    os.mkfifo(rec)
    p = run(["verify", str(out)], w, 60)
    return ["hang"] if p.hung else ([] if p.status == 1 and "FIFO" in p.out + p.err else
                                    [f"status {p.status}, the FIFO not named"])  # fmt: skip


def fifo_record_resume(w: Path) -> list[str]:
    out = _store(w, "fifo2")
    rec = _a_record(out)
    rec.unlink()
    os.mkfifo(rec)
    p = run([*SWEEP, "--out", str(out)], w, 120)
    return ["hang"] if p.hung else ([] if p.status == 0 else [f"status {p.status}"])


def record_to_dev_zero(w: Path) -> list[str]:
    out = _store(w, "zero")
    rec = _a_record(out)
    rec.unlink()
    rec.symlink_to("/dev/zero")
    p = run(["verify", str(out)], w, 60)
    if p.hung:
        return ["hang"]
    ok = p.status == 1 and "symbolic link" in p.out
    return [] if ok else [f"status {p.status}: {p.err[-80:]}"]


def _manifest_edit(w: Path, name: str, edit: dict, args: list[str]) -> list[str]:
    out = _store(w, name)
    m = out / "manifest.json"
    m.write_text(json.dumps({**json.loads(m.read_text()), **edit}))
    return one_line_error(run([a.replace("STORE", str(out)) for a in args], w, 120), 2,
                          str(out))  # fmt: skip


def manifest_tables_a_list_verify(w: Path) -> list[str]:
    return _manifest_edit(w, "m1", {"tables": []}, ["verify", "STORE"])


def manifest_sessions_5_resume(w: Path) -> list[str]:
    return _manifest_edit(w, "m2", {"sessions": 5}, [*SWEEP, "--out", "STORE"])


def manifest_binding_x_report(w: Path) -> list[str]:
    return _manifest_edit(w, "m3", {"binding": "x"}, ["report", "STORE"])


def empty_manifest_is_not_a_store(w: Path) -> list[str]:
    (w / "empty").mkdir()
    (w / "empty" / "manifest.json").write_text("{}")
    return one_line_error(run(["verify", str(w / "empty")], w), 2, "store")


def damaged_reading_verify(w: Path) -> list[str]:
    out = _store(w, "rd1")
    shutil.copytree(MADE, out / "readings" / "alt")
    s = out / "readings" / "alt" / "summary.parquet"
    s.write_bytes(s.read_bytes()[:100])
    p = run(["verify", str(out)], w)
    return (
        []
        if p.status == 1 and "readings/alt/summary.parquet" in p.out
        else [f"status {p.status}, the damaged reading not named"]
    )


def damaged_reading_report(w: Path) -> list[str]:
    out = _store(w, "rd2")
    shutil.copytree(MADE, out / "readings" / "alt")
    s = out / "readings" / "alt" / "summary.parquet"
    s.write_bytes(s.read_bytes()[:100])
    bad = one_line_error(run(["report", str(out)], w, 300), 2, str(s))
    if (out / "report").exists():
        bad.append("figures drawn first")
    return bad


# ---- render ----------------------------------------------------------------------------------
def render_empty_window(start: str, seconds: str | None) -> Callable[[Path], list[str]]:
    def case(w: Path) -> list[str]:
        args = ["render", "S0", "--start", start, "--out", "v.mp4"]
        p = run(args + (["--seconds", seconds] if seconds else []), w, 300)
        bad = one_line_error(p, 2, "frame")
        if p.wall_s > 60:
            bad.append(f"not up front ({p.wall_s:.0f} s)")
        return bad

    case.__name__ = f"render_start_{start}_seconds_{seconds}"
    return case


# ---- odds and ends ---------------------------------------------------------------------------
def dangling_out(args: list[str]) -> Callable[[Path], list[str]]:
    def case(w: Path) -> list[str]:
        (w / "dl").symlink_to(w / "gone")
        bad = one_line_error(run(args, w, 300), 2, "dangling")
        if (w / "gone").exists():
            bad.append("written through the link")
        return bad

    case.__name__ = f"dangling_out_{args[0]}"
    return case


def control_characters_in_a_path(w: Path) -> list[str]:
    p = run(["run", "S0", "--comm-only", "--json", "no\x1b[2J\ndir/x.json"], w)
    bad = one_line_error(p, 2)
    if "\x1b" in p.err:
        bad.append("raw escape sequence shown")
    return bad


GYM = """
from carrynet.gym import SamplingPeriodEnv
env = SamplingPeriodEnv("S0", horizon_s=10.0)
env.reset(seed=0)
env.close()
try:
    env.step(env.action_space.sample())
except RuntimeError:
    print("raised")
"""


def gym_step_after_close(w: Path) -> list[str]:
    p = Proc([], w, entry=["-c", GYM]).wait(300)
    return [] if "raised" in p.out else ["step after close ran"]


CASES: dict[str, list[Callable[[Path], list[str]]]] = {
    "interrupts": [
        ctrl_c_during_import,
        two_ctrl_c_during_reproduce_jobs_2,
        ctrl_c_during_reproduce_jobs_1,
        ctrl_c_during_dask,
        sigterm_during_a_run,
        sigterm_during_render_stops_its_child,
    ],  # fmt: skip
    "writers": [second_writer_is_refused, two_writers_at_once, stale_lock_is_taken_over_and_said],
    "os errors": [full_disk_mid_study, os_error_without_a_path, file_too_large_for_the_trace],
    "stores": [
        fifo_record_verify,
        fifo_record_resume,
        record_to_dev_zero,
        manifest_tables_a_list_verify,
        manifest_sessions_5_resume,
        manifest_binding_x_report,
        empty_manifest_is_not_a_store,
        damaged_reading_verify,
        damaged_reading_report,
    ],  # fmt: skip
    "render": [render_empty_window("199.99", None), render_empty_window("0", "0.001")],
    "odds and ends": [
        dangling_out([*SWEEP, "--out", "dl"]),
        dangling_out(["render", "S0", "--out", "dl"]),
        control_characters_in_a_path,
        gym_step_after_close,
    ],  # fmt: skip
}
MEASURED: dict[str, object] = {}


def main(only: set[str] | None = None) -> dict[str, tuple[int, int]]:
    """Run the cases (of the classes in ``only``, default all); print one line per case and
    return ``{class: (cases, broken)}``."""
    global MADE
    counts: dict[str, tuple[int, int]] = {}
    with tempfile.TemporaryDirectory(prefix="carrynet-hostile19-") as tmp:
        MADE = Path(tmp) / "made"
        made = run([*SWEEP, "--out", str(MADE)], Path(tmp), 600)
        assert made.status == 0, made.err
        for cls, cases in CASES.items():
            if only and cls not in only:
                continue
            broken = 0
            for case in cases:
                w = Path(tmp) / case.__name__
                w.mkdir()
                bad = case(w)
                broken += bool(bad)
                print(f"{'!! ' + ', '.join(bad) + ' ' if bad else ''}[{cls}] {case.__name__}",
                      flush=True)  # fmt: skip
            counts[cls] = (len(cases), broken)
    for k, v in MEASURED.items():
        print(f"measured: {k}: {v}")
    return counts
