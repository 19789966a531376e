"""Reading a store's files without trusting them: stat before open, regular files only, no
symbolic link out of the store, bounded reads. A FIFO in place of a record would make
``open`` wait for a writer forever, a link to ``/dev/zero`` would be read until memory runs
out: each is refused with a reason instead (:func:`file_problem`), and what is read is opened
non-blocking and checked again on the open descriptor (no race between the stat and the
open).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from carrynet.errors import CarrynetError
from carrynet.store.paths import shown

#: The largest JSON file of a store read (a record, the manifest): far above any real one.
MAX_JSON_BYTES = 64 << 20

_KINDS = (
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISDIR, "a directory"),
)


class UnsafeFile(CarrynetError):
    """A store file that is not a regular file of the store, or too big; ``path`` and
    ``reason`` (``is a FIFO, not a regular file``)."""

    def __init__(self, path: str | os.PathLike, reason: str) -> None:
        super().__init__(f"{shown(path)}: {reason}")
        self.path = Path(path)
        self.reason = reason


def _kind(mode: int) -> str | None:
    for test, name in _KINDS:
        if test(mode):
            return name
    return None if stat.S_ISREG(mode) else "not a regular file"


def _inside(path: Path, root: Path) -> bool:
    real, top = os.path.realpath(path), os.path.realpath(root)
    return real == top or real.startswith(top.rstrip(os.sep) + os.sep)


def file_problem(path: str | os.PathLike, root: str | os.PathLike | None = None) -> str | None:
    """Why ``path`` must not be read as a store file, or None when it is a regular file (a
    symbolic link to a regular file inside ``root`` is one too); ``"missing"`` when there is
    nothing at ``path``. Never opens it."""
    p = Path(path)
    try:
        lst = os.lstat(p)
    except FileNotFoundError:
        return "missing"
    except OSError as exc:
        return f"cannot be examined ({exc.strerror or exc})"
    if stat.S_ISLNK(lst.st_mode):
        if root is not None and not _inside(p, Path(root)):
            return (
                f"is a symbolic link out of the store (to {shown(os.path.realpath(p))}); "
                "a store's files are its own"
            )
        try:
            st = os.stat(p)
        except OSError:
            return "is a dangling symbolic link"
        kind = _kind(st.st_mode)
        return None if kind is None else f"is a symbolic link to {kind}, not a regular file"
    kind = _kind(lst.st_mode)
    return None if kind is None else f"is {kind}, not a regular file"


def check_file(path: str | os.PathLike, root: str | os.PathLike | None = None) -> None:
    """Raise :class:`UnsafeFile` when :func:`file_problem` finds one (``missing`` included)."""
    why = file_problem(path, root)
    if why is not None:
        raise UnsafeFile(path, why)


def open_regular(path: str | os.PathLike, root: str | os.PathLike | None = None) -> int:
    """A read-only descriptor of the regular file ``path`` (:func:`check_file`, then opened
    non-blocking and checked again on the descriptor); the caller closes it."""
    check_file(path, root)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    try:
        kind = _kind(os.fstat(fd).st_mode)
        if kind is not None:
            raise UnsafeFile(path, f"is {kind}, not a regular file")
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


def read_bytes(
    path: str | os.PathLike,
    root: str | os.PathLike | None = None,
    limit: int = MAX_JSON_BYTES,
) -> bytes:
    """The bytes of the regular file ``path`` (:func:`open_regular`), at most ``limit``: a
    longer file is an :class:`UnsafeFile` (``is more than N bytes``)."""
    fd = open_regular(path, root)
    with os.fdopen(fd, "rb") as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise UnsafeFile(path, f"is more than {limit} bytes, more than a store file can be")
    return data
