"""One plant episode in progress (:class:`PlantRun`, one subclass per coupling), the trace it
returns (:class:`PlantTrace`) and the error it raises when the plant diverges.

:meth:`carrynet.physics.plant.Plant.start` makes the run of the plant's coupling; the timing
convention is that module's.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from carrynet.errors import SimulationError
from carrynet.physics import callback

if TYPE_CHECKING:
    from carrynet.physics.plant import Plant


class PlantDiverged(SimulationError):
    """The plant state turned non-finite or a robot left its grasp (formation error guard)."""


@dataclass
class PlantTrace:
    """Sampled plant trajectory; ``T`` samples, ``N`` robots, all SI, world frame.

    time_s: (T,) s; payload_pose: (T, 3) x m, y m, yaw rad; payload_vel: (T, 3) vx, vy m/s,
    yaw rate rad/s; robot_pos_m, robot_vel_m_s: (T, N, 2); force_n: (T, N, 2) total applied
    force ``F_i`` on robot i (spring-damper + propulsion); pos_err_m: (T, N, 2)
    ``x_i - x_i^des``; vel_err_m_s: (T, N, 2) ``v_i - v_att,i`` (velocity of the payload's
    material point at the attachment, [A10]).
    """

    time_s: np.ndarray
    payload_pose: np.ndarray
    payload_vel: np.ndarray
    robot_pos_m: np.ndarray
    robot_vel_m_s: np.ndarray
    force_n: np.ndarray
    pos_err_m: np.ndarray
    vel_err_m_s: np.ndarray


@contextlib.contextmanager
def _captured_mujoco_warnings() -> Iterator[list[str]]:
    """Collect MuJoCo warnings instead of printing them and appending to ``MUJOCO_LOG.TXT`` in
    the working directory (its default). Process-global while active; restores the previous
    handler."""
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)


class PlantRun:
    """One episode in progress: :meth:`step` advances it by the next commands, :meth:`finish`
    returns its :class:`PlantTrace`. Every call except the last must cover a whole number of
    trace samples. (``Plant.start`` returns the subclass of the plant's coupling.)
    """

    def __init__(self, plant: Plant, stride: int) -> None:
        self.plant = plant
        self.stride = stride
        self.steps_done = 0
        self._warnings: list[str] = []

    @property
    def qpos(self) -> np.ndarray:
        """(3 + 2N,) the current positions (payload x, y, yaw, then robot x, y)."""
        raise NotImplementedError

    @property
    def qvel(self) -> np.ndarray:
        """(3 + 2N,) the current velocities, in the layout of :attr:`qpos`."""
        raise NotImplementedError

    def step(self, u: np.ndarray) -> None:
        """Advance by ``u.shape[0]`` physics steps; u: (k, N, 2) unit-direction commands."""
        if self.steps_done % self.stride:
            raise ValueError("PlantRun.step: the previous call ended between trace samples")
        if self.steps_done + u.shape[0] > self.plant.n_steps:
            raise ValueError("PlantRun.step: commands beyond the mission's horizon")
        if u.shape[0] == 0:
            return
        with _captured_mujoco_warnings() as warnings:
            self._advance(u)
        self._warnings.extend(warnings)

    def _advance(self, u: np.ndarray) -> None:
        raise NotImplementedError

    def _trace(self) -> PlantTrace:
        raise NotImplementedError

    def finish(self) -> PlantTrace:
        """The trace of the whole episode (all steps must have run)."""
        if self.steps_done != self.plant.n_steps:
            raise ValueError(
                f"PlantRun.finish after {self.steps_done} of {self.plant.n_steps} steps"
            )
        if self._warnings:  # the guard did not fire, yet MuJoCo reported trouble
            raise PlantDiverged(f"plant diverged: MuJoCo warning: {self._warnings[0]}")
        return self._trace()


class _ActuatorRun(PlantRun):
    """``coupling = "actuators"``: ``mujoco.rollout`` chunks of at most ``plant.chunk_s``, all
    states kept per chunk and checked by :meth:`Plant._guard`."""

    def __init__(self, plant: Plant, stride: int) -> None:
        super().__init__(plant, stride)
        n, nr = plant.n_steps, plant.n_robots
        t_count = -(-n // stride)
        self._samples = np.empty((t_count, plant._nstate))
        self._force = np.empty((t_count, nr, 2))
        self._s0 = plant._initial_state[None, :].copy()
        self._chunk = stride * max(1, int(round(plant.chunk_s / (stride * plant.timestep_s))))
        self._j0 = 0

    @property
    def qpos(self) -> np.ndarray:
        """(3 + 2N,) the current positions (payload x, y, yaw, then robot x, y)."""
        return self._s0[0, self.plant._q_sl]

    @property
    def qvel(self) -> np.ndarray:
        """(3 + 2N,) the current velocities, in the layout of :attr:`qpos`."""
        return self._s0[0, self.plant._v_sl]

    def _advance(self, u: np.ndarray) -> None:
        for start in range(0, u.shape[0], self._chunk):
            self._run_chunk(u[start : start + self._chunk])

    def _run_chunk(self, u: np.ndarray) -> None:
        p, m = self.plant, self.plant.model
        k, nr, stride = u.shape[0], p.n_robots, self.stride
        ctrl = np.zeros((1, k, m.nu))
        st, sd = np.empty((1, k, p._nstate)), np.empty((1, k, m.nsensordata))
        np.multiply(u.reshape(k, 2 * nr), p.geometry.prop_per_robot_n, out=ctrl[0, :, : 2 * nr])
        p._rollout.rollout(
            [m], [p._data], self._s0, ctrl, state=st, sensordata=sd, nstep=k, skip_checks=True
        )
        p._guard(st[0], self.steps_done)
        # samples at steps start, start + stride, ...: state before, force during
        idx = np.arange(0, k, stride)
        nj, j0 = idx.size, self._j0
        self._samples[j0] = self._s0[0]
        if nj > 1:
            self._samples[j0 + 1 : j0 + nj] = st[0, idx[1:] - 1]
        self._force[j0 : j0 + nj] = sd[0, idx].reshape(nj, nr, 2)
        self._j0 += nj
        self._s0[0] = st[0, k - 1]
        self.steps_done += k

    def _trace(self) -> PlantTrace:
        return self.plant._trace(self._samples, self._force, self.stride)


class _CallbackRun(PlantRun):
    """``coupling = "callback"``: its own ``MjData``; each :meth:`step` is one
    ``mj_step(nstep)`` under the compiled callback, which also writes the trace arrays and
    checks the guard at every state (the final one through an ``mj_forward``)."""

    def __init__(self, plant: Plant, stride: int) -> None:
        super().__init__(plant, stride)
        n, nr = plant.n_steps, plant.n_robots
        t_count = -(-n // stride)
        self._data = mujoco.MjData(plant.model)
        self._arrays = [np.empty((t_count, 3)), np.empty((t_count, 3))]
        self._arrays += [np.empty((t_count, nr, 2)) for _ in range(5)]
        limit = plant.cfg.plant.max_formation_error_m
        self._ctx = callback.Context(plant.geometry, limit, plant.timestep_s, stride, t_count)
        self._ctx.bind_trace(self._arrays)

    @property
    def qpos(self) -> np.ndarray:
        """(3 + 2N,) the current positions (payload x, y, yaw, then robot x, y)."""
        return self._data.qpos

    @property
    def qvel(self) -> np.ndarray:
        """(3 + 2N,) the current velocities, in the layout of :attr:`qpos`."""
        return self._data.qvel

    def _advance(self, u: np.ndarray) -> None:
        m, d, k0, k = self.plant.model, self._data, self.steps_done, u.shape[0]
        self._ctx.set_commands(np.ascontiguousarray(u, dtype=np.float64), k0)
        try:
            with callback.attached(d, self._ctx):
                mujoco.mj_step(m, d, nstep=k)
                mujoco.mj_forward(m, d)  # the guard sees the final state too
        finally:
            self._ctx.set_commands(None, 0)
        self.steps_done += k
        self._check(k0 + k)

    def drive(self, fn: Callable[[callback.Context, mujoco.MjData], int]) -> None:
        """Let compiled code step this run: ``fn(ctx, data)`` runs with the callback attached
        to this run's ``MjData`` and context (trace bound; it sets its own command table
        and calls ``mj_step`` / ``mj_forward`` itself) and returns the steps done by then.
        Afterwards the run stands there, checked as after :meth:`step` (``PlantDiverged``)."""
        with _captured_mujoco_warnings() as warnings:
            try:
                with callback.attached(self._data, self._ctx):
                    k_end = int(fn(self._ctx, self._data))
            finally:
                self._ctx.set_commands(None, 0)
        self._warnings.extend(warnings)
        self.steps_done = k_end
        self._check(k_end)

    def _check(self, k_end: int) -> None:
        """Raise :class:`PlantDiverged` for the first bad state the callback recorded, or when
        MuJoCo reset the data (its clock then disagrees with ``k_end``)."""
        p, dt = self.plant, self.plant.timestep_s
        bad = self._ctx.violation()
        if bad is not None:
            step, kind, robot, err = bad
            limit = p.cfg.plant.max_formation_error_m
            if kind == callback.BAD_FORMATION:
                what = (
                    f"robot {robot} formation error {err:.3g} m exceeds "
                    f"plant.max_formation_error_m={limit:g}"
                )
            else:
                what = f"state turned non-finite (MuJoCo instability) near robot {robot}"
            raise p._diverged(step * dt, what)
        if abs(self._data.time - k_end * dt) > 1e-6 * dt + 1e-9 * k_end * dt:
            step, robot = self._ctx.last_seen()  # MuJoCo reset the data after this step
            what = f"state turned non-finite (MuJoCo instability) near robot {robot}"
            raise p._diverged((step + 1) * dt, what)

    def _trace(self) -> PlantTrace:
        pose, vel, robot_pos, robot_vel, force, pos_err, vel_err = self._arrays
        return PlantTrace(
            time_s=np.arange(pose.shape[0]) * (self.stride * self.plant.timestep_s),
            payload_pose=pose,
            payload_vel=vel,
            robot_pos_m=robot_pos,
            robot_vel_m_s=robot_vel,
            force_n=force,
            pos_err_m=pos_err,
            vel_err_m_s=vel_err,
        )
