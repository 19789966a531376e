"""The exact coupling law as a compiled MuJoCo passive-force callback (``plant.coupling =
"callback"``, ``docs/model.md`` §6).

MuJoCo calls the global ``mjcb_passive(m, d)`` once per ``mj_forward``, i.e. once per
``mj_step``, after its own passive forces (here the drag, joint damping [A3]). The function
below, a ``numba.cfunc`` installed through ctypes (no GIL, no Python per step), adds to
``d->qfrc_passive``, from ``d->qpos`` and ``d->qvel`` alone (no Jacobian, no linearisation):

- on robot i: ``F_i = -K_p (x_i - x_att,i) - K_d (v_i - v_att,i) + (K_prop,total / N) u_i``;
- on the payload: the spring-damper reactions ``-F_spring,i`` at the attachment points (their
  force and their torque about the centre) and the yaw law ``-K_psi psi - K_d psi_dot``.

The propulsion command ``u`` of the current step is read from a per-step table, so a whole
episode runs as one ``mj_step(m, d, nstep)``. Every ``stride``-th step the callback also writes
the trace sample (the state before the step and the force during it) and it checks the
divergence guard (non-finite state, ``|x_i - x_i^des| > max_formation_error_m``).

What the callback reads is described by a float64 *context* array (:class:`Context`, owned by
the caller): parameters, the command table, the trace arrays and the guard's result. The
callback acts only on an ``MjData`` whose ``userdata`` is ``[MAGIC, address of a context]``
(:func:`attached`); for any other model or data it does nothing.

Thread safety: ``mjcb_passive`` is one process-wide pointer. :func:`installed` sets it while
at least one caller in the process needs it (reference-counted under a lock) and then restores
what was there before, so carrynet plants may simulate concurrently in several threads (each
with its own ``MjData`` and context). Another library's own ``mjcb_passive`` is replaced while
a carrynet plant simulates; a MuJoCo simulation of another model in another thread at that time
sees carrynet's callback, which does nothing for it.

The byte offsets of the ``mjData`` / ``mjModel`` fields the callback reads are found once per
process on a probe model (:func:`probe_layout`, checked against the arrays' addresses) and are
compiled into the thin cfunc as constants. That cfunc is generated as a small module whose
source holds the layout and cached on disk by numba under a key of that source, the MuJoCo,
numba and Python versions and this file (:mod:`carrynet.physics.callback_cache`): it compiles
once per layout and change of the code, not once per process; the force kernel it calls
(:func:`couple`) is cached by numba as well.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import threading
from collections.abc import Iterator
from typing import NamedTuple

import mujoco
import numpy as np
from mujoco.introspect import structs
from numba import carray, float64, int64, njit, types
from numba.extending import intrinsic

from carrynet.physics import callback_cache
from carrynet.physics.geometry import Geometry

#: ``userdata[0]`` of an ``MjData`` the callback acts on (an unlikely double).
MAGIC = 6.02214076e-277
#: ``nuserdata`` of a model built for the callback: ``[MAGIC, context address]``.
N_USERDATA = 2

# ---- context layout (float64 indices) ---------------------------------------------------------
C_N, C_KP, C_KD, C_KPSI, C_KDPSI, C_PROP, C_LIM2, C_DT = range(8)
C_STRIDE, C_ROWS, C_K0, C_COUNT, C_U = range(8, 13)  # trace stride/rows, command table
C_BAD_K, C_BAD_KIND, C_BAD_ROBOT, C_BAD_ERR = range(13, 17)  # guard: first bad state
C_LAST_K, C_LAST_WORST = 17, 18  # step of the last state seen, its farthest robot
C_OUT = 19  # 7 trace array addresses: pose, vel, robot pos, robot vel, force, pos/vel error
C_R = 26  # 2N body-frame attachment offsets
BAD_FORMATION, BAD_NONFINITE = 1, 2  # C_BAD_KIND


class Layout(NamedTuple):
    """Field positions in 8-byte words: ``m_nuserdata`` in ``mjModel``; ``time`` and the
    pointers ``qpos``, ``qvel``, ``qfrc_passive``, ``userdata`` in ``mjData``."""

    m_nuserdata: int
    d_time: int
    d_qpos: int
    d_qvel: int
    d_qfrc_passive: int
    d_userdata: int


def _first_word(address: int, match, limit: int = 1 << 17, chunk: int = 64) -> int:
    """Index of the first 8-byte word at ``address`` where ``match(words)`` is True:
    ``words`` is a chunk of ``chunk + 4`` int64 words and ``match`` gives the ``(chunk,)``
    mask of its first ``chunk`` positions (it may look 4 words ahead). Read forward in small
    chunks (never far past the match)."""
    for start in range(0, limit, chunk):
        words = np.frombuffer((ctypes.c_int64 * (chunk + 4)).from_address(address + 8 * start),
                              dtype=np.int64)  # fmt: skip
        hits = np.flatnonzero(match(words))
        if hits.size:
            return start + int(hits[0])
    raise RuntimeError("carrynet.physics.callback: MuJoCo struct layout not recognised")


def probe_layout() -> Layout:
    """Find the :class:`Layout` of this MuJoCo build on probe models, and check it."""
    xml = "<mujoco><size nuserdata='{}'/><worldbody><body><joint type='slide'/>"
    xml += "<geom size='0.1'/></body></worldbody></mujoco>"
    probes = [mujoco.MjModel.from_xml_string(xml.format(k)) for k in (7777, 8889)]
    nud = [_first_word(m._address, lambda w, k=k: w[:-4] == k) for m, k in
           zip(probes, (7777, 8889), strict=True)]  # fmt: skip
    if nud[0] != nud[1]:
        raise RuntimeError("carrynet.physics.callback: mjModel.nuserdata not found")
    d = mujoco.MjData(probes[0])
    qa, va = d.qpos.ctypes.data, d.qvel.ctypes.data
    # mjData: void* buffer; void* arena; mjtNum* qpos; mjtNum* qvel; ... (buffer == qpos)
    buffer = _first_word(d._address, lambda w: (w[:-4] == qa) & (w[2:-2] == qa) & (w[3:-1] == va))
    d.time = 12345.678901234567
    t_bits = int(np.float64(d.time).view(np.int64))
    d_time = _first_word(d._address, lambda w: w[:-4] == t_bits, limit=buffer)
    names = [f.name for f in structs.STRUCTS["mjData"].fields]
    pos = {n: buffer + names.index(n) - names.index("buffer") for n in
           ("qpos", "qvel", "qfrc_passive", "userdata")}  # fmt: skip
    words = np.frombuffer(
        (ctypes.c_int64 * (max(pos.values()) + 1)).from_address(d._address), dtype=np.int64
    )
    for name, i in pos.items():
        if words[i] != getattr(d, name).ctypes.data:
            raise RuntimeError(f"carrynet.physics.callback: mjData.{name} not found")
    return Layout(nud[0], d_time, pos["qpos"], pos["qvel"], pos["qfrc_passive"], pos["userdata"])


# ---- the compiled callback --------------------------------------------------------------------
@intrinsic
def f64_at(typingctx, address):
    """``(double*) address`` for an int64 address."""
    sig = types.CPointer(float64)(int64)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(float64)))

    return sig, codegen


@intrinsic
def i64_at(typingctx, address):
    """``(int64_t*) address`` for an int64 address."""
    sig = types.CPointer(int64)(int64)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(int64)))

    return sig, codegen


@intrinsic
def address(typingctx, ptr):
    """The int64 address of a ``void*``."""
    sig = int64(types.voidptr)

    def codegen(context, builder, signature, args):
        return builder.ptrtoint(args[0], context.get_value_type(int64))

    return sig, codegen


@njit(cache=True)
def _write_robot(ctx, row, i, values):
    """Trace row ``row`` of robot ``i``: ``values`` = (x, y, vx, vy, Fx, Fy, ex, ey, evx, evy)."""
    nr2 = 2 * int64(ctx[C_N])
    base = nr2 * row + 2 * i
    for a in range(5):
        out = carray(f64_at(int64(ctx[C_OUT + 2 + a])), (nr2 * (row + 1),))
        out[base] = values[2 * a]
        out[base + 1] = values[2 * a + 1]


@njit(cache=True)
def _write_payload(ctx, row, q, v):
    """Trace row ``row`` of the payload pose and velocity."""
    pose = carray(f64_at(int64(ctx[C_OUT])), (3 * (row + 1),))
    vel = carray(f64_at(int64(ctx[C_OUT + 1])), (3 * (row + 1),))
    for c in range(3):
        pose[3 * row + c] = q[c]
        vel[3 * row + c] = v[c]


@njit(cache=True)
def _guard(ctx, q, v, k, finite_sum, worst_e2, worst_i):
    """Record the first bad state (step ``k``) in the context: ``finite_sum`` is a sum in which
    every state component enters (non-finite iff the state is), ``worst_e2`` the largest
    ``|x_i - x_i^des|^2`` (of robot ``worst_i``)."""
    if ctx[C_BAD_K] >= 0.0:
        return
    if not np.isfinite(finite_sum):
        robot = 0
        for i in range(int64(ctx[C_N]) - 1, -1, -1):
            if not np.isfinite(q[3 + 2 * i] + q[4 + 2 * i] + v[3 + 2 * i] + v[4 + 2 * i]):
                robot = i
        ctx[C_BAD_K], ctx[C_BAD_KIND], ctx[C_BAD_ROBOT] = k, BAD_NONFINITE, robot
    elif not (worst_e2 <= ctx[C_LIM2]):
        ctx[C_BAD_K], ctx[C_BAD_KIND], ctx[C_BAD_ROBOT] = k, BAD_FORMATION, worst_i
        ctx[C_BAD_ERR] = np.sqrt(worst_e2)


@njit(cache=True)
def couple(ctx, q, v, f, time_s):
    """Add the coupling forces of the state ``(q, v)`` at ``time_s`` to ``f`` (all (3 + 2N,)),
    write the trace sample when due and check the guard."""
    nr, kp, kd, prop = int64(ctx[C_N]), ctx[C_KP], ctx[C_KD], ctx[C_PROP]
    k = int64(np.rint(time_s / ctx[C_DT]))
    ctx[C_LAST_K] = k
    j = k - int64(ctx[C_K0])
    active = 0 <= j < int64(ctx[C_COUNT])  # the command table covers this step
    stride = int64(ctx[C_STRIDE])
    record = active and k % stride == 0 and k // stride < int64(ctx[C_ROWS])
    u = carray(f64_at(int64(ctx[C_U])), (2 * nr * max(j + 1, 1),))
    px, py, psi, vx, vy, w = q[0], q[1], q[2], v[0], v[1], v[2]
    c, s = np.cos(psi), np.sin(psi)
    fbx, fby, tau = 0.0, 0.0, -ctx[C_KPSI] * psi - ctx[C_KDPSI] * w
    check, worst_e2, worst_i = psi + w, -1.0, 0
    for i in range(nr):
        rbx, rby = ctx[C_R + 2 * i], ctx[C_R + 2 * i + 1]
        rx, ry = c * rbx - s * rby, s * rbx + c * rby  # R(psi) r_i^b
        xi, yi, vxi, vyi = q[3 + 2 * i], q[4 + 2 * i], v[3 + 2 * i], v[4 + 2 * i]
        ex, ey = xi - (px + rx), yi - (py + ry)
        evx, evy = vxi - (vx - w * ry), vyi - (vy + w * rx)
        sx, sy = -kp * ex - kd * evx, -kp * ey - kd * evy  # F_spring,i
        fx, fy = sx, sy
        if active:
            fx += prop * u[2 * nr * j + 2 * i]
            fy += prop * u[2 * nr * j + 2 * i + 1]
        f[3 + 2 * i] += fx
        f[4 + 2 * i] += fy
        fbx -= sx
        fby -= sy
        tau += rx * (-sy) - ry * (-sx)
        e2 = ex * ex + ey * ey
        check += e2 + evx + evy
        if e2 > worst_e2:
            worst_e2, worst_i = e2, i
        if record:
            _write_robot(ctx, k // stride, i, (xi, yi, vxi, vyi, fx, fy, ex, ey, evx, evy))
    f[0] += fbx
    f[1] += fby
    f[2] += tau
    ctx[C_LAST_WORST] = worst_i
    if record:
        _write_payload(ctx, k // stride, q, v)
    _guard(ctx, q, v, k, check, worst_e2, worst_i)


def source(lay: Layout) -> str:
    """The module text of the ``void mjcb_passive(const mjModel*, mjData*)`` cfunc for the
    layout ``lay`` (:func:`carrynet.physics.callback_cache.source`)."""
    return callback_cache.source(lay, MAGIC, N_USERDATA, C_N, C_R)


def names() -> dict[str, object]:
    """The free globals of :func:`source`'s module."""
    return {"couple": couple, "f64_at": f64_at, "i64_at": i64_at, "address": address,
            "carray": carray, "int64": int64}  # fmt: skip


def compile_fresh(lay: Layout):
    """The callback cfunc for the layout ``lay`` compiled in this process (the reference
    for the cached one)."""
    return callback_cache.compile_fresh(source(lay), names())


@functools.cache
def layout() -> Layout:
    """This process's :class:`Layout` (probed once)."""
    return probe_layout()


@functools.cache
def passive():
    """The compiled callback, loaded on first use from the disk cache (compiled there once
    per layout and change of its code, :mod:`carrynet.physics.callback_cache`) and kept for
    the process: MuJoCo holds only its address, so a reference must live as long as it may
    be called."""
    return callback_cache.compiled(source(layout()), names())


# ---- installing -------------------------------------------------------------------------------
class _Slot:
    """The process-wide ``mjcb_passive`` slot, shared by reference count (not a cache)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._users = 0
        self._previous: object = None

    @contextlib.contextmanager
    def installed(self) -> Iterator[None]:
        with self._lock:
            if self._users == 0:
                self._previous = mujoco.get_mjcb_passive()
                mujoco.set_mjcb_passive(passive().ctypes)
            self._users += 1
        try:
            yield
        finally:
            with self._lock:
                self._users -= 1
                if self._users == 0:
                    mujoco.set_mjcb_passive(self._previous)
                    self._previous = None


_SLOT = _Slot()


def installed() -> contextlib.AbstractContextManager[None]:
    """Context: carrynet's callback is ``mjcb_passive`` (restored afterwards; thread-safe)."""
    return _SLOT.installed()


class Context:
    """The float64 context one run's callback reads and writes (``(26 + 2N,)``).

    geo: team geometry; limit_m: the guard's ``max_formation_error_m``; dt_s: timestep;
    stride, rows: trace stride (steps) and number of trace rows.
    """

    def __init__(self, geo: Geometry, limit_m: float, dt_s: float, stride: int = 1,
                 rows: int = 0) -> None:  # fmt: skip
        a = np.zeros(C_R + 2 * geo.n_robots)
        a[[C_N, C_KP, C_KD, C_KPSI, C_KDPSI, C_PROP, C_LIM2, C_DT, C_STRIDE, C_ROWS]] = (
            geo.n_robots, geo.kp_n_per_m, geo.kd_n_s_per_m, geo.kpsi_n_m_per_rad,
            geo.kd_n_s_per_m, geo.prop_per_robot_n, limit_m * limit_m, dt_s, stride, rows,
        )  # fmt: skip
        a[C_R:] = geo.attach_b_m.ravel()
        a[C_BAD_K] = -1.0
        self.array = a
        self._keep: list[np.ndarray] = []  # arrays whose addresses the context holds
        self.set_commands(None, 0)

    def bind_trace(self, arrays: list[np.ndarray]) -> None:
        """The 7 trace arrays the callback fills, C-contiguous float64: payload pose and
        velocity (rows, 3), robot position, velocity, force, position and velocity error
        (rows, N, 2)."""
        rows, nr = int(self.array[C_ROWS]), int(self.array[C_N])
        shapes = [(rows, 3)] * 2 + [(rows, nr, 2)] * 5
        if [a.shape for a in arrays] != shapes or not all(_is_f64_c(a) for a in arrays):
            raise ValueError(f"Context.bind_trace: need C-contiguous float64 arrays {shapes}")
        for a, arr in enumerate(arrays):
            self.array[C_OUT + a] = float(arr.ctypes.data)
        self._keep = list(arrays)

    def set_commands(self, u: np.ndarray | None, k0: int) -> None:
        """Command table ``u`` (k, N, 2) C-contiguous float64 (unit directions) for steps
        ``k0 .. k0+k-1``; ``None``: no propulsion."""
        nr = int(self.array[C_N])
        if u is not None and (u.ndim != 3 or u.shape[1:] != (nr, 2) or not _is_f64_c(u)):
            raise ValueError(f"Context.set_commands: need a C-contiguous float64 (k, {nr}, 2)")
        self._u = np.zeros(2) if u is None else u
        self.array[C_U] = float(self._u.ctypes.data)
        self.array[C_K0] = k0
        self.array[C_COUNT] = 0 if u is None else u.shape[0]

    def violation(self) -> tuple[int, int, int, float] | None:
        """``(step, kind, robot, error_m)`` of the first bad state seen, or None."""
        a = self.array
        if a[C_BAD_K] < 0:
            return None
        return int(a[C_BAD_K]), int(a[C_BAD_KIND]), int(a[C_BAD_ROBOT]), float(a[C_BAD_ERR])

    def last_seen(self) -> tuple[int, int]:
        """``(step, robot)``: the last state the callback saw and its robot farthest from
        its grasp."""
        return int(self.array[C_LAST_K]), int(self.array[C_LAST_WORST])


def _is_f64_c(a: np.ndarray) -> bool:
    return a.dtype == np.float64 and a.flags.c_contiguous


@contextlib.contextmanager
def attached(data: mujoco.MjData, ctx: Context) -> Iterator[None]:
    """Context: the callback acts on ``data`` with ``ctx`` (installed, userdata set), then
    ``data`` is detached again. ``data``'s model must have ``nuserdata = N_USERDATA``."""
    with installed():
        data.userdata[:] = (MAGIC, float(ctx.array.ctypes.data))
        try:
            yield
        finally:
            data.userdata[:] = 0.0
