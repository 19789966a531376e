"""Geometry and the compiled MuJoCo model, with hand-derived numbers."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from carrynet.config import PlantConfig
from carrynet.physics.model import build_model, geometry

P = PlantConfig()

# Hand-derived (defaults: offset 0.4, spacing 0.8, side 1.0, h 0.1, rho 200, m_r 5, c 6/kg):
#   r4 = 0.4 sqrt(2) = 0.565685; r(N) = max(r4, 0.8 / (2 sin(pi/N)))
#   N=8:  0.8 / (2 * 0.382683) = 1.045250;  N=12: 0.8 / (2 * 0.258819) = 1.545482
#   side = r / r4: 1, 1.847759, 2.732051;  m_box = 200 * 0.1 * side^2: 20, 68.284, 149.282 kg
#   K_prop,total = 120 * m_box / 20: 120, 409.706, 895.692 N
#   cruise = K_prop,total / (6 (m_box + 5 N)): 120/240 = 0.5, 409.706/649.706 = 0.630602,
#            895.692/1255.692 = 0.713306 m/s
EXPECTED = {
    4: (0.565685, 1.0, 20.0, 120.0, 0.5),
    8: (1.045250, 1.847759, 68.2843, 409.706, 0.630602),
    12: (1.545482, 2.732051, 149.2820, 895.692, 0.713306),
}


@pytest.mark.parametrize("n", [4, 8, 12])
def test_geometry_numbers(n: int) -> None:
    radius, side, mass, prop, cruise = EXPECTED[n]
    g = geometry(P, n)
    assert g.attach_radius_m == pytest.approx(radius, abs=1e-6)
    assert g.box_side_m == pytest.approx(side, abs=1e-6)
    assert g.box_mass_kg == pytest.approx(mass, abs=1e-3)
    assert g.prop_total_n == pytest.approx(prop, abs=1e-3)
    assert g.prop_per_robot_n == pytest.approx(prop / n, abs=1e-3)
    assert g.cruise_speed_m_s == pytest.approx(cruise, abs=1e-5)
    assert g.drag_time_constant_s == pytest.approx(1.0 / 6.0)
    assert g.attach_b_m.shape == (n, 2)
    np.testing.assert_allclose(np.linalg.norm(g.attach_b_m, axis=1), radius, atol=1e-6)
    # neighbouring robots at least robot_spacing_m apart (exactly 0.8 m for N > 4)
    chord = np.linalg.norm(g.attach_b_m - np.roll(g.attach_b_m, -1, axis=0), axis=1)
    assert chord.min() >= 0.8 - 1e-9
    # counter-clockwise from 45 degrees
    ang = math.pi / 4 + 2 * math.pi * np.arange(n) / n
    expect = radius * np.column_stack([np.cos(ang), np.sin(ang)])
    np.testing.assert_allclose(g.attach_b_m, expect, atol=1e-6)


def test_n4_is_the_square_corners() -> None:
    g = geometry(P, 4)
    np.testing.assert_array_equal(
        g.attach_b_m, [[0.4, 0.4], [-0.4, 0.4], [-0.4, -0.4], [0.4, -0.4]]
    )
    assert g.prop_per_robot_n == 30.0  # 120 N / 4
    assert g.box_drag_n_s_per_m == pytest.approx(120.0)  # 6 * 20 kg
    assert g.robot_drag_n_s_per_m == pytest.approx(30.0)  # 6 * 5 kg
    # yaw inertia of a 1 m x 1 m 20 kg box: 20 * (1 + 1) / 12 = 3.3333 kg m^2
    assert g.box_yaw_inertia_kg_m2 == pytest.approx(10.0 / 3.0)


@pytest.mark.parametrize("n", [4, 8, 12])
def test_compiled_model(n: int) -> None:
    g = geometry(P, n)
    m = build_model(P, n, coupling="actuators")
    assert (m.nq, m.nv, m.nu, m.nsensordata) == (3 + 2 * n, 3 + 2 * n, 4 * n + 1, 2 * n)
    np.testing.assert_allclose(m.body_mass[1:], [g.box_mass_kg] + [5.0] * n)
    assert m.body_inertia[1, 2] == pytest.approx(g.box_yaw_inertia_kg_m2)
    damping = [6 * g.box_mass_kg] * 2 + [0.0] + [30.0] * (2 * n)
    np.testing.assert_allclose(m.dof_damping, damping)
    assert not m.geom_contype.any() and not m.geom_conaffinity.any()
    # qpos is in world coordinates: robots start at their attachment points
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.qpos[3:].reshape(n, 2), g.attach_b_m, atol=1e-15)
    robot_sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"robot{i}") for i in range(n)]
    np.testing.assert_allclose(d.site_xpos[robot_sites, :2], g.attach_b_m, atol=1e-15)
    # moving qpos moves the body by the same amount in world coordinates
    d.qpos[0], d.qpos[3] = 1.5, g.attach_b_m[0, 0] + 2.0
    mujoco.mj_forward(m, d)
    assert d.xpos[1, 0] == pytest.approx(1.5)
    assert d.site_xpos[robot_sites[0], 0] == pytest.approx(g.attach_b_m[0, 0] + 2.0)
    assert d.ncon == 0


def test_bare_model_has_no_actuators() -> None:
    m = build_model(P, 4, actuators=False)
    assert m.nu == 0 and m.nsensordata == 0 and m.nv == 11 and m.nuserdata == 0


def test_callback_model_is_the_bare_model_with_userdata() -> None:
    """The callback's model: the same bodies, joints, masses and damping, no actuators."""
    assert P.coupling == "callback"
    bare, cb = build_model(P, 12, actuators=False), build_model(P, 12)
    assert cb.nu == 0 and cb.nsensordata == 0 and cb.nuserdata == 2
    for name in ("body_mass", "body_inertia", "dof_damping", "qpos0", "jnt_type", "opt.timestep"):
        obj_b, obj_c = bare, cb
        for part in name.split(".")[:-1]:
            obj_b, obj_c = getattr(obj_b, part), getattr(obj_c, part)
        leaf = name.split(".")[-1]
        np.testing.assert_array_equal(getattr(obj_b, leaf), getattr(obj_c, leaf))
    with pytest.raises(ValueError, match="coupling must be"):
        build_model(P, 4, coupling="tendons")


def test_visual_false_keeps_the_dynamics() -> None:
    """Without light, geoms and sites the model has the same bodies, joints and damping (the
    benchmark's floor, and the callback plant's model); the actuators keep their sites."""
    full = build_model(P, 4, actuators=False)
    bare = build_model(P, 4, actuators=False, visual=False)
    assert bare.ngeom == 0 and bare.nsite == 0 and bare.nlight == 0 and full.ngeom == 6
    np.testing.assert_array_equal(full.body_mass, bare.body_mass)
    np.testing.assert_array_equal(full.dof_damping, bare.dof_damping)
    act = build_model(P, 4, coupling="actuators", visual=False)
    assert act.ngeom == 0 and act.nsite == 8 and act.nu == 17
    rng = np.random.default_rng(0)
    datas = [mujoco.MjData(m) for m in (full, bare)]
    for _ in range(50):
        f = rng.normal(size=full.nv)
        for m, d in zip((full, bare), datas, strict=True):
            d.qfrc_applied[:] = f
            mujoco.mj_step(m, d)
    np.testing.assert_array_equal(datas[0].qpos, datas[1].qpos)
