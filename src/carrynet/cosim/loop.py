"""The plain closed loop (:class:`ClosedLoop`, the reference of the compiled one in
:mod:`carrynet.closedloop`) and the result every loop returns (:class:`CoSimResult`).

When the sampling policy reads the plant (``reads_plant = True``), the network (the plain
reference loop, or ns-3) and the plant alternate over windows of ``sim.trace_dt_s``
(:class:`carrynet.windows.Windows`): the network generates the window's packets, seeing the
plant as it was at the window's start (a :class:`PlantView`), then the plant runs the window
under the commands they carry (:func:`carrynet.cosim.commands.robot_commands`).

Only packets generated from ``t0 - d_max`` on can become available in a window starting at
``t0`` (a delivered packet arrives within the deadline), so each window reads that tail of the
log and carries the newest generation time available before it per robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from carrynet.config import RunConfig
from carrynet.cosim.commands import newest_generation_s, robot_commands
from carrynet.metrics import force_imbalance, lyapunov
from carrynet.net.mac.tdma import to_ns
from carrynet.net.packets import PacketLog
from carrynet.net.reference import ReferenceLoop
from carrynet.net.view import PlantView
from carrynet.physics.geometry import attachment_kinematics, formation_error_m
from carrynet.physics.trace import PlantDiverged, PlantTrace
from carrynet.windows import Windows

if TYPE_CHECKING:
    from carrynet.physics.plant import Plant


@dataclass
class CoSimResult:
    """The packet log, and with the plant its trace and the command ages of every step
    ``(n_steps, N)`` s."""

    log: PacketLog
    plant: Plant | None = None
    trace: PlantTrace | None = None
    age_steps: np.ndarray | None = None


class ClosedLoop(Windows):
    """The plain closed loop, resumable: the windows of one trace sample in order, run one at
    a time (:meth:`close_window`), and a window's network part may stop just before a
    controller tick (:meth:`until_tick`), so that a caller (``carrynet.gym``) decides the tick
    from what the network and the plant show; :meth:`finish` runs the rest.

    ``loop``: the network, a :class:`~carrynet.net.reference.ReferenceLoop` (or the ns-3 loop).
    ``view``: the plant at the start of the open window (None between windows); ``samples``:
    ``(time_s, J_imb N^2, V)`` of the trace sample at the start of every window run, from its
    state and the window's first commands (the trace's values to rounding), kept only with
    ``keep_samples``; ``diverged``: the ``PlantDiverged`` a window raised, if one did.
    """

    def __init__(
        self, cfg: RunConfig, plant: Plant, loop: ReferenceLoop, *, keep_samples: bool = True
    ) -> None:
        self.cfg, self.plant, self.loop = cfg, plant, loop
        self.run = plant.start(cfg.sim.trace_dt_s)
        self.n_steps, self.stride, self.dt = plant.n_steps, self.run.stride, plant.timestep_s
        self.ages = np.zeros((plant.n_steps, cfg.n_robots))
        self.newest = np.full(cfg.n_robots, -np.inf)
        self.first = 0
        self.d_max_ns = to_ns(cfg.channel.d_max_s)
        self.k0 = 0
        self.view: PlantView | None = None
        self.keep_samples = keep_samples
        self.samples: list[tuple[float, float, float]] = []
        self.diverged: PlantDiverged | None = None

    def open_view(self) -> PlantView:
        """Open the next window (if none is open) and return the plant at its start."""
        if self.view is None:
            k0, nr = self.k0, self.cfg.n_robots
            age0 = self.ages[k0 - 1] + self.dt if k0 else np.full(nr, np.inf)
            self.view = plant_view(self.plant, self.run, k0 * self.dt, age0)
        return self.view

    def close_window(self) -> None:
        """Run the rest of the open (or the next) window: the network to its end, then the
        plant under the commands its packets carry (raises ``PlantDiverged``)."""
        view, k0, k1, dt, cfg = self.open_view(), self.k0, self.k1, self.dt, self.cfg
        self.loop.advance(to_ns(k1 * dt), view)
        self.first = self.loop.first_generated_from(to_ns(k0 * dt) - self.d_max_ns - 1, self.first)
        tail = self.loop.log(self.first, series=False)
        t_win = np.arange(k0, k1) * dt
        u, self.ages[k0:k1] = robot_commands(tail, cfg, t_win, self.newest)
        if self.keep_samples:
            self.samples.append(window_sample(self.plant, view, u[0]))
        self.view = None
        try:
            self.run.step(u)
        except PlantDiverged as exc:
            self.diverged = exc
            raise
        for i in range(cfg.n_robots):
            self.newest[i] = max(self.newest[i], newest_generation_s(tail, i, t_win[-1:])[0])
        self.k0 = k1

    def until_tick(self) -> int | None:
        """Run windows until the network stands just before its next tick, inside the window
        that holds it (``t0 <= tick < t0 + trace_dt``; :attr:`view` is the plant at ``t0``).
        Returns the tick's time (ns), or None (nothing run) when no tick is left before the
        horizon. :meth:`pass_tick` then runs the tick."""
        loop = self.loop
        while not self.done:
            t = loop.next_tick_ns
            if t is None or t >= loop.horizon_ns:
                return None
            if t < self.window_end_ns:
                return loop.advance_to_tick(self.open_view())
            self.close_window()
        return None

    def pass_tick(self, t_ns: int) -> None:
        """Run the tick at ``t_ns`` (returned by :meth:`until_tick`) within its window."""
        self.loop.advance(t_ns + 1, self.open_view())

    def until(self, t_ns: int) -> None:
        """Run every window that ends at or before ``t_ns``."""
        while not self.done and self.window_end_ns <= t_ns:
            self.close_window()

    def finish(self) -> CoSimResult:
        """Run the remaining windows and the network to the horizon."""
        while not self.done:
            self.close_window()
        n, dt = self.n_steps, self.dt
        log = self.loop.finish(plant_view(self.plant, self.run, n * dt, self.ages[-1] + dt))
        return CoSimResult(log, self.plant, self.run.finish(), self.ages)


def window_sample(plant: Plant, view: PlantView, u0: np.ndarray) -> tuple[float, float, float]:
    """``(time_s, J_imb, V)`` of the trace sample at ``view.time_s`` with the commands
    ``u0`` (N, 2) of the step that starts there (docs/model.md §6, Forces)."""
    geo = plant.geometry
    q = np.concatenate((view.payload_pose, view.robot_pos_m.ravel()))
    v = np.concatenate((view.payload_vel, view.robot_vel_m_s.ravel()))
    x_att, v_att = attachment_kinematics(geo, q, v)
    pos_err, vel_err = view.robot_pos_m - x_att, view.robot_vel_m_s - v_att
    force = -geo.kp_n_per_m * pos_err - geo.kd_n_s_per_m * vel_err + geo.prop_per_robot_n * u0
    j_imb = float(force_imbalance(force[None])[0])
    return view.time_s, j_imb, float(lyapunov(pos_err[None], vel_err[None])[0])


def plant_view(plant: Plant, run: Any, t_s: float, age_s: np.ndarray) -> PlantView:
    """The :class:`PlantView` of ``run`` (a :class:`~carrynet.physics.episode.PlantRun` of
    ``plant``) at ``t_s``, with the command ages ``age_s`` (N,)."""
    q, v = run.qpos.copy(), run.qvel.copy()
    nr = plant.n_robots
    return PlantView(
        time_s=t_s,
        payload_pose=q[:3],
        payload_vel=v[:3],
        robot_pos_m=q[3:].reshape(nr, 2),
        robot_vel_m_s=v[3:].reshape(nr, 2),
        formation_error_m=formation_error_m(plant.geometry, q[None, :])[0],
        command_age_s=age_s,
    )
