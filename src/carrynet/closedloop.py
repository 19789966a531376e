"""The closed loop compiled: network windows and plant windows alternate inside one ``@njit``
call, with no Python per window.

It runs the windows of :func:`carrynet.cosim._closed_loop` (the plain closed loop, kept as the
reference) in the same order with the same arithmetic, so both give the same packet log and
the same trace (``tests/test_closedloop.py``). For each window ``[k0, k1)`` of one trace
sample (``sim.trace_dt_s``):

1. the plant view at ``k0 dt`` (:mod:`carrynet.net.view`: the state in ``MjData``, each robot's
   formation error, and the command ages advanced from the step before);
2. the network (:mod:`carrynet.net.stepped`) to ``k1 dt``, its ticks seeing that view;
3. each robot's command and its age at every step of the window, from the packets generated
   from ``k0 dt - D_max`` on and the newest one available to it before (as
   :func:`carrynet.cosim.robot_commands`);
4. ``mj_step`` once per step and ``mj_forward`` (the guard sees the final state) under the
   compiled coupling callback (:mod:`carrynet.physics.callback`), called by address
   (:mod:`carrynet.physics.native`).

It needs every network part in compiled form (:func:`carrynet.net.stepped.has_compiled_form`)
and ``plant.coupling = "callback"``; anything else runs in the plain closed loop.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import carray, njit

from carrynet import mission
from carrynet.config import RunConfig
from carrynet.net import stepped
from carrynet.net.episode import Episode
from carrynet.net.mac.tdma import to_ns
from carrynet.net.packets import DELIVERED, DROPPED, PacketLog
from carrynet.net.view import view_size
from carrynet.physics import callback, native
from carrynet.physics.callback import C_BAD_K, C_COUNT, C_K0, _f64_at
from carrynet.physics.episode import PlantTrace
from carrynet.physics.plant import Plant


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
    return plant.coupling == "callback" and stepped.has_compiled_form(ep)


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
    the window's last step): the arithmetic of :func:`carrynet.cosim._fill_commands`."""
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
            e = min(max(int(np.floor(t / wp.t_rot_s + 1e-12)), 0), n_epochs - 1)
            lead = a.leaders[e] if (not wp.lead_dynamic or e <= last_e) else lead_now
            src = t if lead == i else gen
            if lead == i or np.isfinite(gen):
                seg = min(max(int(np.floor(src / wp.segment_s)), 0), wp.n_segments - 1)
                u[k - k0, i, 0] = directions[seg % 4, 0]
                u[k - k0, i, 1] = directions[seg % 4, 1]
            else:
                u[k - k0, i, 0] = 0.0
                u[k - k0, i, 1] = 0.0
            ages[k, i] = 0.0 if lead == i else t - gen
        newest[i] = gen


@njit(cache=True)
def run_windows(k_stop, wp, kp, a, mac_fn, loss_fn, samp_fn, lead_fn, cursor, ages, newest,
                u, view, ctx, qpos, qvel, rx, ry, directions, hw):  # fmt: skip
    """Run the windows from ``cursor[0]`` (first step of the next window; ``cursor[1]``: the
    first packet of the tail) until ``k_stop``. ``hw = [mjModel, mjData, mj_step,
    mj_forward]`` addresses. Returns 0 when done, 1 on a network error (``a.ist[ERR]``), 2
    after a window whose plant failed its guard or clock (the caller raises)."""
    n, stride, dt = wp.n_steps, wp.stride, wp.dt
    m_addr, d_addr, step, fwd = hw[0], hw[1], hw[2], hw[3]
    clock = carray(_f64_at(d_addr), (wp.d_time_word + 1,))
    nr = newest.shape[0]
    age0 = np.empty(nr)
    while cursor[0] < k_stop:
        k0 = cursor[0]
        k1 = min(n, k0 + stride)
        for i in range(nr):
            age0[i] = ages[k0 - 1, i] + dt if k0 > 0 else np.inf
        _fill_view(view, k0 * dt, qpos, qvel, age0, rx, ry)
        stepped.advance(stepped._to_ns(k1 * dt), kp, a, view, mac_fn, loss_fn, samp_fn,
                        lead_fn)  # fmt: skip
        if a.ist[stepped.ERR] != 0:
            return 1
        t0_ns = stepped._to_ns(k0 * dt)
        cursor[1] = stepped.first_generated_from(t0_ns - wp.d_max_ns - 1, cursor[1], a)
        _fill_commands(k0, k1, cursor[1], wp, a, directions, newest, u, ages)
        ctx[C_K0] = k0
        ctx[C_COUNT] = k1 - k0
        for _ in range(k1 - k0):
            native.call_model_data(step, m_addr, d_addr)
        native.call_model_data(fwd, m_addr, d_addr)  # the guard sees the final state too
        ctx[C_COUNT] = 0
        cursor[0] = k1
        if ctx[C_BAD_K] >= 0.0:
            return 2
        if abs(clock[wp.d_time_word] - k1 * dt) > 1e-6 * dt + 1e-9 * k1 * dt:
            return 2
    return 0


class CompiledClosedLoop:
    """One closed-loop episode in compiled code, resumable at window boundaries:
    :meth:`until` runs the windows that end at or before a step, :meth:`finish` the rest and
    the network to the horizon."""

    def __init__(self, cfg: RunConfig, plant: Plant, ep: Episode) -> None:
        self.cfg, self.plant = cfg, plant
        self.net = stepped.SteppedLoop(ep)
        self.run = plant.start(cfg.sim.trace_dt_s)
        nr, geo = cfg.n_robots, plant.geometry
        self.wp = WindowParams(
            n_steps=plant.n_steps, stride=self.run.stride, dt=plant.timestep_s,
            d_max_ns=to_ns(cfg.channel.d_max_s), segment_s=cfg.mission.segment_s,
            n_segments=cfg.mission.n_segments, t_rot_s=ep.epoch_s,
            lead_dynamic=int(ep.leadership is not None), d_time_word=callback.layout().d_time,
        )  # fmt: skip
        self.ages = np.zeros((plant.n_steps, nr))
        self.newest = np.full(nr, -np.inf)
        self.cursor = np.zeros(2, np.int64)
        self.u = np.zeros((self.run.stride, nr, 2))
        self.view = np.zeros(view_size(nr))
        self.rx = np.ascontiguousarray(geo.attach_b_m[:, 0])
        self.ry = np.ascontiguousarray(geo.attach_b_m[:, 1])
        self._fns = native.functions()

    @property
    def k0(self) -> int:
        """First physics step of the next window."""
        return int(self.cursor[0])

    def until(self, k_stop: int) -> None:
        """Run the windows that start before step ``k_stop`` (raises ``PlantDiverged`` after
        a window whose plant failed, ``SimulationError`` when a part broke its contract)."""
        k_stop = min(k_stop, self.plant.n_steps)
        if self.k0 >= k_stop:
            return
        code = [0]

        def drive(ctx: callback.Context, data) -> int:
            ctx.set_commands(self.u, 0)
            hw = np.array([self.plant.model._address, data._address, self._fns.mj_step,
                           self._fns.mj_forward], dtype=np.int64)  # fmt: skip
            net = self.net
            code[0] = run_windows(
                k_stop, self.wp, net.kp, net.a, *net.fns, self.cursor, self.ages, self.newest,
                self.u, self.view, ctx.array, data.qpos, data.qvel, self.rx, self.ry,
                mission.DIRECTIONS, hw,
            )  # fmt: skip
            return self.k0

        self.run.drive(drive)  # raises PlantDiverged as the plain loop's window would
        if code[0] == 1:
            self.net.check()

    def finish(self) -> tuple[PacketLog, PlantTrace, np.ndarray]:
        """Run the rest: ``(packet log, trace, command ages (n_steps, N))``."""
        self.until(self.plant.n_steps)
        n, dt = self.plant.n_steps, self.wp.dt
        _fill_view(self.view, n * dt, self.run.qpos, self.run.qvel, self.ages[-1] + dt,
                   self.rx, self.ry)  # fmt: skip
        net = self.net
        stepped.finish(net.kp, net.a, self.view, *net.fns)
        net.check()
        return net.log(), self.run.finish(), self.ages
