"""The closed loop compiled: network windows and plant windows alternate inside one ``@njit``
call, with no Python per window.

It runs the windows of :class:`carrynet.cosim.loop.ClosedLoop` (the plain closed loop, kept as
the reference) in the same order with the same arithmetic, so both give the same packet log and
the same trace (``tests/test_closedloop.py``). For each window ``[k0, k1)`` of one trace
sample (``sim.trace_dt_s``):

1. the plant view at ``k0 dt`` (:mod:`carrynet.net.view`: the state in ``MjData``, each robot's
   formation error, and the command ages advanced from the step before);
2. the network (:mod:`carrynet.net.stepped`) to ``k1 dt``, its ticks seeing that view;
3. each robot's command and its age at every step of the window, from the packets generated
   from ``k0 dt - D_max`` on and the newest one available to it before (as
   :func:`carrynet.cosim.robot_commands`);
4. ``mj_step`` once per step under the compiled coupling callback
   (:mod:`carrynet.physics.callback`), called by address (:mod:`carrynet.physics.native`),
   and the callback's check of the final state (what the plain loop's ``mj_forward`` after
   the window runs of it; the rest of that call changes no state).

It needs every network part in compiled form (:func:`carrynet.net.stepped_run.has_compiled_form`)
and ``plant.coupling = "callback"``; anything else runs in the plain closed loop.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import carray, njit

from carrynet import mission
from carrynet.config import RunConfig
from carrynet.metrics import force_imbalance, lyapunov
from carrynet.net import stepped, stepped_run
from carrynet.net.command import epoch_nb, set_command_nb
from carrynet.net.episode import Episode
from carrynet.net.mac.tdma import to_ns
from carrynet.net.packets import DELIVERED, DROPPED, PacketLog
from carrynet.net.view import PlantView, view_size
from carrynet.physics import callback, native
from carrynet.physics.callback import C_BAD_K, C_COUNT, C_K0, couple, f64_at
from carrynet.physics.plant import Plant
from carrynet.physics.trace import PlantDiverged, PlantTrace
from carrynet.windows import Windows


class WindowParams(NamedTuple):
    """The windows' fixed numbers: steps, trace stride, timestep (s), ``D_max`` (ns), the
    mission's segment (s) and count, the length of one leaders entry (s) and whether a dynamic
    policy fills them; the word of ``mjData.time``."""

    n_steps: int
    stride: int
    dt: float
    d_max_ns: int
    segment_s: float
    n_segments: int
    t_rot_s: float
    lead_dynamic: int
    d_time_word: int


def supported(ep: Episode, plant: Plant) -> bool:
    """True when the episode can run in the compiled closed loop."""
    return plant.coupling == "callback" and stepped_run.has_compiled_form(ep)


@njit(cache=True)
def _fill_view(view, t_s, qpos, qvel, age0, rx, ry):
    """The view array at ``t_s`` (layout of :mod:`carrynet.net.view`), with the arithmetic of
    :func:`carrynet.physics.plant.formation_error_m`."""
    n = rx.shape[0]
    view[0] = t_s
    for c in range(3):
        view[1 + c] = qpos[c]
        view[4 + c] = qvel[c]
    for k in range(2 * n):
        view[7 + k] = qpos[3 + k]
        view[7 + 2 * n + k] = qvel[3 + k]
    psi = qpos[2]
    c, s = np.cos(psi), np.sin(psi)
    for i in range(n):
        dx = qpos[3 + 2 * i] - qpos[0] - c * rx[i] + s * ry[i]
        dy = qpos[4 + 2 * i] - qpos[1] - s * rx[i] - c * ry[i]
        view[7 + 4 * n + i] = np.sqrt(dx * dx + dy * dy)
        view[7 + 5 * n + i] = age0[i]


@njit(cache=True)
def _fill_commands(k0, k1, first, wp, a, directions, newest, u, ages):
    """Each robot's command ``u (k1-k0, N, 2)`` and its age ``ages[k0:k1]`` from the packets
    ``first..`` and the newest generation time available before (``newest (N,)``, updated to
    the window's last step): the arithmetic of :func:`carrynet.cosim.commands.robot_commands`."""
    n_pk, n_epochs = a.ist[stepped.N_PK], a.leaders.shape[0]
    lead_now, last_e = a.ist[stepped.LEAD_NOW], a.ist[stepped.LAST_E]
    for i in range(newest.shape[0]):
        gen = newest[i]
        for k in range(k0, k1):
            t = k * wp.dt
            gen = newest[i]
            for p in range(first, n_pk):
                st, g = a.status[p], a.gen_ns[p] * 1e-9
                if st == DELIVERED and g + a.delay_s[p] <= t and g > gen:
                    gen = g
                if a.sender[p] == i and st != DROPPED and g <= t and g > gen:
                    gen = g
            e = epoch_nb(t, wp.t_rot_s, n_epochs)
            lead = a.leaders[e] if (not wp.lead_dynamic or e <= last_e) else lead_now
            u[k - k0, i, 0] = 0.0  # no command while the robot holds no packet
            u[k - k0, i, 1] = 0.0
            ages[k, i] = set_command_nb(u, k - k0, i, t, lead, gen, wp.segment_s, wp.n_segments,
                                        directions)  # fmt: skip
        newest[i] = gen


#: :func:`run_windows`' answers: done; a network error; a window whose plant failed; paused
#: just before a tick (its time in ``cursor[3]``); no tick left before the horizon.
DONE, NET_ERROR, PLANT_FAILED, AT_TICK, NO_TICK = range(5)


@njit(cache=True)
def _open(cursor, wp, ages, view, qpos, qvel, rx, ry):
    """Open the window at ``cursor[0]`` (if none is open): the view of its start."""
    if cursor[2] == 1:
        return
    k0, nr, dt = cursor[0], rx.shape[0], wp.dt
    age0 = np.empty(nr)
    for i in range(nr):
        age0[i] = ages[k0 - 1, i] + dt if k0 > 0 else np.inf
    _fill_view(view, k0 * dt, qpos, qvel, age0, rx, ry)
    cursor[2] = 1


@njit(cache=True)
def run_windows(t_stop_ns, at_tick, tick_ns, wp, kp, a, cursor, ages, newest, u, view, ctx,
                qpos, qvel, rx, ry, directions, hw):  # fmt: skip
    """Run the windows that end at or before ``t_stop_ns``; with ``at_tick``, stop instead
    just before the network's next tick inside the open window (:data:`AT_TICK`), or at once
    when no tick is left before the horizon (:data:`NO_TICK`). ``tick_ns >= 0``: first run
    that tick (where the previous call stopped, :meth:`CompiledClosedLoop.pass_tick`).
    ``cursor = [first step of the open or next window, first packet of the tail, 1 if that
    window is open, tick]``;
    ``hw = [mjModel, mjData, mj_step]`` addresses. A window whose plant fails its
    guard or clock stays the current one, closed (:data:`PLANT_FAILED`; the caller raises)."""
    n, stride, dt = wp.n_steps, wp.stride, wp.dt
    m_addr, d_addr, step = hw[0], hw[1], hw[2]
    clock = carray(f64_at(d_addr), (wp.d_time_word + 1,))
    scratch = np.zeros(qpos.shape[0])
    if tick_ns >= 0:  # first the tick the last call stopped before (in the open window)
        stepped.advance(tick_ns + 1, kp, a, view)
        if a.ist[stepped.ERR] != 0:
            return NET_ERROR
    while cursor[0] < n:
        k0 = cursor[0]
        k1 = min(n, k0 + stride)
        end_ns = stepped.to_ns_nb(k1 * dt)
        if at_tick:
            t = a.ist[stepped.NEXT_TICK]
            if kp.tick_ns <= 0 or t >= kp.horizon_ns:
                return NO_TICK
            if t < end_ns:
                _open(cursor, wp, ages, view, qpos, qvel, rx, ry)
                cursor[3] = stepped.advance_to_tick(kp, a, view)
                return NET_ERROR if a.ist[stepped.ERR] != 0 else AT_TICK
        if end_ns > t_stop_ns:
            return DONE
        _open(cursor, wp, ages, view, qpos, qvel, rx, ry)
        stepped.advance(end_ns, kp, a, view)
        if a.ist[stepped.ERR] != 0:
            return NET_ERROR
        t0_ns = stepped.to_ns_nb(k0 * dt)
        cursor[1] = stepped.first_generated_from(t0_ns - wp.d_max_ns - 1, cursor[1], a)
        _fill_commands(k0, k1, cursor[1], wp, a, directions, newest, u, ages)
        cursor[2] = 0
        ctx[C_K0] = k0
        ctx[C_COUNT] = k1 - k0
        for _ in range(k1 - k0):
            native.call_model_data(step, m_addr, d_addr)
        ctx[C_COUNT] = 0
        # the guard sees the final state too: what the callback does in the plain loop's
        # mj_forward here (the trace row of k1 without propulsion, rewritten by the next
        # step; the guard), without the rest of mj_forward, which changes no state
        scratch[:] = 0.0
        couple(ctx, qpos, qvel, scratch, clock[wp.d_time_word])
        if ctx[C_BAD_K] >= 0.0:
            return PLANT_FAILED
        if abs(clock[wp.d_time_word] - k1 * dt) > 1e-6 * dt + 1e-9 * k1 * dt:
            return PLANT_FAILED
        cursor[0] = k1
    return DONE


class CompiledClosedLoop(Windows):
    """One closed-loop episode in compiled code, resumable as the plain
    :class:`carrynet.cosim.ClosedLoop` (same methods, same results): :meth:`until_tick` runs
    windows until the network stands just before its next tick, :meth:`pass_tick` runs the
    tick, :meth:`until` the windows that end by a time, :meth:`finish` the rest.

    ``samples``: ``(time_s, J_imb N^2, V)`` of the trace sample at the start of every window
    run (from the trace the callback wrote); ``diverged``: the ``PlantDiverged`` a window
    raised, if one did."""

    def __init__(self, cfg: RunConfig, plant: Plant, ep: Episode) -> None:
        self.cfg, self.plant = cfg, plant
        self.net = stepped_run.SteppedLoop(ep)
        self.run = plant.start(cfg.sim.trace_dt_s)
        nr, geo = cfg.n_robots, plant.geometry
        self.n_steps, self.stride, self.dt = plant.n_steps, self.run.stride, plant.timestep_s
        self.wp = WindowParams(
            n_steps=plant.n_steps, stride=self.run.stride, dt=self.dt,
            d_max_ns=to_ns(cfg.channel.d_max_s), segment_s=cfg.mission.segment_s,
            n_segments=cfg.mission.n_segments, t_rot_s=ep.epoch_s,
            lead_dynamic=int(ep.leadership is not None), d_time_word=callback.layout().d_time,
        )  # fmt: skip
        self.ages = np.zeros((plant.n_steps, nr))
        self.newest = np.full(nr, -np.inf)
        self.cursor = np.zeros(4, np.int64)
        self.u = np.zeros((self.run.stride, nr, 2))
        self.view_array = np.zeros(view_size(nr))
        self.rx = np.ascontiguousarray(geo.attach_b_m[:, 0])
        self.ry = np.ascontiguousarray(geo.attach_b_m[:, 1])
        self._fns = native.functions()
        self._samples: list[tuple[float, float, float]] = []
        self.diverged: PlantDiverged | None = None
        self._pending_tick = -1

    # ---- state --------------------------------------------------------------------------------
    @property
    def loop(self) -> stepped_run.SteppedLoop:
        """The network (the plain closed loop's ``loop``)."""
        return self.net

    @property
    def k0(self) -> int:
        """First physics step of the open (or next) window."""
        return int(self.cursor[0])

    @property
    def view(self) -> PlantView | None:
        """The plant at the start of the open window (None between windows)."""
        return self._as_view() if self.cursor[2] == 1 else None

    def open_view(self) -> PlantView:
        """Open the next window (if none is open) and return the plant at its start."""
        _open(self.cursor, self.wp, self.ages, self.view_array, self.run.qpos, self.run.qvel,
              self.rx, self.ry)  # fmt: skip
        return self._as_view()

    def _as_view(self) -> PlantView:
        v, nr = self.view_array, self.cfg.n_robots
        return PlantView(
            time_s=float(v[0]), payload_pose=v[1:4].copy(), payload_vel=v[4:7].copy(),
            robot_pos_m=v[7 : 7 + 2 * nr].reshape(nr, 2).copy(),
            robot_vel_m_s=v[7 + 2 * nr : 7 + 4 * nr].reshape(nr, 2).copy(),
            formation_error_m=v[7 + 4 * nr : 7 + 5 * nr].copy(),
            command_age_s=v[7 + 5 * nr : 7 + 6 * nr].copy(),
        )  # fmt: skip

    @property
    def samples(self) -> list[tuple[float, float, float]]:
        """``(time_s, J_imb, V)`` of every window run so far: the values of the plain loop's
        ``_sample`` (the trace row at the window's start is its state and commands; the
        metrics over several rows give each row's value, bit for bit)."""
        n_run = -(-(self.k0 + (1 if self._failed else 0)) // self.run.stride)
        tr, stride = self.run.trace_arrays, self.run.stride
        j0, j1 = len(self._samples), min(n_run, tr[0].shape[0])
        if j1 > j0:
            imb = force_imbalance(tr[4][j0:j1]).tolist()
            v = lyapunov(tr[5][j0:j1], tr[6][j0:j1]).tolist()
            t = (np.arange(j0, j1) * stride).tolist()
            self._samples.extend((k * self.dt, a, b) for k, a, b in zip(t, imb, v, strict=True))
        return self._samples

    _failed = False

    # ---- running ------------------------------------------------------------------------------
    def _run(self, t_stop_ns: int, at_tick: bool) -> int:
        code = [DONE]
        tick_ns, self._pending_tick = self._pending_tick, -1

        def drive(ctx: callback.Context, data) -> int:
            ctx.set_commands(self.u, 0)
            hw = np.array([self.plant.model._address, data._address, self._fns.mj_step],
                          dtype=np.int64)  # fmt: skip
            net = self.net
            code[0] = run_windows(
                t_stop_ns, at_tick, tick_ns, self.wp, net.kp, net.a, self.cursor, self.ages,
                self.newest, self.u, self.view_array, ctx.array, data.qpos, data.qvel,
                self.rx, self.ry, mission.DIRECTIONS, hw,
            )  # fmt: skip
            return self._k_end(code[0])

        try:
            self.run.drive(drive)  # raises PlantDiverged as the plain loop's window would
        except PlantDiverged as exc:
            self.diverged = exc
            raise
        if code[0] == NET_ERROR:
            self.net.check()
        return code[0]

    def _k_end(self, code: int) -> int:
        """The steps done after :func:`run_windows` answered ``code`` (a failed window counts
        whole, as the plain loop's ``mj_step`` of it)."""
        if code == PLANT_FAILED:
            self._failed = True
            return min(self.plant.n_steps, self.k0 + self.run.stride)
        return self.k0

    # ---- a batched caller (carrynet.gym.plant_batched) -----------------------------------------
    def attach(self) -> tuple:
        """Let a caller run :func:`run_windows` on this loop itself, from compiled code in any
        thread: the callback attached to this run's ``MjData`` (and installed) until
        :meth:`settle` or :meth:`detach`; returns the arguments of ``run_windows`` after
        ``tick_ns``: ``(wp, kp, a, cursor, ages, newest, u, view, ctx, qpos, qvel, rx, ry,
        directions, hw)``. Between :meth:`attach` and :meth:`settle` the run's
        ``steps_done`` is not kept (the caller settles before anything reads it)."""
        if self._attached is None:
            run = self.run
            ctx, data = run.context, run.data
            ctx.set_commands(self.u, 0)
            self._attached = callback.attached(data, ctx)
            self._attached.__enter__()
        data, net = self.run.data, self.net
        hw = np.array([self.plant.model._address, data._address, self._fns.mj_step],
                      dtype=np.int64)  # fmt: skip
        return (self.wp, net.kp, net.a, self.cursor, self.ages, self.newest, self.u,
                self.view_array, self.run.context.array, data.qpos, data.qvel, self.rx,
                self.ry, mission.DIRECTIONS, hw)  # fmt: skip

    def detach(self) -> None:
        """End :meth:`attach` (idempotent)."""
        if self._attached is not None:
            attached, self._attached = self._attached, None
            try:
                attached.__exit__(None, None, None)
            finally:
                self.run.context.set_commands(None, 0)

    def settle(self, code: int, warnings: list[str] | tuple[str, ...] = ()) -> None:
        """After the caller's :func:`run_windows` answered ``code`` (anything but
        :data:`AT_TICK`, which needs nothing): detach, then what :meth:`until_tick` does
        after its own call (the steps done, ``PlantDiverged`` for a failed window, a network
        part's ``SimulationError``)."""
        self.detach()
        try:
            self.run.settle(self._k_end(code), warnings)
        except PlantDiverged as exc:
            self.diverged = exc
            raise
        if code == NET_ERROR:
            self.net.check()

    _attached = None

    def until_tick(self) -> int | None:
        """Run windows until the network stands just before its next tick, inside the window
        that holds it; the tick's time (ns), or None when none is left before the horizon."""
        if self.done and self._pending_tick < 0:
            return None
        code = self._run(2**62, True)
        return int(self.cursor[3]) if code == AT_TICK else None

    def pass_tick(self, t_ns: int) -> None:
        """Run the tick at ``t_ns`` (returned by :meth:`until_tick`) within its window: on
        the next call that runs (:meth:`until_tick`, :meth:`until`, :meth:`finish`), first
        thing, so that one compiled call does both; read the network's state after that."""
        self._pending_tick = int(t_ns)

    def until(self, t_ns: int) -> None:
        """Run every window that ends at or before ``t_ns``."""
        if not self.done or self._pending_tick >= 0:
            self._run(t_ns, False)

    def finish(self) -> tuple[PacketLog, PlantTrace, np.ndarray]:
        """Run the rest: ``(packet log, trace, command ages (n_steps, N))``."""
        self.until(2**62)
        n, dt = self.plant.n_steps, self.dt
        _fill_view(self.view_array, n * dt, self.run.qpos, self.run.qvel, self.ages[-1] + dt,
                   self.rx, self.ry)  # fmt: skip
        net = self.net
        stepped.finish(net.kp, net.a, self.view_array)
        net.check()
        return net.log(), self.run.finish(), self.ages
