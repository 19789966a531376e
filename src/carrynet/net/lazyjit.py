"""``@njit`` that imports numba on first compiled use: carrynet's own compiled functions.

numba's import and the initialisation of its compiler cost about 1.5 s of every process that
touches it, which is most of a short command's time (docs/experiments.md, "Startup"). Every
``@njit`` function of carrynet is declared with :func:`njit` from here instead of numba's: the
decorator only records the plain function and numba's options, and the numba dispatcher is
made (numba imported) the first time the function is called, compiled into other code or asked
for one of the dispatcher's attributes. Its behaviour is then numba's in every respect
(``cache=True`` included); ``py_func`` is the plain function, as on a numba dispatcher.

Inside :func:`plain_calls` (a context of this thread), a call from Python runs the plain
function instead: the plain reference loop (:mod:`carrynet.net.reference`) runs there, so that
the parts' helpers it reaches (``next_slot_ns_nb``, ``ewma_nb``, ...) run as plain Python and
the loop needs no numba at all. The two give the same numbers: the plain loop is checked packet
for packet against the compiled kernel (tests/test_startup_loops.py, tests/test_network.py).

numba compiles a function that calls one of these (the kernel, a user's ``@njit`` part calling
``carrynet.net.sampling.ewma_nb``) as it would a call of the dispatcher: the type of a lazy
function is its dispatcher's (registered with numba's ``typeof`` when numba is first needed
here, or when this module is imported after numba).
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import sys
from collections.abc import Callable, Iterator
from typing import Any

_PLAIN: contextvars.ContextVar[bool] = contextvars.ContextVar("carrynet_plain_calls", default=False)


def numba_loaded() -> bool:
    """True when this process has imported numba already (its start is paid)."""
    return "numba" in sys.modules


@contextlib.contextmanager
def plain_calls() -> Iterator[None]:
    """Calls of lazy ``@njit`` functions from Python run their plain function in this block
    (this thread and context only); compiling code that calls them is not affected."""
    token = _PLAIN.set(True)
    try:
        yield
    finally:
        _PLAIN.reset(token)


def in_plain_calls() -> bool:
    """True inside :func:`plain_calls`."""
    return _PLAIN.get()


class LazyDispatcher:
    """A plain function and the numba options to compile it with; the numba dispatcher is
    made on first need (:attr:`dispatcher`)."""

    def __init__(self, py_func: Callable, options: dict[str, Any]) -> None:
        self.py_func = py_func
        self.options = options
        self._dispatcher: Any = None
        functools.update_wrapper(self, py_func)

    @property
    def dispatcher(self) -> Any:
        """numba's dispatcher of :attr:`py_func` (numba imported on the first call)."""
        if self._dispatcher is None:
            import numba

            register_typeof()
            self._dispatcher = numba.njit(**self.options)(self.py_func)
        return self._dispatcher

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if _PLAIN.get():
            return self.py_func(*args, **kwargs)
        return self.dispatcher(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        # only for names not found on the instance: the dispatcher's (``signatures``, ...)
        if name.startswith("__") or name in ("py_func", "options", "_dispatcher"):
            raise AttributeError(name)
        return getattr(self.dispatcher, name)

    def __reduce__(self) -> tuple:
        # by reference where the module holds this object under the function's name (the
        # decorator form), else rebuilt around the plain function (``f_nb = njit()(f)``)
        fn = self.py_func
        module = sys.modules.get(fn.__module__)
        if module is not None and getattr(module, fn.__qualname__, None) is self:
            return (_module_attribute, (fn.__module__, fn.__qualname__))
        return (LazyDispatcher, (fn, self.options))

    def __repr__(self) -> str:
        state = "compiled" if self._dispatcher is not None else "not compiled yet"
        return f"<lazy njit {self.py_func.__module__}.{self.py_func.__qualname__} ({state})>"


def _module_attribute(module: str, name: str) -> Any:
    """``module.name`` (what a pickled :class:`LazyDispatcher` is rebuilt from)."""
    import importlib

    return getattr(importlib.import_module(module), name)


def njit(fn: Callable | None = None, **options: Any) -> Any:
    """numba's ``njit`` with numba imported on first use: ``@njit``, ``@njit(cache=True)``
    and ``njit(cache=True)(fn)`` as with numba. Returns a :class:`LazyDispatcher`."""
    if fn is not None:
        if not callable(fn):
            raise TypeError("carrynet.net.lazyjit.njit takes options as keywords only")
        return LazyDispatcher(fn, options)
    return lambda f: LazyDispatcher(f, options)


def dispatcher_of(fn: Any) -> Any:
    """numba's dispatcher of ``fn`` (``fn`` itself unless it is a :class:`LazyDispatcher`)."""
    return fn.dispatcher if isinstance(fn, LazyDispatcher) else fn


@functools.cache
def register_typeof() -> None:
    """Teach numba that a lazy function is typed as its dispatcher (once per process; imports
    numba)."""
    from numba.extending import typeof_impl

    @typeof_impl.register(LazyDispatcher)
    def _typeof_lazy(val: LazyDispatcher, c: Any) -> Any:
        return typeof_impl(val.dispatcher, c)


if numba_loaded():  # numba is there already: register now, so that any compile sees lazy ones
    register_typeof()
