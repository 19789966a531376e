"""The team's geometry and the kinematics of its state: what the rest of carrynet reads of
the plant without MuJoCo (``docs/model.md`` §6, [A1]-[A3], [A10]).

:func:`geometry` derives the attachment offsets, masses and gains of a team size from the
plant parameters; :func:`formation_error_m`, :func:`attachment_kinematics` and
:func:`own_attachment` evaluate the attachment points of a state in the ``qpos`` / ``qvel``
layout of :mod:`carrynet.physics.model` (payload x, y, yaw, then robot x, y). NumPy only, so
that a communication-only run (``carrynet.cosim``) never imports MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from carrynet.config import PlantConfig

#: Index of the first robot DOF in qpos/qvel.
ROBOT_DOF0 = 3


@dataclass(frozen=True)
class Geometry:
    """Derived team geometry for one team size (all SI).

    ``attach_b_m``: (N, 2) body-frame attachment offsets ``r_i^b``; robot i sits at angle
    ``45 deg + i * 360 deg / N`` on a circle of radius ``attach_radius_m`` (counter-clockwise,
    robot 0 at (+0.4, +0.4) for N=4).
    """

    n_robots: int
    attach_b_m: np.ndarray
    attach_radius_m: float
    box_side_m: float
    box_height_m: float
    box_mass_kg: float
    box_yaw_inertia_kg_m2: float
    robot_mass_kg: float
    prop_total_n: float
    prop_per_robot_n: float
    kp_n_per_m: float
    kd_n_s_per_m: float
    kpsi_n_m_per_rad: float
    drag_n_s_per_m_kg: float

    @property
    def total_mass_kg(self) -> float:
        """Payload plus robots."""
        return self.box_mass_kg + self.n_robots * self.robot_mass_kg

    @property
    def box_drag_n_s_per_m(self) -> float:
        """Joint damping on each payload slide: ``c * m_box`` [A3]."""
        return self.drag_n_s_per_m_kg * self.box_mass_kg

    @property
    def robot_drag_n_s_per_m(self) -> float:
        """Joint damping on each robot slide: ``c * m_r`` [A3]."""
        return self.drag_n_s_per_m_kg * self.robot_mass_kg

    @property
    def cruise_speed_m_s(self) -> float:
        """Steady speed under the full propulsion along one direction:
        ``K_prop,total / (c * (m_box + N m_r))`` (0.5 m/s at N=4)."""
        if self.drag_n_s_per_m_kg == 0.0:
            return math.inf
        return self.prop_total_n / (self.drag_n_s_per_m_kg * self.total_mass_kg)

    @property
    def drag_time_constant_s(self) -> float:
        """Time constant of the rigid-team speed response, ``1 / c`` (1/6 s)."""
        return math.inf if self.drag_n_s_per_m_kg == 0.0 else 1.0 / self.drag_n_s_per_m_kg


def attach_radius_m(plant: PlantConfig, n_robots: int) -> float:
    """``r(N) = max(r4, spacing / (2 sin(pi/N)))`` with ``r4 = sqrt(2) * attach_offset``."""
    r4 = math.sqrt(2.0) * plant.attach_offset_m
    if n_robots <= 4:
        return r4
    return max(r4, plant.robot_spacing_m / (2.0 * math.sin(math.pi / n_robots)))


def geometry(plant: PlantConfig, n_robots: int) -> Geometry:
    """Team geometry for ``n_robots`` ([A1]; the paper's §IV scaling, ``docs/model.md`` §6)."""
    if n_robots < 2:
        raise ValueError(f"n_robots must be at least 2, got {n_robots}")
    r4 = math.sqrt(2.0) * plant.attach_offset_m
    radius = attach_radius_m(plant, n_robots)
    angles = math.pi / 4.0 + 2.0 * math.pi * np.arange(n_robots) / n_robots
    attach = radius * np.column_stack([np.cos(angles), np.sin(angles)])
    if n_robots == 4 and radius == r4:
        # exactly the square corners (+-a, +-a), free of cos/sin rounding
        a = plant.attach_offset_m
        attach = np.array([[a, a], [-a, a], [-a, -a], [a, -a]])
    side = plant.box_side_m * radius / r4
    mass = plant.box_density_kg_m3 * side * side * plant.box_height_m
    mass4 = plant.box_density_kg_m3 * plant.box_side_m**2 * plant.box_height_m
    prop_total = plant.kprop_n * mass / mass4
    attach.setflags(write=False)
    return Geometry(
        n_robots=n_robots,
        attach_b_m=attach,
        attach_radius_m=radius,
        box_side_m=side,
        box_height_m=plant.box_height_m,
        box_mass_kg=mass,
        box_yaw_inertia_kg_m2=mass * (side * side + side * side) / 12.0,
        robot_mass_kg=plant.robot_mass_kg,
        prop_total_n=prop_total,
        prop_per_robot_n=prop_total / n_robots,
        kp_n_per_m=plant.kp_n_per_m,
        kd_n_s_per_m=plant.kd_n_s_per_m,
        kpsi_n_m_per_rad=plant.kpsi_n_m_per_rad,
        drag_n_s_per_m_kg=plant.drag_n_s_per_m_kg,
    )


def formation_error_m(geo: Geometry, qpos: np.ndarray) -> np.ndarray:
    """``|x_i - x_i^des|`` for qpos (k, 3 + 2N): (k, N) m (the guard's cheap form)."""
    psi = qpos[:, 2:3]
    c, s = np.cos(psi), np.sin(psi)
    rx, ry = geo.attach_b_m[:, 0], geo.attach_b_m[:, 1]
    dx = qpos[:, ROBOT_DOF0::2] - qpos[:, 0:1] - c * rx + s * ry
    dy = qpos[:, ROBOT_DOF0 + 1 :: 2] - qpos[:, 1:2] - s * rx - c * ry
    return np.sqrt(dx * dx + dy * dy)


def attachment_kinematics(
    geo: Geometry, qpos: np.ndarray, qvel: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World attachment points and their material velocities, vectorised.

    qpos, qvel: (..., 3 + 2N). Returns ``x_att = p_b + R(psi) r_i^b`` and
    ``v_att = v_b + psi_dot z x R(psi) r_i^b``, each (..., N, 2).
    """
    psi = qpos[..., 2]
    c, s = np.cos(psi)[..., None], np.sin(psi)[..., None]
    rx, ry = geo.attach_b_m[:, 0], geo.attach_b_m[:, 1]
    wx = c * rx - s * ry  # (..., N): R(psi) r_i^b
    wy = s * rx + c * ry
    x_att = np.stack([qpos[..., 0:1] + wx, qpos[..., 1:2] + wy], axis=-1)
    w = qvel[..., 2:3]
    v_att = np.stack([qvel[..., 0:1] - w * wy, qvel[..., 1:2] + w * wx], axis=-1)
    return x_att, v_att


def own_attachment(
    geo: Geometry, pose: np.ndarray, vel: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each robot's own attachment point and its velocity for a payload state per robot:
    pose ``(..., N, 3)`` (x, y, psi of the payload as robot ``i`` sees it) and vel ``(..., N, 3)``.
    Returns ``x_att, v_att`` ``(..., N, 2)``: robot ``i``'s entries of
    :func:`attachment_kinematics` for its own payload state, in O(N) instead of O(N^2)."""
    psi = pose[..., 2]
    c, s = np.cos(psi), np.sin(psi)
    rx, ry = geo.attach_b_m[:, 0], geo.attach_b_m[:, 1]
    wx = c * rx - s * ry
    wy = s * rx + c * ry
    x_att = np.stack([pose[..., 0] + wx, pose[..., 1] + wy], axis=-1)
    w = vel[..., 2]
    v_att = np.stack([vel[..., 0] - w * wy, vel[..., 1] + w * wx], axis=-1)
    return x_att, v_att
