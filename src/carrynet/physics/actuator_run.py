"""The episode of ``plant.coupling = "actuators"`` (:class:`ActuatorRun`): the coupling forces
are MuJoCo-native actuators (:mod:`carrynet.physics.model`), a whole chunk of physics steps
runs inside ``mujoco.rollout`` (:meth:`carrynet.physics.plant.Plant.rollout`), every state of
the chunk is kept and checked by the divergence guard (:func:`check_states`), and the trace is
made from every ``stride``-th state (:func:`trace_of_states`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from carrynet.physics.episode import PlantRun
from carrynet.physics.geometry import ROBOT_DOF0, attachment_kinematics, formation_error_m
from carrynet.physics.trace import PlantTrace

if TYPE_CHECKING:
    from carrynet.physics.plant import Plant


def check_states(plant: Plant, states: np.ndarray, start: int) -> None:
    """Raise :class:`~carrynet.physics.trace.PlantDiverged` on the first bad state among a
    chunk's ``states`` (k, nstate), the states after steps ``start .. start+k-1``: non-finite,
    a clock that stopped (MuJoCo reset the data) or a formation error beyond
    ``plant.max_formation_error_m``."""
    k = states.shape[0]
    dt = plant.timestep_s
    layout = plant.state_layout
    expect_t = (start + 1 + np.arange(k)) * dt
    q = states[:, layout.qpos]
    finite = np.isfinite(states).all(axis=1)
    # MuJoCo resets the data on a huge/NaN acceleration: time stops advancing then
    clock_ok = np.abs(states[:, layout.time] - expect_t) <= 1e-6 * dt + 1e-9 * expect_t
    with np.errstate(invalid="ignore", over="ignore"):
        err = formation_error_m(plant.geometry, q)
    limit = plant.cfg.plant.max_formation_error_m
    bad_err = ~(err <= limit).all(axis=1)
    bad = ~finite | ~clock_ok | bad_err
    if not bad.any():
        return
    i = int(np.argmax(bad))
    t_s = (start + 1 + i) * dt
    if finite[i] and clock_ok[i]:
        robot = int(np.argmax(err[i]))
        what = (
            f"robot {robot} formation error {err[i, robot]:.3g} m exceeds "
            f"plant.max_formation_error_m={limit:g}"
        )
    else:
        bad_rows = ~np.isfinite(q[i, ROBOT_DOF0:].reshape(-1, 2)).all(axis=1)
        robot = int(np.argmax(bad_rows)) if bad_rows.any() else int(np.argmax(err[i - 1]))
        what = f"state turned non-finite (MuJoCo instability) near robot {robot}"
    raise plant.diverged(t_s, what)


def trace_of_states(
    plant: Plant, samples: np.ndarray, force: np.ndarray, stride: int
) -> PlantTrace:
    """The trace of full-physics state samples (T, nstate) taken every ``stride`` steps and the
    force (T, N, 2) acting during the step that starts at each."""
    nr, layout = plant.n_robots, plant.state_layout
    t_count = samples.shape[0]
    q = samples[:, layout.qpos]
    v = samples[:, layout.qvel]
    robot_pos = q[:, ROBOT_DOF0:].reshape(t_count, nr, 2)
    robot_vel = v[:, ROBOT_DOF0:].reshape(t_count, nr, 2)
    x_att, v_att = attachment_kinematics(plant.geometry, q, v)
    return PlantTrace(
        time_s=np.arange(t_count) * (stride * plant.timestep_s),
        payload_pose=q[:, :3].copy(),
        payload_vel=v[:, :3].copy(),
        robot_pos_m=robot_pos.copy(),
        robot_vel_m_s=robot_vel.copy(),
        force_n=force,
        pos_err_m=robot_pos - x_att,
        vel_err_m_s=robot_vel - v_att,
    )


class ActuatorRun(PlantRun):
    """``coupling = "actuators"``: ``mujoco.rollout`` chunks of at most ``plant.chunk_s``, all
    states kept per chunk and checked by :func:`check_states`."""

    def __init__(self, plant: Plant, stride: int) -> None:
        super().__init__(plant, stride)
        n, nr = plant.n_steps, plant.n_robots
        t_count = -(-n // stride)
        self._samples = np.empty((t_count, plant.state_layout.size))
        self._force = np.empty((t_count, nr, 2))
        self._s0 = plant.initial_state[None, :]
        self._chunk = stride * max(1, int(round(plant.chunk_s / (stride * plant.timestep_s))))
        self._j0 = 0

    @property
    def qpos(self) -> np.ndarray:
        """(3 + 2N,) the current positions (payload x, y, yaw, then robot x, y)."""
        return self._s0[0, self.plant.state_layout.qpos]

    @property
    def qvel(self) -> np.ndarray:
        """(3 + 2N,) the current velocities, in the layout of :attr:`qpos`."""
        return self._s0[0, self.plant.state_layout.qvel]

    def _advance(self, u: np.ndarray) -> None:
        for start in range(0, u.shape[0], self._chunk):
            self._run_chunk(u[start : start + self._chunk])

    def _run_chunk(self, u: np.ndarray) -> None:
        p, m = self.plant, self.plant.model
        k, nr, stride = u.shape[0], p.n_robots, self.stride
        ctrl = np.zeros((1, k, m.nu))
        st, sd = np.empty((1, k, p.state_layout.size)), np.empty((1, k, m.nsensordata))
        np.multiply(u.reshape(k, 2 * nr), p.geometry.prop_per_robot_n, out=ctrl[0, :, : 2 * nr])
        p.rollout(self._s0, ctrl, st, sd)
        check_states(p, st[0], self.steps_done)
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
        return trace_of_states(self.plant, self._samples, self._force, self.stride)
