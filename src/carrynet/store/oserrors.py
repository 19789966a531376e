"""OS errors in words: ``PATH: no space left on device``, never ``[Errno 28]``; and the error
of a store's writer, which adds that the store is consistent (every file is written
atomically) and how to go on."""

from __future__ import annotations

import contextlib
import errno as _errno
import functools
import os
import re
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

from carrynet.errors import CarrynetError
from carrynet.store.paths import shown

F = TypeVar("F", bound=Callable[..., Any])

#: What to do about some errors, said after the cause.
_HINTS = {
    _errno.ENOSPC: "free some space",
    _errno.EDQUOT: "free some space or raise the quota",
    _errno.EROFS: "use a writable --out",
    _errno.EACCES: "check the permissions",
    _errno.EPERM: "check the permissions",
    _errno.EFBIG: "raise the file-size limit (ulimit -f)",
}
RESUME = "the store is consistent; rerun the same command to resume"
_ERRNO_PREFIX = re.compile(r"^\[Errno -?\d+\]\s*")


class StoreWriteError(CarrynetError):
    """An OS error while a study wrote its store (exit 1): the path, the cause in words,
    that the store is consistent and that rerunning the command resumes it."""


def cause(exc: OSError) -> str:
    """The cause of ``exc`` in words, lower case: ``no space left on device``."""
    text = exc.strerror or (os.strerror(exc.errno) if exc.errno else "")
    if not text:
        text = _ERRNO_PREFIX.sub("", str(exc)) or type(exc).__name__
    return text[:1].lower() + text[1:]


def describe(exc: OSError) -> str:
    """``PATH: cause`` (``SRC -> DST: cause`` for a rename), the path shown escaped
    (:func:`carrynet.store.paths.shown`); the cause alone when the error has no path."""
    what = cause(exc)
    if exc.filename is None:
        return what
    where = shown(exc.filename)
    if exc.filename2 is not None:
        where += f" -> {shown(exc.filename2)}"
    return f"{where}: {what}"


def with_path(exc: OSError, path: str | os.PathLike) -> OSError:
    """``exc`` with ``path`` as its file name when it has none (a write to an open file)."""
    if exc.filename is None:
        new = type(exc)(exc.errno, exc.strerror or cause(exc), os.fspath(path))
        new.__traceback__ = exc.__traceback__
        return new
    return exc


@contextlib.contextmanager
def store_errors() -> Iterator[None]:
    """An OSError in the block becomes :class:`StoreWriteError`: ``PATH: cause (the store is
    consistent; rerun the same command to resume[; hint])``."""
    try:
        yield
    except OSError as exc:
        hint = _HINTS.get(exc.errno or 0)
        tail = f"{RESUME}" + (f" once you {hint}" if hint else "")
        raise StoreWriteError(f"{describe(exc)} ({tail})") from exc


def in_words(fn: F) -> F:
    """Decorator: :func:`store_errors` around ``fn``."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with store_errors():
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
