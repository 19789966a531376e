"""The episode of ``plant.coupling = "callback"`` (:class:`CallbackRun`, the default): its own
``MjData``; each :meth:`~carrynet.physics.episode.PlantRun.step` is one ``mj_step(nstep)``
under the compiled coupling callback (:mod:`carrynet.physics.callback`), which also writes the
trace arrays and checks the divergence guard at every state. :meth:`CallbackRun.drive` lets
compiled code (:mod:`carrynet.closedloop`) step the run itself.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from carrynet.physics import callback
from carrynet.physics.episode import PlantRun, captured_mujoco_warnings
from carrynet.physics.trace import PlantTrace

if TYPE_CHECKING:
    from carrynet.physics.plant import Plant


class CallbackRun(PlantRun):
    """``coupling = "callback"``: its own ``MjData``; each :meth:`step` is one
    ``mj_step(nstep)`` under the compiled callback, which also writes the trace arrays and
    checks the guard at every state (the final one through an ``mj_forward``).

    ``trace_arrays``: the 7 arrays the callback fills (:meth:`callback.Context.bind_trace`:
    payload pose and velocity (T, 3), robot position, velocity, force, position and velocity
    error (T, N, 2)), the rows of the steps run so far written."""

    def __init__(self, plant: Plant, stride: int) -> None:
        super().__init__(plant, stride)
        n, nr = plant.n_steps, plant.n_robots
        t_count = -(-n // stride)
        self._data = mujoco.MjData(plant.model)
        self.trace_arrays = [np.empty((t_count, 3)), np.empty((t_count, 3))]
        self.trace_arrays += [np.empty((t_count, nr, 2)) for _ in range(5)]
        limit = plant.cfg.plant.max_formation_error_m
        self._ctx = callback.Context(plant.geometry, limit, plant.timestep_s, stride, t_count)
        self._ctx.bind_trace(self.trace_arrays)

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
        with captured_mujoco_warnings() as warnings:
            try:
                with callback.attached(self._data, self._ctx):
                    k_end = int(fn(self._ctx, self._data))
            finally:
                self._ctx.set_commands(None, 0)
        self.settle(k_end, warnings)

    @property
    def data(self) -> mujoco.MjData:
        """This run's ``MjData`` (for a caller that attaches the callback itself)."""
        return self._data

    @property
    def context(self) -> callback.Context:
        """The callback's context of this run (its trace bound)."""
        return self._ctx

    def settle(self, k_end: int, warnings: list[str] | tuple[str, ...] = ()) -> None:
        """After compiled code stepped this run to step ``k_end`` (in :meth:`drive`, or
        outside it under :attr:`context` attached by its caller): keep the MuJoCo
        ``warnings`` of those steps, stand at ``k_end`` and check as after :meth:`step`
        (``PlantDiverged``)."""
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
            raise p.diverged(step * dt, what)
        if abs(self._data.time - k_end * dt) > 1e-6 * dt + 1e-9 * k_end * dt:
            step, robot = self._ctx.last_seen()  # MuJoCo reset the data after this step
            what = f"state turned non-finite (MuJoCo instability) near robot {robot}"
            raise p.diverged((step + 1) * dt, what)

    def _trace(self) -> PlantTrace:
        pose, vel, robot_pos, robot_vel, force, pos_err, vel_err = self.trace_arrays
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
