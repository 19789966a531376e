"""MuJoCo's C functions for compiled callers: ``mj_step`` and ``mj_forward`` by address, and an
intrinsic that calls such a ``void f(const mjModel*, mjData*)`` from ``@njit`` code.

A compiled loop (:mod:`carrynet.closedloop`) that alternates the network and the plant calls
MuJoCo here without returning to Python: the addresses of the functions, of the ``mjModel``
and of the ``mjData`` cross as int64, so the compiled code is cached on disk like the rest
(an address changes from process to process; it is an argument, never a constant).

The functions come from the ``libmujoco`` shared library that the ``mujoco`` bindings loaded
(opened again by path, which gives the same copy: :func:`functions` checks it on the
process-wide ``mjcb_passive``, which must be the one the bindings set).
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os
from typing import NamedTuple

import mujoco
from llvmlite import ir
from numba import int64, types
from numba.extending import intrinsic

from carrynet.physics import callback


class Functions(NamedTuple):
    """Addresses of ``mj_step`` and ``mj_forward`` (int)."""

    mj_step: int
    mj_forward: int


@functools.cache
def functions() -> Functions:
    """The addresses, found once per process (RuntimeError if the library is not the
    bindings' own copy)."""
    paths = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))
    if not paths:
        raise RuntimeError("carrynet.physics.native: libmujoco not found beside mujoco")
    lib = ctypes.CDLL(paths[-1])
    with callback.installed():  # the bindings set mjcb_passive: our copy must see it
        seen = ctypes.c_void_p.in_dll(lib, "mjcb_passive").value
        if seen != callback.passive().address:
            raise RuntimeError("carrynet.physics.native: libmujoco is not the bindings' copy")
    addr = [ctypes.cast(getattr(lib, name), ctypes.c_void_p).value for name in Functions._fields]
    return Functions(*addr)


@intrinsic
def call_model_data(typingctx, fn, model, data):
    """``((void (*)(void*, void*)) fn)(model, data)`` for int64 addresses ``fn``, ``model``,
    ``data`` (``mj_step(m, d)``, ``mj_forward(m, d)``)."""
    sig = types.void(int64, int64, int64)

    def codegen(context, builder, signature, args):
        i8p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i8p])
        ptr = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(ptr, [builder.inttoptr(args[1], i8p), builder.inttoptr(args[2], i8p)])
        return context.get_dummy_value()

    return sig, codegen
