"""Ctrl-C and SIGTERM for the ``carrynet`` command: one line, ``carrynet: interrupted``, exit
status 130 (SIGINT) or 143 (SIGTERM), no traceback, no hang, no child process left running.

:func:`install` (the command's entry point calls it before the ~4 s import of the rest of
carrynet) sets a handler for both signals:

- the first signal raises :class:`Interrupted` in the main thread (a :class:`BaseException`
  that is not a :class:`KeyboardInterrupt`, so no library turns it into something else); the
  command unwinds, executors stop their workers, temporary files are removed, and the entry
  point says the line and exits;
- a watchdog started with it ends the process after :data:`GRACE_S` seconds whatever the
  unwinding is doing (:func:`hard_exit`);
- a second signal ends it at once (:func:`hard_exit`): every child process is killed, the
  temporary files registered with :func:`remove_on_exit` are removed, the line is said.

Files are written to a temporary name and renamed when whole, so an interrupt at any moment
leaves each output whole or absent. Nothing here imports more than the standard library (and
psutil, already a dependency of Dask, when it stops children).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import NoReturn

#: Seconds the command has to unwind after the first signal before it is ended.
GRACE_S = 5.0
#: The one line said on an interrupt.
MESSAGE = "carrynet: interrupted"
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):
    """Raised in the main thread by the first SIGINT or SIGTERM; ``status`` is the exit status
    (128 + the signal number: 130 for SIGINT, 143 for SIGTERM)."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum
        self.status = 128 + signum


_state: dict[str, object] = {"count": 0, "said": False, "installed": False}
_temp_paths: set[str] = set()
_lock = threading.RLock()  # re-entrant: a second signal may arrive inside the first handler


def installed() -> bool:
    """Whether :func:`install` ran in this process (the ``carrynet`` command, not a library
    caller or a test calling :func:`carrynet.cli.main`)."""
    return bool(_state["installed"])


def install(grace_s: float = GRACE_S) -> None:
    """Handle SIGINT and SIGTERM as the module says (main thread only).

    A signal may be delivered to any thread; Python runs its handler in the main thread only
    when that thread next runs Python code, which a main thread blocked in a wait may not do
    for long. So every signal is also written to a pipe (:func:`signal.set_wakeup_fd`, which
    the signal itself does, whatever thread it reaches), and a watchdog thread reading it ends
    the process at the second signal, or :data:`GRACE_S` after the first."""
    _state["grace_s"] = grace_s
    _state["installed"] = True
    for sig in _SIGNALS:
        signal.signal(sig, _handler)
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    threading.Thread(target=_watchdog, args=(read_fd, grace_s), daemon=True).start()
    with contextlib.suppress(ImportError):  # now: two threads may need it at once later
        import psutil  # noqa: F401


def _handler(signum: int, _frame: object) -> None:
    with _lock:
        _state["count"] = int(_state["count"]) + 1  # type: ignore[call-overload]
        first = _state["count"] == 1
    if not first:
        hard_exit(128 + signum)
    _state["status"] = 128 + signum
    raise Interrupted(signum)


def _watchdog(read_fd: int, grace_s: float) -> None:
    """Count the SIGINT and SIGTERM written to ``read_fd``: end the process at the second,
    or ``grace_s`` after the first."""
    import select

    wanted = {int(s) for s in _SIGNALS}
    seen: list[int] = []
    deadline = None
    while True:
        timeout = None if deadline is None else max(0.0, deadline - time.monotonic())
        ready, _, _ = select.select([read_fd], [], [], timeout)
        if not ready:  # the grace after the first signal is over
            hard_exit(128 + seen[0])
        seen += [b for b in os.read(read_fd, 64) if b in wanted]
        if len(seen) >= 2:
            hard_exit(128 + seen[1])
        if seen and deadline is None:
            deadline = time.monotonic() + grace_s


def say_once() -> None:
    """Write :data:`MESSAGE` to stderr, once per process when :func:`installed` (straight to
    the file descriptor: it must work inside a signal handler and after stderr is gone)."""
    with _lock:
        if _state["said"] and installed():
            return
        _state["said"] = True
    if not installed():  # carrynet.cli.main called in-process: its caller's stderr
        print(MESSAGE, file=sys.stderr, flush=True)
        return
    with contextlib.suppress(OSError, ValueError):
        sys.stderr.flush()
    with contextlib.suppress(OSError):
        os.write(2, (MESSAGE + "\n").encode())


def hard_exit(status: int) -> None:
    """End the process now: kill every child process, remove the registered temporary files,
    say :data:`MESSAGE`, ``os._exit(status)`` (no atexit handler runs: one could wait for a
    worker that is gone)."""
    stop_children(timeout_s=0.0)
    remove_temp_files()
    say_once()
    with contextlib.suppress(OSError, ValueError):
        sys.stdout.flush()
    os._exit(status)


def stop_children(timeout_s: float = 1.0) -> int:
    """Stop every descendant process of this one: SIGTERM, then SIGKILL those still alive
    after ``timeout_s`` (at once when 0); returns how many there were."""
    try:
        import psutil
    except ImportError:  # pragma: no cover - psutil comes with dask[distributed]
        return 0
    try:
        kids = psutil.Process().children(recursive=True)
    except psutil.Error:
        return 0
    return kill_processes(kids, timeout_s)


def kill_processes(procs: list, timeout_s: float = 1.0) -> int:
    """SIGTERM the psutil processes ``procs``, then SIGKILL those alive after ``timeout_s``."""
    import psutil

    for p in procs:
        with contextlib.suppress(psutil.Error):
            p.kill() if timeout_s <= 0 else p.terminate()
    if timeout_s > 0:
        _gone, alive = psutil.wait_procs(procs, timeout=timeout_s)
        for p in alive:
            with contextlib.suppress(psutil.Error):
                p.kill()
    return len(procs)


def remove_on_exit(path: str | os.PathLike) -> None:
    """Register a temporary file for :func:`hard_exit` to remove (:func:`forget` it once it
    is renamed into place or removed)."""
    _temp_paths.add(os.fspath(path))


def forget(path: str | os.PathLike) -> None:
    """Undo :func:`remove_on_exit`."""
    _temp_paths.discard(os.fspath(path))


def remove_temp_files() -> None:
    """Remove the files registered with :func:`remove_on_exit` (those still there)."""
    for p in list(_temp_paths):
        with contextlib.suppress(OSError):
            os.unlink(p)
        _temp_paths.discard(p)


def worker_signals() -> None:
    """In a worker process: ignore SIGINT (a terminal's Ctrl-C reaches the whole process
    group; the parent stops its workers itself, so none prints a traceback) and take back
    the default SIGTERM (a forked worker inherits the parent's handler)."""
    with contextlib.suppress(ValueError, OSError):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


@contextlib.contextmanager
def spawned_children_ignore_sigint() -> Iterator[None]:
    """While the block runs (and the processes it starts run), a process that
    :mod:`multiprocessing` spawns (a Dask worker: ``spawn`` start method) starts with SIGINT
    ignored, so a terminal's Ctrl-C prints no traceback from it: the parent stops it. The
    spawn executable is a two-line shell script, ``trap '' INT; exec python "$@"`` (an ignored
    signal stays ignored across ``exec``, and Python then installs no KeyboardInterrupt);
    a signal mask would not do, the spawn resets it. On a system without ``/bin/sh`` the
    block runs unchanged."""
    from multiprocessing import spawn

    if not os.path.exists("/bin/sh"):
        yield
        return
    import tempfile

    before = spawn.get_executable()
    folder = tempfile.mkdtemp(prefix="carrynet-spawn-")
    script = os.path.join(folder, "python")
    with open(script, "w") as fh:
        fh.write(f"#!/bin/sh\ntrap '' INT\nexec '{os.fsdecode(before)}' \"$@\"\n")
    os.chmod(script, 0o755)
    spawn.set_executable(script)
    try:
        yield
    finally:
        spawn.set_executable(before)
        with contextlib.suppress(OSError):
            os.unlink(script)
            os.rmdir(folder)


def child_pids() -> set[int]:
    """The pids of this process's descendants now (empty without psutil)."""
    try:
        import psutil

        return {p.pid for p in psutil.Process().children(recursive=True)}
    except (ImportError, Exception):  # noqa: BLE001 - a process that ended meanwhile
        return set()


def kill_pids(pids: list[int] | set[int], timeout_s: float = 1.0) -> int:
    """:func:`kill_processes` of the processes ``pids`` and their descendants (those still
    running)."""
    try:
        import psutil
    except ImportError:  # pragma: no cover
        return 0
    procs = []
    for pid in pids:
        with contextlib.suppress(psutil.Error):
            p = psutil.Process(pid)
            procs += [*p.children(recursive=True), p]
    return kill_processes(procs, timeout_s)


def run_program(load_main: Callable[[], Callable[[], int]]) -> NoReturn:
    """The ``carrynet`` command: :func:`install`, then ``load_main()`` (the import of the
    command line, seconds long: an interrupt there is handled too) and its ``main()``; exit
    with its status. On an interrupt (130, 143) the children are killed (a worker cut short
    leaves at most a temporary file: the store stays whole), the line is said once and the
    process ends at once, without atexit handlers (one could wait for a worker that is gone)."""
    try:
        install()
        status = load_main()()
    except (Interrupted, KeyboardInterrupt) as exc:
        status = getattr(exc, "status", 130)
        hard_exit(status)
    if status in (130, 143):
        hard_exit(status)
    sys.exit(status)
