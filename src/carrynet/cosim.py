"""The co-simulation: network -> per-robot commands -> plant -> metrics, in one place.

Coupling, explicit ([A4], [A12]): the leader applies the current ``u_d(t)``; every other robot
applies the ``u_d`` carried by the newest packet (by generation time) available to it: the
packets delivered to it (arrival ``<= t``, within the deadline) and the packets it sent itself
while it led. Before any packet a follower applies zero propulsion. A command available at
``t`` applies from the first physics step starting at or after ``t``.

Two loops, one result:

- **open loop** (the fast path): when no part reads the plant, the whole packet log is
  computed first (compiled kernel where it can) and the plant then runs in one pass;
- **closed loop**: when the sampling policy reads the plant (``reads_plant = True``), the
  network (plain reference loop) and the plant alternate over windows of ``sim.trace_dt_s``:
  the network generates the window's packets, seeing the plant as it was at the window's start
  (a :class:`PlantView`), then the plant runs the window under the commands they carry.

For a policy that ignores the plant both loops give bit-identical results (tested).
A compiled plant is reused across runs through a :class:`Plants` object that the caller
holds (one per worker); nothing is cached in a module.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from carrynet import mission
from carrynet.config import RunConfig
from carrynet.metrics import (
    comm_metrics,
    control_metrics,
    every_packet_late,
    force_imbalance,
    lyapunov,
    phase_comm_metrics,
    reading_comm_metrics,
    stability_metrics,
    switch_lags_s,
    switch_times_s,
)
from carrynet.net.episode import prepare
from carrynet.net.lazyjit import njit
from carrynet.net.mac.tdma import to_ns
from carrynet.net.network import run_open_loop, simulate_network
from carrynet.net.ns3.loop import Ns3Loop
from carrynet.net.packets import DELIVERED, DROPPED, PacketLog
from carrynet.net.reference import ReferenceLoop
from carrynet.net.view import PlantView

# MuJoCo, the physics and the compiled closed loop are imported where a run uses the plant, so
# that a comm-only run imports none of them (docs/experiments.md, "Startup")
if TYPE_CHECKING:
    from carrynet.physics.plant import Plant, PlantDiverged, PlantTrace


def __getattr__(name: str) -> Any:
    """``PlantDiverged`` (PEP 562), imported from the physics when first asked for."""
    if name == "PlantDiverged":
        from carrynet.physics.plant import PlantDiverged

        return PlantDiverged
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def newest_generation_s(log: PacketLog, robot: int, t_s: np.ndarray) -> np.ndarray:
    """Generation time of the newest packet available to ``robot`` at each ``t_s``
    (``-inf`` before any): delivered packets at their arrival, its own at generation."""
    avail, gen = _available(log, robot)
    order = np.argsort(avail, kind="stable")
    avail, newest = avail[order], np.maximum.accumulate(gen[order]) if gen.size else gen
    idx = np.searchsorted(avail, t_s, side="right") - 1
    out = np.full(t_s.shape, -np.inf)
    ok = idx >= 0
    out[ok] = newest[idx[ok]]
    return out


def _available(log: PacketLog, robot: int) -> tuple[np.ndarray, np.ndarray]:
    """``(available_at_s, generated_s)`` of every packet ``robot`` can use: the delivered ones
    at arrival, its own (not dropped) at generation. With per-receiver outcomes, the packets
    delivered to ``robot`` itself at its own arrival times."""
    if log.rx_status is not None:
        delivered = log.rx_status[:, robot] == DELIVERED
        arrive = log.gen_time_s[delivered] + log.rx_delay_s[delivered, robot]
    else:
        delivered = log.status == DELIVERED
        arrive = log.gen_time_s[delivered] + log.delay_s[delivered]
    own = (log.sender == robot) & (log.status != DROPPED)
    avail = np.concatenate((arrive, log.gen_time_s[own]))
    return avail, np.concatenate((log.gen_time_s[delivered], log.gen_time_s[own]))


def robot_commands(
    log: PacketLog, cfg: RunConfig, t_s: np.ndarray, newest_before_s: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Command each robot applies at each time, and its age.

    t_s: (T,) sorted. ``newest_before_s`` (N,): generation time of each robot's newest packet
    available before ``t_s[0]`` (``-inf`` for none), when ``log`` holds only the packets that
    became available from ``t_s[0]`` on (the closed loop's windows).
    Returns ``u (T, N, 2)`` (unit vectors or zero) and ``age_s (T, N)`` (``t - t_gen`` of the
    packet in use; 0 for the leader; inf before the first packet).
    """
    n = cfg.n_robots
    avail, newest, offsets = [], [], [0]
    for i in range(n):  # per robot: availability times, sorted, and the newest generation
        a, g = _available(log, i)
        order = np.argsort(a, kind="stable")
        avail.append(a[order])
        newest.append(np.maximum.accumulate(g[order]) if g.size else g)
        offsets.append(offsets[-1] + a.size)
    before = np.full(n, -np.inf) if newest_before_s is None else np.asarray(newest_before_s)
    u = np.zeros(t_s.shape + (n, 2))
    age = np.zeros(t_s.shape + (n,))
    _fill_commands(
        np.asarray(t_s, dtype=np.float64), np.concatenate(avail), np.concatenate(newest),
        np.array(offsets), before.astype(np.float64), log.leaders, log.t_rot_s,
        cfg.mission.segment_s, cfg.mission.n_segments, mission.DIRECTIONS, u, age,
    )  # fmt: skip
    return u, age


@njit(cache=True)
def _fill_commands(t_s, avail, newest, offsets, before, leaders, t_rot_s, segment_s,
                   n_segments, directions, u, age):  # fmt: skip
    """The loop of :func:`robot_commands` over robots and times, in one pass: robot ``i``'s
    packets are ``avail[offsets[i]:offsets[i+1]]`` (sorted availability times) with the
    newest generation time so far ``newest[...]``; ``u`` (T, N, 2) and ``age`` (T, N) are
    filled in place. The same arithmetic as :func:`carrynet.mission.command` and
    :meth:`PacketLog.leader_at`."""
    n_epochs = leaders.shape[0]
    for i in range(before.shape[0]):
        p, end = offsets[i], offsets[i + 1]
        for k in range(t_s.shape[0]):
            t = t_s[k]
            while p < end and avail[p] <= t:
                p += 1
            gen = before[i]
            if p > offsets[i] and newest[p - 1] > gen:
                gen = newest[p - 1]
            e = int(np.floor(t / t_rot_s + 1e-12))
            lead = leaders[min(max(e, 0), n_epochs - 1)]
            src = t if lead == i else gen
            if lead == i or np.isfinite(gen):
                seg = min(max(int(np.floor(src / segment_s)), 0), n_segments - 1)
                u[k, i, 0] = directions[seg % 4, 0]
                u[k, i, 1] = directions[seg % 4, 1]
            age[k, i] = 0.0 if lead == i else t - gen


class Plants:
    """Compiled plants kept for reuse across runs, keyed by what the model depends on (plant
    parameters, team size, mission). The caller holds it (for example one per worker)."""

    def __init__(self, max_size: int = 4) -> None:
        self.max_size = max_size
        self._plants: dict[tuple, Plant] = {}

    def get(self, cfg: RunConfig) -> Plant:
        key = (cfg.plant, cfg.n_robots, cfg.mission)
        if key not in self._plants:
            if len(self._plants) >= self.max_size:
                self._plants.pop(next(iter(self._plants)))
            from carrynet.physics.plant import Plant

            self._plants[key] = Plant(cfg)
        return self._plants[key]


@dataclass
class CoSimResult:
    """The packet log, and with the plant its trace and the command ages of every step
    ``(n_steps, N)`` s."""

    log: PacketLog
    plant: Plant | None = None
    trace: PlantTrace | None = None
    age_steps: np.ndarray | None = None


def cosimulate(cfg: RunConfig, *, comm_only: bool = False, plants: Plants | None = None,
               reference: bool = False) -> CoSimResult:  # fmt: skip
    """Run ``cfg``: the network alone (``comm_only``), or network and plant, open-loop when
    no part reads the plant and closed-loop otherwise: compiled
    (:mod:`carrynet.closedloop`) when every part has a compiled form, else (or with
    ``reference``) the plain closed loop, the reference. Over ns-3 (``network.simulator``),
    always closed-loop: the plant moves the radios."""
    if cfg.network.simulator == "ns3":
        return _ns3_cosim(cfg, comm_only, plants)
    if comm_only:
        return CoSimResult(simulate_network(cfg))
    plant = (plants or Plants(1)).get(cfg)
    ep = prepare(cfg)
    if ep.reads_plant:
        from carrynet import closedloop

        if not reference and closedloop.supported(ep, plant):
            log, trace, ages = closedloop.CompiledClosedLoop(cfg, plant, ep).finish()
            return CoSimResult(log, plant, trace, ages)
        return _closed_loop(cfg, plant, ReferenceLoop(ep))
    log = run_open_loop(ep)  # the episode prepared above: its draws are made once
    t_steps = np.arange(plant.n_steps) * plant.timestep_s
    u_steps, age_steps = robot_commands(log, cfg, t_steps)
    return CoSimResult(log, plant, plant.simulate(u_steps, cfg.sim.trace_dt_s), age_steps)


def start_positions_m(cfg: RunConfig) -> np.ndarray:
    """``(N, 2)`` robot positions at the start (payload at the origin, yaw 0): where the
    robots of a comm-only run stay."""
    from carrynet.physics.model import geometry

    return np.array(geometry(cfg.plant, cfg.n_robots).attach_b_m, dtype=np.float64)


def _ns3_cosim(cfg: RunConfig, comm_only: bool, plants: Plants | None) -> CoSimResult:
    """One run over ns-3 (docs/ns3.md): comm-only with the robots at their start positions,
    else the closed loop, the plant's positions pushed to ns-3 window by window."""
    loop = Ns3Loop(prepare(cfg), start_positions_m(cfg))
    try:
        if comm_only:
            return CoSimResult(loop.finish())
        return _closed_loop(cfg, (plants or Plants(1)).get(cfg), loop)
    finally:
        loop.close()


def _closed_loop(cfg: RunConfig, plant: Plant, loop: ReferenceLoop) -> CoSimResult:
    """Alternate network and plant over windows of one trace sample.

    Only packets generated from ``t0 - d_max`` on can become available in a window starting
    at ``t0`` (a delivered packet arrives within the deadline), so each window reads that tail
    of the log and carries the newest generation time available before it per robot.
    """
    run = plant.start(cfg.sim.trace_dt_s)
    n, dt, nr = plant.n_steps, plant.timestep_s, cfg.n_robots
    ages = np.zeros((n, nr))
    newest = np.full(nr, -np.inf)
    first = 0
    d_max_ns = to_ns(cfg.channel.d_max_s)
    for k0 in range(0, n, run.stride):
        k1 = min(n, k0 + run.stride)
        age0 = ages[k0 - 1] + dt if k0 else np.full(nr, np.inf)
        loop.advance(to_ns(k1 * dt), _view(plant, run, k0 * dt, age0))
        first = loop.first_generated_from(to_ns(k0 * dt) - d_max_ns - 1, first)
        tail = loop.log(first, series=False)
        t_win = np.arange(k0, k1) * dt
        u, ages[k0:k1] = robot_commands(tail, cfg, t_win, newest)
        run.step(u)
        for i in range(nr):
            newest[i] = max(newest[i], newest_generation_s(tail, i, t_win[-1:])[0])
    log = loop.finish(_view(plant, run, n * dt, ages[-1] + dt))
    return CoSimResult(log, plant, run.finish(), ages)


class ClosedLoop:
    """The closed loop of :func:`_closed_loop`, resumable: the same windows of one trace sample
    in the same order, run one at a time, and a window's network part may stop just before a
    controller tick (:meth:`until_tick`), so that a caller (``carrynet.gym``) decides the
    tick from what the network and the plant show. Run straight through (:meth:`finish`) it
    gives :func:`_closed_loop`'s result (tested).

    ``view``: the plant at the start of the open window (None between windows); ``samples``:
    ``(time_s, J_imb N^2, V)`` of the trace sample at the start of every window run, from its
    state and the window's first commands (the trace's values to rounding); ``diverged``: the
    ``PlantDiverged`` a window raised, if one did.
    """

    def __init__(self, cfg: RunConfig, plant: Plant, loop: ReferenceLoop) -> None:
        self.cfg, self.plant, self.loop = cfg, plant, loop
        self.run = plant.start(cfg.sim.trace_dt_s)
        self.dt = plant.timestep_s
        self.ages = np.zeros((plant.n_steps, cfg.n_robots))
        self.newest = np.full(cfg.n_robots, -np.inf)
        self.first = 0
        self.d_max_ns = to_ns(cfg.channel.d_max_s)
        self.k0 = 0  # first physics step of the open (or next) window
        self.view: PlantView | None = None
        self.samples: list[tuple[float, float, float]] = []
        self.diverged: PlantDiverged | None = None

    @property
    def done(self) -> bool:
        """True when every window has run."""
        return self.k0 >= self.plant.n_steps

    @property
    def window_end_ns(self) -> int:
        """End of the open (or next) window (ns)."""
        return to_ns(min(self.plant.n_steps, self.k0 + self.run.stride) * self.dt)

    def open_view(self) -> PlantView:
        """Open the next window (if none is open) and return the plant at its start."""
        if self.view is None:
            k0, nr = self.k0, self.cfg.n_robots
            age0 = self.ages[k0 - 1] + self.dt if k0 else np.full(nr, np.inf)
            self.view = _view(self.plant, self.run, k0 * self.dt, age0)
        return self.view

    def close_window(self) -> None:
        """Run the rest of the open (or the next) window: the network to its end, then the
        plant under the commands its packets carry (raises ``PlantDiverged``)."""
        view, k0, dt, cfg = self.open_view(), self.k0, self.dt, self.cfg
        k1 = min(self.plant.n_steps, k0 + self.run.stride)
        self.loop.advance(to_ns(k1 * dt), view)
        self.first = self.loop.first_generated_from(to_ns(k0 * dt) - self.d_max_ns - 1, self.first)
        tail = self.loop.log(self.first, series=False)
        t_win = np.arange(k0, k1) * dt
        u, self.ages[k0:k1] = robot_commands(tail, cfg, t_win, self.newest)
        self.samples.append(_sample(self.plant, view, u[0]))
        self.view = None
        from carrynet.physics.plant import PlantDiverged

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
        n, dt = self.plant.n_steps, self.dt
        log = self.loop.finish(_view(self.plant, self.run, n * dt, self.ages[-1] + dt))
        return CoSimResult(log, self.plant, self.run.finish(), self.ages)


def _sample(plant: Plant, view: PlantView, u0: np.ndarray) -> tuple[float, float, float]:
    """``(time_s, J_imb, V)`` of the trace sample at ``view.time_s`` with the commands
    ``u0`` (N, 2) of the step that starts there (docs/model.md §6, Forces)."""
    from carrynet.physics.plant import attachment_kinematics

    geo = plant.geometry
    q = np.concatenate((view.payload_pose, view.robot_pos_m.ravel()))
    v = np.concatenate((view.payload_vel, view.robot_vel_m_s.ravel()))
    x_att, v_att = attachment_kinematics(geo, q, v)
    pos_err, vel_err = view.robot_pos_m - x_att, view.robot_vel_m_s - v_att
    force = -geo.kp_n_per_m * pos_err - geo.kd_n_s_per_m * vel_err + geo.prop_per_robot_n * u0
    j_imb = float(force_imbalance(force[None])[0])
    return view.time_s, j_imb, float(lyapunov(pos_err[None], vel_err[None])[0])


def _view(plant: Plant, run: Any, t_s: float, age_s: np.ndarray) -> PlantView:
    from carrynet.physics.plant import formation_error_m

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


# ---- metrics and trace ----------------------------------------------------------------------
def summarize(cfg: RunConfig, res: CoSimResult) -> dict[str, Any]:
    """The run's summary metrics: the network's (:func:`carrynet.metrics.comm_metrics`, and
    the flag :func:`carrynet.metrics.every_packet_late`) and,
    with the plant, the control metrics (:func:`carrynet.metrics.control_metrics`) and the
    mean time from a direction switch until every robot applies the new command
    (``switch_lag_s``, :func:`carrynet.metrics.switch_lags_s`)."""
    out = comm_metrics(res.log, cfg)
    out["every_packet_late"] = every_packet_late(out)
    if res.trace is not None:
        pt = res.trace
        out.update(control_metrics(pt.time_s, pt.force_n, pt.pos_err_m, pt.vel_err_m_s, cfg))
        if res.age_steps is not None:  # the command ages of every physics step
            t_steps = np.arange(res.age_steps.shape[0]) * res.plant.timestep_s
            lags = switch_lags_s(t_steps, res.age_steps, switch_times_s(cfg),
                                 cfg.metrics.switch_window_s)  # fmt: skip
            out["switch_lag_s"] = float(np.mean(lags)) if lags.size else float("nan")
        out["sim_time_s"] = cfg.horizon_s
    # the alternative readings (docs/model.md §5, "Readings"), after the default metrics
    out.update(reading_comm_metrics(res.log, cfg, out))
    if cfg.metrics.per_phase:  # the network's metrics per channel phase (<metric>@<phase>)
        out.update(phase_comm_metrics(res.log, cfg))
    if res.trace is not None:
        pos_err, vel_err = received_state_errors(res)
        out.update(stability_metrics(res.trace.time_s, pos_err, vel_err, cfg, "_received"))
    return out


def received_state_errors(res: CoSimResult) -> tuple[np.ndarray, np.ndarray]:
    """The errors of eqs. ``dxi``-``dvi`` against the payload state each robot last received
    (docs/model.md §5, "Readings"): ``x_i - x_i^des`` and ``v_i - v_att,i`` with ``x_i^des``,
    ``v_att,i`` from the payload pose and velocity at the generation time ``t - age`` of the
    packet robot ``i`` uses at each trace sample (the true state for the leader, age 0, and
    before a robot's first packet, infinite age). The payload state at that time is
    interpolated linearly between trace samples. Returns two ``(T, N, 2)`` arrays."""
    from carrynet.physics.plant import own_attachment

    pt, plant = res.trace, res.plant
    age = res.age_steps[np.rint(pt.time_s / plant.timestep_s).astype(np.int64)]  # (T, N)
    t_gen = pt.time_s[:, None] - np.where(np.isfinite(age), age, 0.0)
    state = np.concatenate((pt.payload_pose, pt.payload_vel), axis=1)  # (T, 6)
    got = np.stack([np.interp(t_gen, pt.time_s, state[:, k]) for k in range(6)], axis=-1)
    x_des, v_des = own_attachment(plant.geometry, got[..., :3], got[..., 3:])  # (T, N, 2)
    return pt.robot_pos_m - x_des, pt.robot_vel_m_s - v_des


def _step_values(t_s: np.ndarray, at_s: np.ndarray, v: np.ndarray, before: float) -> np.ndarray:
    """Sample the step function ``(at_s, v)`` at ``t_s`` (``before`` ahead of its first point,
    and everywhere when it has none: no packet arrived)."""
    if at_s.size == 0:
        return np.full(t_s.shape, before)
    idx = np.searchsorted(at_s, t_s, side="right") - 1
    return np.where(idx >= 0, v[np.maximum(idx, 0)], before)


def _comm_columns(log: PacketLog, t_s: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "time_s": t_s,
        "leader": log.leader_at(t_s),
        "ts_s": _step_values(t_s, log.ts_time_s, log.ts_s, log.ts_s[0]),
        "dhat_s": _step_values(t_s, log.dhat_time_s, log.dhat_s, np.nan),
    }


def trace_columns(cfg: RunConfig, res: CoSimResult) -> dict[str, np.ndarray]:
    """The run's time series, every ``sim.trace_dt_s``: ``time_s, leader, ts_s, dhat_s`` and,
    with the plant, the payload pose and velocity, each robot's position, velocity, force and
    command age, ``J_imb_n2`` and ``V``. Each column (T,)."""
    if res.trace is None:
        n = int(round(cfg.horizon_s / cfg.sim.trace_dt_s))
        return _comm_columns(res.log, np.arange(n) * cfg.sim.trace_dt_s)
    pt, plant = res.trace, res.plant
    cols = _comm_columns(res.log, pt.time_s)
    age = res.age_steps[np.rint(pt.time_s / plant.timestep_s).astype(np.int64)]
    for k, name in enumerate(("x_m", "y_m", "yaw_rad")):
        cols[f"payload_{name}"] = pt.payload_pose[:, k]
    for k, name in enumerate(("vx_m_s", "vy_m_s", "wz_rad_s")):
        cols[f"payload_{name}"] = pt.payload_vel[:, k]
    for i in range(cfg.n_robots):
        cols[f"r{i}_x_m"] = pt.robot_pos_m[:, i, 0]
        cols[f"r{i}_y_m"] = pt.robot_pos_m[:, i, 1]
        cols[f"r{i}_vx_m_s"] = pt.robot_vel_m_s[:, i, 0]
        cols[f"r{i}_vy_m_s"] = pt.robot_vel_m_s[:, i, 1]
        cols[f"r{i}_fx_n"] = pt.force_n[:, i, 0]
        cols[f"r{i}_fy_n"] = pt.force_n[:, i, 1]
        cols[f"r{i}_cmd_age_s"] = age[:, i]
    cols["J_imb_n2"] = force_imbalance(pt.force_n)
    cols["V"] = lyapunov(pt.pos_err_m, pt.vel_err_m_s)
    return cols
