"""One writer per result store: a lock on ``DIR/.carrynet.lock`` (the ``filelock`` library: an
``flock`` the kernel releases when the holder dies) and, beside it, ``DIR/.carrynet.lock.json``
naming the holder (pid, host, command, start time).

- A second writer is refused at once with a :class:`~carrynet.errors.ConfigError` naming the
  holder (exit 2), before it reads or writes anything of the store.
- A lock left by a process that died (its holder file is still there, the lock is free: the
  kernel released it) is taken over, and :class:`StoreLock` says so (``notify``).
- Within one process the lock is re-entrant: a study holding ``DIR`` may open the stores under
  it (``DIR/readings/<name>/``) without waiting for itself.
- Readers (``carrynet report``, ``carrynet verify``) take no lock: every file is written
  atomically, so they read whole files while a study writes.
- A store directory the lock had to create is removed again when the command fails before
  writing anything else in it (a refused command leaves nothing behind).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import functools
import inspect
import json
import os
import shutil
import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from carrynet.errors import ConfigError
from carrynet.store.files import atomic_write_json
from carrynet.store.oserrors import store_errors
from carrynet.store.paths import shown

LOCK_NAME = ".carrynet.lock"
HOLDER_NAME = ".carrynet.lock.json"
#: How long a refused writer waits for the holder to have written who it is.
_HOLDER_WAIT_S = 2.0

#: The roots this process holds, with how many times (re-entrant).
_held: dict[Path, int] = {}

F = TypeVar("F", bound=Callable[..., Any])


def _this_holder(command: Any) -> dict[str, Any]:
    if isinstance(command, dict):
        command = command.get("argv") or command.get("command")
    argv = [str(a) for a in (command if isinstance(command, list | tuple) else sys.argv)]
    if argv and Path(argv[0]).name in ("__main__.py", "carrynet", "-m"):
        argv = argv[1:]
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "command": "carrynet " + " ".join(argv) if argv else "carrynet",
        "started": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
    }


def _read_holder(path: Path) -> dict[str, Any] | None:
    try:
        with open(path, "rb") as fh:  # a small file of ours: bounded read
            data = json.loads(fh.read(65536))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _alive_here(holder: dict[str, Any]) -> bool:
    """Whether the holder's process runs on this host."""
    if holder.get("host") != socket.gethostname():
        return False
    try:
        os.kill(int(holder.get("pid", -1)), 0)
    except (OSError, ValueError, TypeError, OverflowError):
        return False
    return True


def describe(holder: dict[str, Any] | None) -> str:
    """``pid 123 on host h since 2026-12-17 18:00:00 UTC: carrynet reproduce ...``."""
    if not holder:
        return "another process (it has not said which yet)"
    cmd = shown(str(holder.get("command", "?")))
    return (
        f"pid {holder.get('pid', '?')} on {shown(str(holder.get('host', '?')))} since "
        f"{holder.get('started', '?')}: {cmd}"
    )


class StoreLock:
    """The writer's lock on the store ``root`` (see the module); a context manager.

    ``command``: what to record as the holder (``argv`` list or the manifest's command dict;
    default ``sys.argv``). ``notify``: where the take-over of a stale lock is said (default
    stderr)."""

    def __init__(
        self,
        root: str | Path,
        command: Any = None,
        notify: Callable[[str], None] | None = None,
    ) -> None:
        self.root = Path(root).absolute()
        self.command = command
        self.notify = notify or (lambda m: print(m, file=sys.stderr))
        self._lock: Any = None
        self._created: Path | None = None
        self._mine: Path | None = None

    @property
    def holder_path(self) -> Path:
        return self.root / HOLDER_NAME

    def _held_here(self) -> Path | None:
        for p in (self.root, *self.root.parents):
            if p in _held:
                return p
        return None

    def acquire(self) -> StoreLock:
        """Take the lock or raise ConfigError naming its holder."""
        held = self._held_here()
        if held is not None:  # this process holds the store or one around it
            _held[held] += 1
            self._mine = held
            return self
        from filelock import FileLock, Timeout

        self._created = _first_missing(self.root)
        self.root.mkdir(parents=True, exist_ok=True)
        lock = FileLock(str(self.root / LOCK_NAME), timeout=0)
        try:
            lock.acquire()
        except Timeout:
            holder = None
            t_end = time.monotonic() + _HOLDER_WAIT_S
            while holder is None and time.monotonic() < t_end:
                holder = _read_holder(self.holder_path)  # being written by the winner
                if holder is None:
                    time.sleep(0.05)
            raise ConfigError(
                f"{shown(self.root)} is being written by another carrynet ({describe(holder)}); "
                "one writer per store: wait for it to end (carrynet report and carrynet "
                "verify work meanwhile), or use another --out"
            ) from None
        self._lock = lock
        stale = _read_holder(self.holder_path)
        if stale is not None and stale.get("pid") != os.getpid():
            where = "" if stale.get("host") == socket.gethostname() else ", on another host"
            gone = "" if _alive_here(stale) else ", which is no longer running"
            self.notify(
                f"carrynet: {shown(self.root)}: took over the lock left by {describe(stale)}"
                f"{where}{gone} (its runs that left no record are redone)"
            )
        atomic_write_json(self.holder_path, _this_holder(self.command))
        _held[self.root] = 1
        self._mine = self.root
        return self

    def release(self, failed: bool = False) -> None:
        """Give the lock back (the holder file goes first); when ``failed`` and the lock
        created the store directory that holds nothing else, remove the directory."""
        mine, self._mine = self._mine, None
        if mine is None:
            return
        _held[mine] -= 1
        if _held[mine] > 0:
            return
        del _held[mine]
        with contextlib.suppress(OSError):
            self.holder_path.unlink()
        if self._lock is not None:
            self._lock.release()
            self._lock = None
        if failed and self._created is not None:
            _remove_if_only_locks(self._created, self.root)

    def __enter__(self) -> StoreLock:
        return self.acquire()

    def __exit__(self, kind: type[BaseException] | None, *exc: object) -> None:
        self.release(failed=kind is not None)


def _first_missing(path: Path) -> Path | None:
    """The outermost directory on the way to ``path`` that does not exist yet (None when
    ``path`` exists)."""
    missing = None
    for p in (path, *path.parents):
        if p.exists() or p.is_symlink():
            break
        missing = p
    return missing


def _remove_if_only_locks(top: Path, root: Path) -> None:
    names = {LOCK_NAME, HOLDER_NAME}
    for d, subdirs, files in os.walk(top):
        if set(files) - names or (Path(d) != root and Path(d) not in root.parents and files):
            return
        if Path(d) == root and subdirs:
            return
    shutil.rmtree(top, ignore_errors=True)


def locked_store(arg: str, *, command: str = "command", notify: str = "notify") -> Callable[[F], F]:
    """Decorator: the function runs holding :class:`StoreLock` on its argument ``arg`` (the
    store directory), with the holder's ``command`` and ``notify`` taken from its arguments
    of those names when it has them; an OS error in it is said in words with the path
    (:func:`carrynet.store.oserrors.store_errors`). A ``dry_run`` writes nothing, so it
    takes no lock (and creates no directory)."""

    def deco(fn: F) -> F:
        sig = inspect.signature(fn)

        @functools.wraps(fn)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            bound = sig.bind_partial(*args, **kwargs)
            bound.apply_defaults()
            params = bound.arguments
            root = params.get(arg)
            if root is None or params.get("dry_run"):
                return fn(*args, **kwargs)
            with store_errors(), StoreLock(root, params.get(command), params.get(notify)):
                return fn(*args, **kwargs)

        return wrapper  # type: ignore[return-value]

    return deco
