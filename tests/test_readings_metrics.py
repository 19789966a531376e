"""The metric readings beside the defaults (docs/model.md §5, "Readings"): a time-averaged
``D̄`` in ``C_comm`` and ``V`` from the payload state each robot last received. Expected
values are hand-derived, with the arithmetic in comments."""

from __future__ import annotations

import numpy as np
import pytest

from carrynet.config import PlantConfig, RunConfig
from carrynet.cosim import CoSimResult, received_state_errors
from carrynet.metrics import comm_metrics, reading_comm_metrics, time_avg_delay_s
from carrynet.net.packets import DELIVERED, DROPPED, ERASED, LATE, PacketLog
from carrynet.physics.model import geometry
from carrynet.physics.plant import attachment_kinematics, own_attachment
from carrynet.physics.trace import PlantTrace

REL = 1e-12


def _log(gen, delay, status) -> PacketLog:
    gen = np.asarray(gen, dtype=np.float64)
    return PacketLog(
        gen_time_s=gen,
        sender=np.zeros(gen.size, dtype=np.int64),
        tx_time_s=gen.copy(),
        delay_s=np.asarray(delay, dtype=np.float64),
        status=np.asarray(status, dtype=np.int8),
        ts_time_s=np.array([0.0]),
        ts_s=np.array([0.25]),
        dhat_time_s=np.array([0.5]),
        dhat_s=np.array([0.01]),
        leaders=np.zeros(1, dtype=np.int64),
        t_rot_s=10.0,
        horizon_s=1.0,
    )


def _cfg() -> RunConfig:
    return RunConfig().with_overrides({"metrics.window_end_s": 1.0})


def test_time_average_weights_each_delay_by_the_time_to_the_next_packet():
    # packets at 0.1 (D .02), 0.2 (D .04, dropped: no delay, skipped), 0.4 (D .10, erased),
    # 0.8 (D .06, late); window [0, 1), averaged from the first packet at 0.1:
    # [.1, .4): .02, [.4, .8): .10, [.8, 1): .06 -> (.3*.02 + .4*.10 + .2*.06) / .9
    # = (.006 + .04 + .012) / .9 = .058 / .9 = 0.0644...
    log = _log([0.1, 0.2, 0.4, 0.8], [0.02, np.nan, 0.10, 0.06], [DELIVERED, DROPPED, ERASED, LATE])
    assert time_avg_delay_s(log, 0.0, 1.0) == pytest.approx(0.058 / 0.9, rel=REL)
    # the per-packet mean of the same three is (.02 + .10 + .06) / 3 = 0.06
    assert comm_metrics(log, _cfg())["mean_delay_s"] == pytest.approx(0.06, rel=REL)


def test_time_average_equals_the_packet_mean_at_a_fixed_period():
    # packets every 0.25 s from 0: [0,.25): .01, [.25,.5): .03, [.5,.75): .05, [.75,1): .07
    # -> .25 * (.01 + .03 + .05 + .07) / 1 = 0.04 = (.01 + .03 + .05 + .07) / 4
    log = _log([0.0, 0.25, 0.5, 0.75], [0.01, 0.03, 0.05, 0.07], [DELIVERED] * 4)
    assert time_avg_delay_s(log, 0.0, 1.0) == pytest.approx(0.04, rel=REL)


def test_time_average_without_a_transmitted_packet_is_nan():
    log = _log([0.1], [np.nan], [DROPPED])
    assert np.isnan(time_avg_delay_s(log, 0.0, 1.0))


def test_reading_costs_replace_only_the_delay_term():
    log = _log([0.1, 0.2, 0.4, 0.8], [0.02, np.nan, 0.10, 0.06], [DELIVERED, DROPPED, ERASED, LATE])
    cfg = _cfg()
    base = comm_metrics(log, cfg)
    got = reading_comm_metrics(log, cfg, base)
    # C_loss = .15 * 3 lost / 4 = .1125; C_delay = .15 * .058 / .9
    assert base["C_loss"] == pytest.approx(0.1125, rel=REL)
    assert got["C_delay_time_avg"] == pytest.approx(0.15 * 0.058 / 0.9, rel=REL)
    assert got["C_comm_time_avg"] == pytest.approx(0.1125 + 0.15 * 0.058 / 0.9, rel=REL)
    want_j = base["J_D"] + base["J_rate"] + 0.1125 + 0.15 * 0.058 / 0.9
    assert got["J_combined_time_avg"] == pytest.approx(want_j, rel=REL)
    # the default C_comm keeps the per-packet mean: .1125 + .15 * .06 = .1215
    assert base["C_comm"] == pytest.approx(0.1215, rel=REL)


class _Geo:
    attach_b_m = np.array([[1.0, 0.0], [0.0, 1.0]])


class _Plant:
    geometry = _Geo()
    timestep_s = 0.01


def _result(age_s: np.ndarray) -> CoSimResult:
    """Two robots, three trace samples at 0, .1, .2 s; the payload moves along x at 1 m/s
    (x = t), no yaw; the robots sit exactly at their attachment points (x_i = p_b + r_i) and
    move with the payload. ``age_s`` (3, 2) at the samples (physics steps every .01 s)."""
    t = np.array([0.0, 0.1, 0.2])
    pose = np.stack([t, 0 * t, 0 * t], axis=1)
    vel = np.stack([1 + 0 * t, 0 * t, 0 * t], axis=1)
    r = _Geo.attach_b_m
    robot_pos = pose[:, None, :2] + r[None]
    robot_vel = np.repeat(vel[:, None, :2], 2, axis=1)
    zeros = np.zeros((3, 2, 2))
    trace = PlantTrace(t, pose, vel, robot_pos, robot_vel, zeros, zeros, zeros)
    ages = np.zeros((21, 2))
    ages[[0, 10, 20]] = age_s
    return CoSimResult(log=None, plant=_Plant(), trace=trace, age_steps=ages)


def test_received_state_lags_by_the_age_of_the_packet_in_use():
    # robot 0 leads (age 0): no error. Robot 1 uses a packet 0.05 s old at t = .1 and .2: the
    # payload it knows is at x = t - .05, so x_1 - x_1^des = (t + 0) - (t - .05) = +.05 in x;
    # the velocity it knows is 1 m/s as the true one: no velocity error.
    # At t = 0 robot 1 has no packet yet (inf): the true state, no error.
    res = _result(np.array([[0.0, np.inf], [0.0, 0.05], [0.0, 0.05]]))
    pos, vel = received_state_errors(res)
    want = np.zeros((3, 2, 2))
    want[1:, 1, 0] = 0.05
    np.testing.assert_allclose(pos, want, rtol=0, atol=1e-15)
    np.testing.assert_allclose(vel, np.zeros((3, 2, 2)), rtol=0, atol=1e-15)


def test_received_state_interpolates_between_trace_samples():
    # age .15 at t = .2: generated at .05, between the samples at 0 and .1: x = .05 -> error
    # .2 - .05 = .15; at t = .1 age .1: generated at 0 -> error .1
    res = _result(np.array([[0.0, 0.0], [0.0, 0.1], [0.0, 0.15]]))
    pos, _ = received_state_errors(res)
    assert pos[1, 1, 0] == pytest.approx(0.1, rel=REL)
    assert pos[2, 1, 0] == pytest.approx(0.15, rel=REL)


def test_own_attachment_is_the_diagonal_of_the_full_kinematics():
    """The O(N) form used for the received-state reading equals robot i's own entry of
    ``attachment_kinematics`` evaluated at robot i's payload state, bit for bit."""
    n = 5
    geo = geometry(PlantConfig(), n)
    rng = np.random.default_rng(7)
    pose, vel = rng.normal(size=(11, n, 3)), rng.normal(size=(11, n, 3))
    x_own, v_own = own_attachment(geo, pose, vel)
    pad = np.zeros((11, n, 2 * n))
    x_all, v_all = attachment_kinematics(
        geo, np.concatenate((pose, pad), -1), np.concatenate((vel, pad), -1)
    )  # (11, N, N, 2): every robot's attachment for each robot's payload state
    idx = np.arange(n)
    np.testing.assert_array_equal(x_own, x_all[:, idx, idx])
    np.testing.assert_array_equal(v_own, v_all[:, idx, idx])
