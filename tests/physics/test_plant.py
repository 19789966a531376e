"""The fast plant against the plain reference, physics laws, and the episode-level behaviour."""

from __future__ import annotations

import os
import pickle

import mujoco
import numpy as np
import pytest

from carrynet.config import MissionConfig, PlantConfig, RunConfig, SimConfig
from carrynet.physics.model import build_model, geometry
from carrynet.physics.plant import (
    Plant,
    PlantDiverged,
    delayed_commands,
    mission_commands,
    state_offsets,
)
from carrynet.physics.reference import ReferencePlant, reference_forces

P = PlantConfig()


def _cfg(n_segments: int = 1, segment_s: float = 2.0, n_robots: int = 4, **plant) -> RunConfig:
    return RunConfig(
        n_robots=n_robots,
        mission=MissionConfig(n_segments=n_segments, segment_s=segment_s),
        plant=PlantConfig(**plant),
    )


def _random_state(rng: np.random.Generator, n: int, m: mujoco.MjModel, d: mujoco.MjData) -> None:
    g = geometry(P, n)
    d.qpos[:3] = rng.uniform(-2, 2, 2).tolist() + [rng.uniform(-np.pi, np.pi)]
    c, s = np.cos(d.qpos[2]), np.sin(d.qpos[2])
    att = d.qpos[:2] + g.attach_b_m @ np.array([[c, s], [-s, c]])
    d.qpos[3:] = (att + rng.normal(0, 0.01, (n, 2))).ravel()
    d.qvel[:] = rng.normal(0, 0.5, m.nv)


@pytest.mark.parametrize("n", [4, 8])
def test_native_forces_equal_reference(n: int) -> None:
    """MuJoCo actuator/sensor forces equal the plain formulas at random states."""
    rng = np.random.default_rng(1)
    g = geometry(P, n)
    m = build_model(P, n, coupling="actuators")
    d = mujoco.MjData(m)
    for _ in range(20):
        _random_state(rng, n, m, d)
        u = rng.normal(size=(n, 2))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        d.ctrl[: 2 * n] = g.prop_per_robot_n * u.ravel()
        mujoco.mj_forward(m, d)
        f_robot, f_payload, tau = reference_forces(g, d.qpos, d.qvel, u)
        scale = np.abs(f_robot).max()  # forces of order 100-1000 N
        np.testing.assert_allclose(d.sensordata.reshape(n, 2), f_robot, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(d.qfrc_actuator[3:].reshape(n, 2), f_robot, atol=1e-9 * scale)
        np.testing.assert_allclose(d.qfrc_actuator[:2], f_payload, atol=1e-9 * scale)
        assert d.qfrc_actuator[2] == pytest.approx(tau, abs=1e-9 * scale)


def test_newtons_third_law() -> None:
    """Spring-damper forces on robots and payload sum to zero; about the origin the torques
    balance up to the couple sum_i dx_i x F_i of the damper (zero for the pure spring)."""
    n = 4
    rng = np.random.default_rng(2)
    for kd in (1e3, 0.0):
        plant = PlantConfig(kd_n_s_per_m=kd, coupling="actuators")
        m = build_model(plant, n)
        d = mujoco.MjData(m)
        yaw = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "yaw")
        for _ in range(10):
            _random_state(rng, n, m, d)
            d.ctrl[:] = 0.0  # no propulsion: only the internal element
            mujoco.mj_forward(m, d)
            f_robot = d.qfrc_actuator[3:].reshape(n, 2)
            f_payload = d.qfrc_actuator[:2]
            tau_spring = d.qfrc_actuator[2] - d.actuator_force[yaw]  # without the yaw controller
            np.testing.assert_allclose(f_robot.sum(0) + f_payload, 0.0, atol=1e-9)
            x = d.qpos[3:].reshape(n, 2)
            p = d.qpos[:2]
            cross = lambda a, b: a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]  # noqa: E731
            torque_origin = cross(x, f_robot).sum() + cross(p, f_payload) + tau_spring
            c, s = np.cos(d.qpos[2]), np.sin(d.qpos[2])
            dx = x - (p + geometry(plant, n).attach_b_m @ np.array([[c, s], [-s, c]]))
            couple = cross(dx, f_robot).sum()
            assert torque_origin == pytest.approx(couple, abs=1e-9)
            if kd == 0.0:
                assert abs(torque_origin) < 1e-9


@pytest.mark.parametrize("coupling", ["callback", "actuators"])
def test_trajectory_matches_reference(coupling: str) -> None:
    """2 s of Plant vs the plain Python reference (one follower 0.5 s stale).

    Not bitwise: MuJoCo sums the actuator forces in another order and rotates by the
    quaternion-derived matrix, not cos/sin; the callback adds its forces to the passive ones
    (the reference uses ``qfrc_applied``). The states differ by rounding (~1e-15 m) that
    the dynamics do not amplify; 1e-10 m / 1e-8 m/s bound it with a wide margin."""
    cfg = _cfg(n_segments=2, segment_s=1.0, coupling=coupling)
    plant = Plant(cfg)
    u = delayed_commands(mission_commands(cfg), robot=2, lag_steps=500)
    tr = plant.simulate(u)
    ref = ReferencePlant(cfg.plant, cfg.n_robots).run(u, stride=plant.stride())
    np.testing.assert_allclose(tr.time_s, ref["time_s"], atol=1e-12)
    np.testing.assert_allclose(tr.payload_pose, ref["qpos"][:, :3], rtol=0, atol=1e-10)
    np.testing.assert_allclose(
        tr.robot_pos_m.reshape(len(tr.time_s), -1), ref["qpos"][:, 3:], rtol=0, atol=1e-10
    )
    np.testing.assert_allclose(tr.payload_vel, ref["qvel"][:, :3], rtol=0, atol=1e-8)
    np.testing.assert_allclose(tr.force_n, ref["force_n"], rtol=0, atol=1e-6)


@pytest.mark.parametrize("coupling", ["callback", "actuators"])
def test_trace_layout_and_forces(coupling: str) -> None:
    cfg = _cfg(n_segments=1, segment_s=1.0, coupling=coupling)
    plant = Plant(cfg)
    u = mission_commands(cfg)
    tr = plant.simulate(u)
    t_count = 100  # 1 s at trace_dt 0.01 s: samples at 0, 0.01, ..., 0.99
    assert plant.n_steps == 1000 and plant.stride() == 10
    assert tr.time_s.shape == (t_count,) and tr.time_s[0] == 0.0
    np.testing.assert_allclose(tr.time_s, np.arange(t_count) * 0.01, atol=1e-15)
    assert tr.payload_pose.shape == tr.payload_vel.shape == (t_count, 3)
    for a in (tr.robot_pos_m, tr.robot_vel_m_s, tr.force_n, tr.pos_err_m, tr.vel_err_m_s):
        assert a.shape == (t_count, 4, 2)
    # the sensor force equals the force law evaluated from the sampled state and its command
    expect = -2e4 * tr.pos_err_m - 1e3 * tr.vel_err_m_s + 30.0 * u[::10]
    np.testing.assert_allclose(tr.force_n, expect, atol=1e-9)
    np.testing.assert_array_equal(tr.pos_err_m[0], 0.0)
    # coarser trace stride
    tr5 = plant.simulate(u, trace_dt_s=0.05)
    np.testing.assert_array_equal(tr5.payload_pose, tr.payload_pose[::5])


def test_state_offsets_match_mj_set_state() -> None:
    m = build_model(P, 4)
    d = mujoco.MjData(m)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    off = state_offsets(m)
    state = np.zeros(mujoco.mj_stateSize(m, spec))
    state[off["time"]] = 1.25
    state[off["qpos"] : off["qpos"] + m.nq] = np.arange(m.nq) + 10.0
    state[off["qvel"] : off["qvel"] + m.nv] = np.arange(m.nv) + 100.0
    mujoco.mj_setState(m, d, state, spec)
    assert d.time == 1.25
    np.testing.assert_array_equal(d.qpos, np.arange(m.nq) + 10.0)
    np.testing.assert_array_equal(d.qvel, np.arange(m.nv) + 100.0)


def test_payload_follows_the_square_mission() -> None:
    """Each 10 s segment the payload settles to the cruise speed along u_d.

    Cruise speed at N=4: all propulsion 120 N against drag 6 N s/(m kg) on 20 + 4*5 = 40 kg:
    v = 120 / (6 * 40) = 0.5 m/s, time constant 1/6 s (settled to 1e-3 well inside 2 s)."""
    cfg = _cfg(n_segments=3, segment_s=10.0)
    plant = Plant(cfg)
    tr = plant.simulate(mission_commands(cfg))
    directions = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0)]
    for k, direction in enumerate(directions):
        seg = (tr.time_s >= 10.0 * k + 2.0) & (tr.time_s < 10.0 * (k + 1))
        want = np.broadcast_to(0.5 * np.array(direction), (seg.sum(), 2))
        np.testing.assert_allclose(tr.payload_vel[seg, :2], want, atol=1e-3)
        end = np.searchsorted(tr.time_s, 10.0 * (k + 1)) - 1
        np.testing.assert_allclose(tr.payload_vel[end, :2], 0.5 * np.array(direction), atol=1e-9)
    np.testing.assert_allclose(tr.payload_pose[:, 2], 0.0, atol=1e-12)  # symmetric: no yaw


def test_formation_error_bounded() -> None:
    """Normal run: steady |dx| = robot drag share / K_p = (30 - 6*5*0.5) N / 2e4 = 0.75 mm.
    A follower on a 0.5 s stale command stays within a few mm."""
    cfg = _cfg(n_segments=3, segment_s=4.0)
    plant = Plant(cfg)
    u = mission_commands(cfg)
    err = np.linalg.norm(plant.simulate(u).pos_err_m, axis=-1)
    assert err.max() < 1e-3
    assert err[-1] == pytest.approx(7.5e-4, rel=1e-3)
    err_lag = np.linalg.norm(plant.simulate(delayed_commands(u, 1, 500)).pos_err_m, axis=-1)
    assert err_lag.max() < 5e-3
    assert err_lag.max() > err.max()


@pytest.mark.parametrize("coupling", ["callback", "actuators"])
def test_same_input_same_trace(coupling: str) -> None:
    cfg = _cfg(n_segments=2, segment_s=1.5, coupling=coupling)
    u = delayed_commands(mission_commands(cfg), 3, 120)
    a = Plant(cfg).simulate(u)
    plant = Plant(cfg)
    plant.simulate(np.zeros_like(u))  # a previous episode must not leak into the next
    b = plant.simulate(u)
    c = pickle.loads(pickle.dumps(plant)).simulate(u)
    for name in a.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        np.testing.assert_array_equal(getattr(a, name), getattr(c, name))


@pytest.mark.parametrize("coupling", ["callback", "actuators"])
def test_divergence_guard_fires_on_large_timestep(tmp_path, monkeypatch, capfd, coupling) -> None:
    monkeypatch.chdir(tmp_path)
    cfg = RunConfig(
        mission=MissionConfig(n_segments=1, segment_s=2.0),
        plant=PlantConfig(timestep_s=0.02, coupling=coupling),
        sim=SimConfig(trace_dt_s=0.02),
    )
    with pytest.raises(PlantDiverged) as info:
        Plant(cfg).simulate(mission_commands(cfg))
    msg = str(info.value)
    assert "\n" not in msg
    assert "t=0.080 s" in msg and "robot 0" in msg and "timestep_s=0.02" in msg
    # MuJoCo's own instability warning is captured: no MUJOCO_LOG.TXT, nothing printed
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    out, err = capfd.readouterr()
    assert "WARNING" not in out + err


def test_bad_input_shape() -> None:
    plant = Plant(_cfg())
    with pytest.raises(ValueError, match="u_steps must have shape"):
        plant.simulate(np.zeros((10, 4, 2)))


FULL = os.environ.get("CARRYNET_FULL") == "1"
# The long form (docs/model.md section 6: 40 s, four segments, N = 4, 8, 12) runs with
# CARRYNET_FULL=1; CI runs the reduced form (10 s, two segments, N = 4).
CONVERGENCE_CASES = [(4, 4, 10.0), (8, 4, 10.0), (12, 4, 10.0)] if FULL else [(4, 2, 5.0)]


@pytest.mark.slow
@pytest.mark.parametrize("n_robots, n_segments, segment_s", CONVERGENCE_CASES)
def test_timestep_convergence(n_robots: int, n_segments: int, segment_s: float) -> None:
    """dt = 1 ms vs 0.5 ms with a stale follower: the payload paths agree to 1e-4 m
    (measured 2e-5 m over 10 s and 4.6e-5 to 6.6e-5 m over 40 s; first order, halves with dt)
    and V to 2 %."""
    traces = {}
    for dt in (1e-3, 5e-4):
        cfg = _cfg(n_segments=n_segments, segment_s=segment_s, n_robots=n_robots, timestep_s=dt)
        u = delayed_commands(mission_commands(cfg), 1, int(round(0.5 / dt)))
        traces[dt] = Plant(cfg).simulate(u)
    a, b = traces[1e-3], traces[5e-4]
    np.testing.assert_array_equal(a.time_s, b.time_s)
    assert np.abs(a.payload_pose[:, :2] - b.payload_pose[:, :2]).max() < 1e-4

    def v(tr):
        rel = tr.robot_vel_m_s - tr.payload_vel[:, None, :2]
        return (tr.pos_err_m**2).sum((1, 2)) + (rel**2).sum((1, 2))

    assert v(a).max() == pytest.approx(v(b).max(), rel=0.02)
    assert v(a).mean() == pytest.approx(v(b).mean(), rel=0.02)
