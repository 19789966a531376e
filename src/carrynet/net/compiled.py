"""How a part's ``numba.njit`` function runs inside the compiled network kernel.

The kernel (:mod:`carrynet.net.kernel`) is compiled once and cached on disk; it calls each part
through a C function pointer of one fixed signature, so that a user's MAC or policy needs no
recompilation of the kernel (and no change to it). A part author writes an ordinary ``@njit``
function with typed arguments; :func:`mac_cfunc`, :func:`sampling_cfunc`, :func:`loss_cfunc`
and :func:`leadership_cfunc` (a dynamic leadership policy) wrap it once per process into a
``numba.cfunc`` of :data:`SIGNATURE`:

- the part's constants, a :class:`typing.NamedTuple` of numbers that the part builds from its
  parameters (``constants(params, cfg)``), cross the boundary as a float64 array (``pack``)
  and are rebuilt on the other side (``unpacker``) — integers are exact up to 2**53;
- its per-packet random draws are a row of a ``(P, K)`` float64 array;
- its mutable state, where it has one, is a float64 array.

One call costs a few nanoseconds (an indirect call), next to about a microsecond per packet
for the whole event loop.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple, get_type_hints

import numpy as np
from llvmlite import ir
from numba import carray, cfunc, float64, int64, njit, types
from numba.extending import intrinsic

from carrynet.net.packets import TxContext

_PTR = types.CPointer(float64)
#: ``status = fn(args, consts, draws, state, out)``: every part's C signature.
SIGNATURE = int64(_PTR, _PTR, _PTR, _PTR, _PTR)
#: The numba type of a part function inside the kernel.
PART_TYPE = types.FunctionType(SIGNATURE)
#: Length of the ``args`` and ``out`` scratch arrays the kernel passes.
N_ARGS = 10
N_OUT = 4
_MAX_EXACT_INT = 2**53


class NoConstants(NamedTuple):
    """The constants of a part that needs none."""


def _int_fields(nt: type) -> tuple[bool, ...]:
    """Which fields of the NamedTuple class ``nt`` are declared ``int``."""
    hints = get_type_hints(nt)
    return tuple(hints.get(f) is int for f in nt._fields)


def pack(consts: NamedTuple) -> np.ndarray:
    """A part's constants as a float64 array ``(n_fields,)`` for the kernel (at least one
    element, so that a part without constants still passes a valid pointer)."""
    values = []
    for name, v in zip(consts._fields, consts, strict=True):
        if isinstance(v, (bool, np.bool_)):
            v = float(v)
        if isinstance(v, (int, np.integer)) and abs(int(v)) >= _MAX_EXACT_INT:
            raise ValueError(f"{type(consts).__name__}.{name}={v} is too large to pass exactly")
        if not isinstance(v, (int, float, np.integer, np.floating)):
            raise TypeError(f"{type(consts).__name__}.{name} must be a number, got {v!r}")
        values.append(float(v))
    return np.array(values or [0.0], dtype=np.float64)


@functools.cache
def unpacker(nt: type) -> Callable[[np.ndarray], Any]:
    """An ``@njit`` function ``a -> nt(...)`` that rebuilds the constants from :func:`pack`'s
    array (``int`` fields cast back to int64)."""
    items = ", ".join(
        f"int64(a[{i}])" if is_int else f"a[{i}]" for i, is_int in enumerate(_int_fields(nt))
    )
    namespace: dict[str, Any] = {"NT": nt, "int64": np.int64}
    exec(f"def unpack(a):\n    return NT({items})\n", namespace)  # noqa: S102 - generated
    return njit(namespace["unpack"])


def _n_consts(nt: type) -> int:
    return max(1, len(nt._fields))


@functools.cache
def mac_cfunc(fn: Callable, consts_type: type) -> Any:
    """Wrap ``fn(ctx: TxContext, c: consts_type, draws: (K,)) -> (tx_s, access_s, post_s,
    status)``. The kernel passes ``args = [t_ns, sender, j, period_s, n_robots, slot_ns,
    frame_ns, frame_s, K]`` and the ``(P, K)`` draws (row ``j`` is the packet's), and reads
    ``out[0:3] = tx_s, access_s, post_s``."""
    unpack, nc = unpacker(consts_type), _n_consts(consts_type)

    @cfunc(SIGNATURE)
    def wrapper(args, consts, draws, state, out):  # pragma: no cover - compiled
        a = carray(args, N_ARGS)
        ctx = TxContext(
            int64(a[0]), int64(a[1]), int64(a[2]), a[3], int64(a[4]), int64(a[5]),
            int64(a[6]), a[7],
        )  # fmt: skip
        k = int64(a[8])
        row = carray(draws, (int64(a[2]) + 1) * k)[int64(a[2]) * k :]
        tx_s, access_s, post_s, status = fn(ctx, unpack(carray(consts, nc)), row)
        o = carray(out, N_OUT)
        o[0] = tx_s
        o[1] = access_s
        o[2] = post_s
        return int64(status)

    return wrapper


@functools.cache
def sampling_cfunc(fn: Callable, consts_type: type) -> Any:
    """Wrap ``fn(t_s, dhat_s, state: (S,), c: consts_type) -> period_s``. The kernel passes
    ``args = [t_s, dhat_s, S]`` and reads ``out[0] = period_s``; ``state`` persists."""
    unpack, nc = unpacker(consts_type), _n_consts(consts_type)

    @cfunc(SIGNATURE)
    def wrapper(args, consts, draws, state, out):  # pragma: no cover - compiled
        a = carray(args, N_ARGS)
        o = carray(out, N_OUT)
        o[0] = fn(a[0], a[1], carray(state, int64(a[2])), unpack(carray(consts, nc)))
        return 0

    return wrapper


@functools.cache
def closed_sampling_cfunc(tick_fn: Callable, send_fn: Callable, consts_type: type) -> Any:
    """Wrap a plant-reading policy's ``compiled_closed`` pair for the compiled closed loop:
    ``tick_fn(t_s, dhat_s, state: (S,), c, view: (V,)) -> period_s`` and ``send_fn(t_s,
    last_sent_s, state, c, view) -> bool`` (``view``: :mod:`carrynet.net.view`). The loop
    passes ``args = [t_s, dhat_s or last_sent_s, S, mode, V]`` (mode 0: tick, ``out[0] =
    period_s``; mode 1: send now?, returned as 1 or 0) and the view in the ``draws`` slot."""
    unpack, nc = unpacker(consts_type), _n_consts(consts_type)

    @cfunc(SIGNATURE)
    def wrapper(args, consts, view, state, out):  # pragma: no cover - compiled
        a = carray(args, N_ARGS)
        st = carray(state, int64(a[2]))
        v = carray(view, int64(a[4]))
        c = unpack(carray(consts, nc))
        if a[3] == 0.0:
            o = carray(out, N_OUT)
            o[0] = tick_fn(a[0], a[1], st, c, v)
            return 0
        return int64(1) if send_fn(a[0], a[1], st, c, v) else int64(0)

    return wrapper


@functools.cache
def loss_cfunc(fn: Callable, consts_type: type) -> Any:
    """Wrap ``fn(j, erase_u, p_phase, state: (S,), c: consts_type, draws: (K,)) -> bool``
    (True: erased). The kernel passes ``args = [j, erase_u, p_phase, S, K]`` and the
    ``(P, K)`` draws."""
    unpack, nc = unpacker(consts_type), _n_consts(consts_type)

    @cfunc(SIGNATURE)
    def wrapper(args, consts, draws, state, out):  # pragma: no cover - compiled
        a = carray(args, N_ARGS)
        j, k = int64(a[0]), int64(a[4])
        row = carray(draws, (j + 1) * k)[j * k :]
        erased = fn(j, a[1], a[2], carray(state, int64(a[3])), unpack(carray(consts, nc)), row)
        return int64(1) if erased else int64(0)

    return wrapper


@functools.cache
def leadership_cfunc(fn: Callable, consts_type: type) -> Any:
    """Wrap a dynamic leadership policy ``fn(t_s, leader, airtime_s: (N,), window_start_s,
    window_end_s, state: (S,), c: consts_type) -> leader``. The kernel passes ``args = [t_s,
    leader, window_start_s, window_end_s, N, S]``, the per-robot airtime so far in the
    ``draws`` slot, and reads the returned leader (0-based); ``state`` persists."""
    unpack, nc = unpacker(consts_type), _n_consts(consts_type)

    @cfunc(SIGNATURE)
    def wrapper(args, consts, draws, state, out):  # pragma: no cover - compiled
        a = carray(args, N_ARGS)
        air = carray(draws, int64(a[4]))
        st = carray(state, int64(a[5]))
        return int64(fn(a[0], int64(a[1]), air, a[2], a[3], st, unpack(carray(consts, nc))))

    return wrapper


def python_form(fn: Callable) -> Callable:
    """The plain-Python function behind an ``@njit`` function (itself if it is not one): what
    the reference loop calls, so that it checks the compiled path against plain code."""
    return getattr(fn, "py_func", fn)


@intrinsic
def call_part(typingctx, fn, a, b, c, d, e):
    """``((int64 (*)(double*, double*, double*, double*, double*)) fn)(a, b, c, d, e)``: a
    part's cfunc (:data:`SIGNATURE`) called by its address, every argument an integer
    address (``arr.ctypes.data``). Code that calls parts this way takes their addresses as
    plain int64 (cached on disk, cheap to pass at every call)."""
    sig = types.int64(fn, a, b, c, d, e)

    def codegen(context, builder, signature, args):
        dp = ir.DoubleType().as_pointer()
        fnty = ir.FunctionType(ir.IntType(64), [dp] * 5)
        f = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(f, [builder.inttoptr(v, dp) for v in args[1:]])

    return sig, codegen
