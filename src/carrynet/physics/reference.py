"""Plain per-robot Python reference of the plant, for tests and the benchmark.

Same bodies, joints and drag as :func:`carrynet.physics.model.build_model`, but no actuators or
sensors: every step a Python loop over robots evaluates the force law of ``docs/model.md`` §6
([A10]) from ``qpos`` and ``qvel`` and writes the forces into ``qfrc_applied`` before ``mj_step``::

    x_att,i = p_b + R(psi) r_i^b
    v_att,i = v_b + psi_dot z x R(psi) r_i^b
    F_spring,i = -K_p (x_i - x_att,i) - K_d (v_i - v_att,i)
    F_i = F_spring,i + (K_prop,total / N) u_i                  on robot i
    payload: force -sum F_spring,i, torque sum (R r_i^b) x (-F_spring,i) - K_psi psi - K_d psi_dot

It is deliberately slow and obvious; :class:`carrynet.physics.plant.Plant` must agree with it.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from carrynet.config import PlantConfig
from carrynet.physics.geometry import ROBOT_DOF0, Geometry, geometry
from carrynet.physics.model import build_model


def reference_forces(
    geo: Geometry, qpos: np.ndarray, qvel: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Forces of the plant at one state, robot by robot.

    geo: team geometry; qpos, qvel: (3 + 2N,) world-frame state; u: (N, 2) unit commands.
    Returns ``(robot_force_n (N, 2), payload_force_n (2,), payload_torque_n_m)``: the total
    force ``F_i`` on each robot (spring-damper + propulsion), the force on the payload (sum of
    the spring reactions) and the yaw torque on the payload (reaction torques about its centre
    plus the yaw spring-damper).
    """
    px, py, psi = float(qpos[0]), float(qpos[1]), float(qpos[2])
    vx, vy, w = float(qvel[0]), float(qvel[1]), float(qvel[2])
    c, s = math.cos(psi), math.sin(psi)
    kp, kd = geo.kp_n_per_m, geo.kd_n_s_per_m
    robot_force = np.zeros((geo.n_robots, 2))
    payload_force = np.zeros(2)
    torque = -geo.kpsi_n_m_per_rad * psi - kd * w
    for i in range(geo.n_robots):
        rbx, rby = float(geo.attach_b_m[i, 0]), float(geo.attach_b_m[i, 1])
        rx = c * rbx - s * rby  # R(psi) r_i^b
        ry = s * rbx + c * rby
        xi, yi = float(qpos[ROBOT_DOF0 + 2 * i]), float(qpos[ROBOT_DOF0 + 2 * i + 1])
        vxi, vyi = float(qvel[ROBOT_DOF0 + 2 * i]), float(qvel[ROBOT_DOF0 + 2 * i + 1])
        fx = -kp * (xi - (px + rx)) - kd * (vxi - (vx - w * ry))
        fy = -kp * (yi - (py + ry)) - kd * (vyi - (vy + w * rx))
        robot_force[i, 0] = fx + geo.prop_per_robot_n * float(u[i, 0])
        robot_force[i, 1] = fy + geo.prop_per_robot_n * float(u[i, 1])
        payload_force[0] -= fx
        payload_force[1] -= fy
        torque += rx * (-fy) - ry * (-fx)
    return robot_force, payload_force, torque


class ReferencePlant:
    """Slow plant: bare model + Python forces via ``qfrc_applied`` every step."""

    def __init__(self, plant: PlantConfig, n_robots: int) -> None:
        self.geometry = geometry(plant, n_robots)
        self.model = build_model(plant, n_robots, actuators=False)
        self.data = mujoco.MjData(self.model)
        self.timestep_s = float(self.model.opt.timestep)

    def reset(self) -> None:
        mujoco.mj_resetData(self.model, self.data)

    def step(self, u: np.ndarray) -> None:
        """One physics step with commands u (N, 2)."""
        d = self.data
        robot_force, payload_force, torque = reference_forces(self.geometry, d.qpos, d.qvel, u)
        d.qfrc_applied[0:2] = payload_force
        d.qfrc_applied[2] = torque
        d.qfrc_applied[ROBOT_DOF0:] = robot_force.ravel()
        mujoco.mj_step(self.model, d)

    def run(self, u_steps: np.ndarray, stride: int = 1) -> dict[str, np.ndarray]:
        """Reset, then step through u_steps (n, N, 2). Returns every stride-th state before
        its step: ``time_s`` (T,), ``qpos`` (T, nq), ``qvel`` (T, nv), ``force_n`` (T, N, 2)."""
        self.reset()
        n = u_steps.shape[0]
        t_count = -(-n // stride)
        nq, nv = self.model.nq, self.model.nv
        out = {
            "time_s": np.zeros(t_count),
            "qpos": np.zeros((t_count, nq)),
            "qvel": np.zeros((t_count, nv)),
            "force_n": np.zeros((t_count, self.geometry.n_robots, 2)),
        }
        d = self.data
        for k in range(n):
            if k % stride == 0:
                j = k // stride
                out["time_s"][j] = k * self.timestep_s
                out["qpos"][j] = d.qpos
                out["qvel"][j] = d.qvel
                out["force_n"][j] = reference_forces(self.geometry, d.qpos, d.qvel, u_steps[k])[0]
            self.step(u_steps[k])
        return out
