"""The plant as a plant-reading policy sees it, as one float64 array for compiled code.

The co-simulation hands a policy that reads the plant a view of the plant at the start of the
window that holds the tick (:class:`PlantView`, all SI, world frame; also
``carrynet.cosim.PlantView``). Compiled
parts receive the same numbers as one flat array ``(7 + 6N,)``:

``[time_s, payload x, y, yaw, payload vx, vy, wz, robot positions (N, 2) row-major,
robot velocities (N, 2), formation errors |x_i - x_i^des| (N,), command ages (N,)]``.

The accessors below are plain functions (``@njit`` forms beside them) that both the compiled
closed loop and the plain one use.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from carrynet.net.lazyjit import njit


@dataclass(frozen=True)
class PlantView:
    """What a plant-reading policy sees: the plant at ``time_s`` (all SI, world frame).

    payload_pose: (3,) x m, y m, yaw rad; payload_vel: (3,); robot_pos_m, robot_vel_m_s:
    (N, 2); formation_error_m: (N,) ``|x_i - x_i^des|``; command_age_s: (N,) age of the
    command each robot applies (0 for the leader, inf before its first packet).
    """

    time_s: float
    payload_pose: np.ndarray
    payload_vel: np.ndarray
    robot_pos_m: np.ndarray
    robot_vel_m_s: np.ndarray
    formation_error_m: np.ndarray
    command_age_s: np.ndarray


#: Entries before the per-robot blocks.
HEAD = 7


def view_size(n_robots: int) -> int:
    """Length of the view array of ``n_robots``."""
    return HEAD + 6 * n_robots


def view_robots(view: np.ndarray) -> int:
    """Team size of a view array."""
    return (view.shape[0] - HEAD) // 6


def formation_errors(view: np.ndarray) -> np.ndarray:
    """``(N,)`` m: each robot's ``|x_i - x_i^des|``."""
    n = view_robots(view)
    return view[HEAD + 4 * n : HEAD + 5 * n]


def command_ages(view: np.ndarray) -> np.ndarray:
    """``(N,)`` s: the age of the command each robot applies (0 for the leader, inf before
    its first packet)."""
    n = view_robots(view)
    return view[HEAD + 5 * n : HEAD + 6 * n]


def pack_view(time_s: float, payload_pose: np.ndarray, payload_vel: np.ndarray,
              robot_pos_m: np.ndarray, robot_vel_m_s: np.ndarray, formation_error_m: np.ndarray,
              command_age_s: np.ndarray) -> np.ndarray:  # fmt: skip
    """The view array of these fields (shapes as :class:`carrynet.cosim.PlantView`)."""
    return np.concatenate(([time_s], payload_pose, payload_vel, np.ravel(robot_pos_m),
                           np.ravel(robot_vel_m_s), formation_error_m, command_age_s))  # fmt: skip


view_robots_nb = njit(cache=True)(view_robots)


@njit(cache=True)
def formation_errors_nb(view):
    n = view_robots_nb(view)
    return view[HEAD + 4 * n : HEAD + 5 * n]


@njit(cache=True)
def command_ages_nb(view):
    n = view_robots_nb(view)
    return view[HEAD + 5 * n : HEAD + 6 * n]
