"""What a plant episode returns (:class:`PlantTrace`) and the error it raises when the plant
diverges (:class:`PlantDiverged`): the physics' results as the rest of carrynet reads them,
NumPy only (no MuJoCo), so that a communication-only run never imports the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from carrynet.errors import SimulationError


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
