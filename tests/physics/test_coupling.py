"""The two couplings (``plant.coupling``): the compiled callback against the site/refsite
actuators and the plain reference, and the callback's process-global installation."""

from __future__ import annotations

import re
import threading

import mujoco
import numpy as np
import pytest

from carrynet.config import MissionConfig, PlantConfig, RunConfig, SimConfig
from carrynet.metrics import control_metrics
from carrynet.physics import callback
from carrynet.physics.model import build_model, geometry
from carrynet.physics.plant import Plant, PlantDiverged, delayed_commands, mission_commands
from carrynet.physics.reference import reference_forces

COUPLINGS = ("callback", "actuators")


def _cfg(n_robots: int, n_segments: int, coupling: str, segment_s: float = 10.0, **plant):
    return RunConfig(
        n_robots=n_robots,
        mission=MissionConfig(n_segments=n_segments, segment_s=segment_s),
        plant=PlantConfig(coupling=coupling, **plant),
    )


def _stale_commands(cfg: RunConfig) -> np.ndarray:
    """Every follower on its own stale copy of the leader's command (lags 20 ms to 0.5 s), so
    the robots pull unevenly and the payload turns."""
    u = mission_commands(cfg)
    for i in range(1, cfg.n_robots):
        u = delayed_commands(u, i, 20 + (480 * i) // (cfg.n_robots - 1))
    return u


@pytest.mark.parametrize("n_robots", [4, 12])
def test_callback_equals_actuators_over_an_episode(n_robots: int) -> None:
    """200 s (20 segments) with stale followers: the two couplings apply the same law, so the
    traces agree to rounding (measured 1e-14 m; required 1e-4 m for the path and 1 % for the
    control metrics)."""
    traces, metrics = {}, {}
    for coupling in COUPLINGS:
        cfg = _cfg(n_robots, 20, coupling)
        traces[coupling] = tr = Plant(cfg).simulate(_stale_commands(cfg))
        metrics[coupling] = control_metrics(
            tr.time_s, tr.force_n, tr.pos_err_m, tr.vel_err_m_s, cfg
        )
    a, b = traces["callback"], traces["actuators"]
    np.testing.assert_array_equal(a.time_s, b.time_s)
    assert np.abs(a.payload_pose[:, 2]).max() > 1e-3  # the payload does turn
    path = np.abs(a.payload_pose[:, :2] - b.payload_pose[:, :2]).max()
    assert path < 1e-4
    assert path < 1e-9  # in fact equal up to rounding
    scale = np.abs(b.force_n).max()
    np.testing.assert_allclose(a.force_n, b.force_n, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(a.pos_err_m, b.pos_err_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.vel_err_m_s, b.vel_err_m_s, rtol=0, atol=1e-10)
    for key in ("J_imb_mean", "V_ss_mean", "V_peak_slope"):
        want, got = metrics["actuators"][key], metrics["callback"][key]
        assert got == pytest.approx(want, rel=0.01)
        assert got == pytest.approx(want, rel=1e-6)


def test_callback_forces_equal_reference() -> None:
    """At random states the callback adds exactly the force law to ``qfrc_passive``."""
    n = 6
    rng = np.random.default_rng(3)
    g = geometry(PlantConfig(), n)
    m = build_model(PlantConfig(), n)
    d = mujoco.MjData(m)
    ctx = callback.Context(g, 0.25, m.opt.timestep)
    for _ in range(20):
        d.qpos[:3] = [*rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi)]
        c, s = np.cos(d.qpos[2]), np.sin(d.qpos[2])
        att = d.qpos[:2] + g.attach_b_m @ np.array([[c, s], [-s, c]])
        d.qpos[3:] = (att + rng.normal(0, 0.01, (n, 2))).ravel()
        d.qvel[:] = rng.normal(0, 0.5, m.nv)
        d.time = 0.0
        u = rng.normal(size=(1, n, 2))
        ctx.set_commands(u, 0)
        with callback.attached(d, ctx):
            mujoco.mj_forward(m, d)
        f_robot, f_payload, tau = reference_forces(g, d.qpos, d.qvel, u[0])
        added = d.qfrc_passive + m.dof_damping * d.qvel  # without MuJoCo's own damping
        scale = np.abs(f_robot).max()
        np.testing.assert_allclose(added[3:].reshape(n, 2), f_robot, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(added[:2], f_payload, rtol=0, atol=1e-12 * scale)
        assert added[2] == pytest.approx(tau, abs=1e-12 * scale)
    assert ctx.violation() is None


def test_callback_leaves_other_data_alone_and_is_restored() -> None:
    """Installed, the callback does nothing to a model without the userdata slots, nor to a
    callback model whose data is not attached; afterwards the previous callback is back."""
    plant = PlantConfig()
    for m in (build_model(plant, 4, actuators=False), build_model(plant, 4)):
        d = mujoco.MjData(m)
        d.qvel[:] = 0.3
        d.qpos[3] += 0.01
        mujoco.mj_forward(m, d)
        want = d.qfrc_passive.copy()
        with callback.installed():
            mujoco.mj_forward(m, d)
        np.testing.assert_array_equal(d.qfrc_passive, want)

    seen = []

    def previous(m, d):  # a user's own (Python) passive callback
        seen.append(1)

    cfg = _cfg(4, 1, "callback", segment_s=0.5)
    plant = Plant(cfg)  # (MuJoCo's compiler cannot run a Python callback: set it after)
    mujoco.set_mjcb_passive(previous)
    try:
        plant.simulate(mission_commands(cfg))
        assert mujoco.get_mjcb_passive() is previous
        assert not seen  # replaced while the plant stepped
    finally:
        mujoco.set_mjcb_passive(None)
    assert mujoco.get_mjcb_passive() is None


def test_plants_simulate_concurrently_in_threads() -> None:
    """Several callback plants stepping at once in threads (the slot is reference-counted):
    each trace equals its sequential one."""
    cfgs = [_cfg(n, 1, "callback", segment_s=2.0) for n in (4, 5, 8, 12)]
    us = [_stale_commands(c) for c in cfgs]
    alone = [Plant(c).simulate(u) for c, u in zip(cfgs, us, strict=True)]
    out: list = [None] * len(cfgs)

    def run(i: int) -> None:
        out[i] = Plant(cfgs[i]).simulate(us[i])

    threads = [threading.Thread(target=run, args=(i,)) for i in range(len(cfgs))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(alone, out, strict=True):
        np.testing.assert_array_equal(a.payload_pose, b.payload_pose)
        np.testing.assert_array_equal(a.force_n, b.force_n)
    assert mujoco.get_mjcb_passive() is None


@pytest.mark.parametrize("coupling", COUPLINGS)
def test_windowed_steps_equal_one_call(coupling: str) -> None:
    """``PlantRun.step`` over trace-sized windows (the closed loop) gives the same trace, bit
    for bit, as one call; ``qpos``/``qvel`` follow the run."""
    cfg = _cfg(4, 1, coupling, segment_s=1.0)
    plant = Plant(cfg)
    u = _stale_commands(cfg)
    whole = plant.simulate(u)
    run = plant.start()
    for k0 in range(0, plant.n_steps, run.stride):
        run.step(u[k0 : k0 + run.stride])
        if k0 == 500:
            np.testing.assert_array_equal(run.qpos[:3], whole.payload_pose[51])
            np.testing.assert_array_equal(run.qvel[3:5], whole.robot_vel_m_s[51, 0])
    tr = run.finish()
    for name in tr.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(tr, name), getattr(whole, name))


def test_guard_on_mujoco_reset() -> None:
    """With the formation guard out of the way, an unstable step blows up until MuJoCo resets
    the data; both couplings give the same one-line message (same step; the robot named is the
    farthest from its grasp before the reset, a tie up to rounding in this symmetric run)."""
    messages = set()
    for coupling in COUPLINGS:
        cfg = RunConfig(
            mission=MissionConfig(n_segments=1, segment_s=1.0),
            plant=PlantConfig(timestep_s=0.02, max_formation_error_m=1e12, coupling=coupling),
            sim=SimConfig(trace_dt_s=0.02),
        )
        with pytest.raises(PlantDiverged, match=r"^plant diverged at t=0\.\d+ s: ") as info:
            Plant(cfg).simulate(mission_commands(cfg))
        msg = str(info.value)
        assert "\n" not in msg and "near robot" in msg and "timestep_s=0.02" in msg
        messages.add(re.sub(r"near robot \d+", "near robot #", msg))
    assert len(messages) == 1, messages
