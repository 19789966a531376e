"""Leadership policies: dynamic policies decided by airtime (``airtime_deficit``, [A14]) in
both event loops, the stint count, and the parts' contracts."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from numba import njit

import carrynet.gym as cg
from carrynet.errors import ConfigError, SimulationError
from carrynet.metrics import comm_metrics, leader_stints
from carrynet.net.episode import prepare
from carrynet.net.leadership import DynamicBase, register_dynamic_leadership
from carrynet.net.network import simulate_network
from carrynet.scenarios import scenario_config

LOG_FIELDS = ("gen_time_s", "sender", "tx_time_s", "delay_s", "status", "ts_time_s", "ts_s",
              "dhat_time_s", "dhat_s", "leaders")  # fmt: skip


@njit(cache=True)
def _to_one_at_5s(t_s, leader, airtime_s, window_start_s, window_end_s, state, c):
    """Robot 1 leads from the first frame starting at or after 5 s; counts its calls."""
    state[0] += 1.0
    return 1 if t_s >= 5.0 else leader


class _ToOne(DynamicBase):
    compiled = _to_one_at_5s


class _ToOnePython(DynamicBase):
    """The same decision in plain Python only (no compiled form: the plain loop runs it)."""

    def decide(self, t_s, leader, airtime_s, window_start_s, window_end_s, state, consts):
        state[0] += 1.0
        return 1 if t_s >= 5.0 else leader


class _OutOfRange(DynamicBase):
    compiled = njit(lambda t_s, leader, a, w0, w1, state, c: 7)


register_dynamic_leadership("test_to_one", _ToOne())
register_dynamic_leadership("test_to_one_python", _ToOnePython())
register_dynamic_leadership("test_out_of_range", _OutOfRange())


def _fixed(policy: str, **ov) -> object:
    """N=2 (frame 2 * 4 + 1 = 9 ms), 10 s mission, fixed T_s = 50 ms (200 packets, each in a
    frame of its own), T_rot = 5 s."""
    base = {
        "leadership.policy": policy,
        "sampling.t_fixed_s": 0.05,
        "mission.n_segments": 1,
        "mission.segment_s": 10.0,
        "leadership.t_rot_s": 5.0,
    }
    return scenario_config("S0", n_robots=2, seed=1, overrides=base | ov)


def _same(a, b) -> None:
    for f in LOG_FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True), f
    assert a.t_rot_s == b.t_rot_s


def test_airtime_deficit_exact_handovers_at_a_fixed_period():
    # budget 2 * ceil(10 / 5) = 4 stints -> m = 4 // 2 = 2 passes. Packet j is generated at
    # 0.05 j s in frame e = floor(0.05 j / 0.009), consulted at the frame start 0.009 e with
    # j packets (4 ms each) sent so far; the projected share is j * 0.004 * 10 / t_f / 2.
    # stint 0 (robot 0, target share / 2): 0.004 j >= 0.004 j * 2.5 / t_f <=> t_f >= 2.5:
    #   j = 50 -> t_f = 0.009 * 277 = 2.493 (no); j = 51 -> 0.009 * 283 = 2.547: robot 1 from j=51.
    # stint 1 (robot 1, target share / 2): j - 51 >= 2.5 j / t_f:
    #   j = 101: t_f = 5.049, 50 < 50.01 (no); j = 102: t_f = 5.094, 51 >= 50.06: handover due,
    #   but robot 0 has 51 packets like robot 1, not fewer: robot 1 keeps the role (stint 2).
    # stint 2 (target share): j - 51 >= 5 j / t_f: j = 151: t_f = 7.542, 100 < 100.1 (no);
    #   j = 152: t_f = 7.596, 101 >= 100.05: robot 0 (51 < 101) leads the last stint to the end.
    cfg = _fixed("airtime_deficit")
    log = simulate_network(cfg)
    want = np.r_[np.zeros(51), np.ones(152 - 51), np.zeros(200 - 152)].astype(np.int64)
    np.testing.assert_array_equal(log.sender, want)
    assert log.t_rot_s == pytest.approx(0.009)
    m = comm_metrics(log, cfg)
    assert m["airtime_s"] == pytest.approx([99 * 0.004, 101 * 0.004])
    assert m["jain"] == pytest.approx(200**2 / (2 * (99**2 + 101**2)))  # 40000 / 40004
    assert m["leader_stints"] == 3
    _same(log, simulate_network(cfg, force_reference=True))


@pytest.mark.parametrize("profile", ["nominal", "harsh"])
@pytest.mark.parametrize(("n", "max_stints"), [(4, 40), (8, 40), (12, 36), (16, 32)])
def test_airtime_deficit_fair_at_any_team_size(profile, n, max_stints):
    # S2 (FF+PI) over 200 s: budget 2 * 200 / 10 = 40 stints, m = floor(40 / N) passes, so at
    # most m N = 40, 40, 36, 32 stints; measured Jain >= 0.9965 on seeds 0-2 at every N.
    for seed in (0, 1):
        ov = {"leadership.policy": "airtime_deficit"}
        cfg = scenario_config("S2", n_robots=n, profile=profile, seed=seed, overrides=ov)
        m = comm_metrics(simulate_network(cfg), cfg)
        assert m["jain"] >= 0.99, (seed, m["jain"])
        assert n <= m["leader_stints"] <= max_stints, (seed, m["leader_stints"])


@pytest.mark.parametrize(("n", "profile"), [(4, "nominal"), (12, "harsh")])
def test_airtime_deficit_kernel_equals_reference(n, profile):
    ov = {"leadership.policy": "airtime_deficit", "mission.n_segments": 4}
    cfg = scenario_config("S2", n_robots=n, profile=profile, seed=5, overrides=ov)
    fast, ref = simulate_network(cfg), simulate_network(cfg, force_reference=True)
    _same(fast, ref)
    assert len(np.unique(fast.sender)) == n


def test_a_user_dynamic_policy_in_both_loops_and_plain_python():
    # packet 100 (t = 5.0 s) is in frame 555, starting at 4.995 s < 5: robot 0 still; packet
    # 101 (5.05 s, frame 561 starting at 5.049 s) is the first with t_f >= 5: robot 1 from it
    logs = [simulate_network(_fixed("test_to_one")),
            simulate_network(_fixed("test_to_one"), force_reference=True),
            simulate_network(_fixed("test_to_one_python"))]  # fmt: skip
    want = np.r_[np.zeros(101), np.ones(99)].astype(np.int64)
    for log in logs:
        np.testing.assert_array_equal(log.sender, want)
    _same(logs[0], logs[1])
    _same(logs[0], logs[2])
    assert not prepare(_fixed("test_to_one_python")).compiled


def test_leaders_of_a_dynamic_policy_hold_between_packets():
    # frames without a packet keep the leader: 1112 frames of 9 ms cover 10 s
    log = simulate_network(_fixed("test_to_one"))
    assert log.leaders.shape == (1112,)
    first_one = int(np.argmax(log.leaders == 1))
    assert first_one == 561  # the frame of packet 101 (5.05 / 0.009 = 561.1)
    assert (log.leaders[:561] == 0).all() and (log.leaders[561:] == 1).all()
    assert log.leader_at(np.array([5.0, 5.05])).tolist() == [0, 1]


def test_a_leader_out_of_range_is_a_simulation_error():
    for ref in (False, True):
        with pytest.raises(SimulationError, match="test_out_of_range"):
            simulate_network(_fixed("test_out_of_range"), force_reference=ref)


def test_a_dynamic_policy_has_no_schedule_for_the_negotiated_mac():
    with pytest.raises(ConfigError, match="decides during the run"):
        simulate_network(_fixed("airtime_deficit", **{"mac.name": "tdma_negotiated"}))


@pytest.mark.parametrize(
    ("leaders", "epoch_s", "t0", "t1", "want"),
    [
        ([0, 1, 2, 3], 10.0, 0.0, 40.0, 4),
        ([0, 0, 1, 1], 10.0, 0.0, 40.0, 2),  # a leader drawn twice in a row: one stint
        ([0, 1, 1, 0], 10.0, 10.0, 30.0, 1),  # the window covers epochs 1 and 2 only
        ([0, 1, 1, 0], 10.0, 5.0, 35.0, 3),  # partly covered epochs count
        ([2], 10.0, 0.0, 200.0, 1),  # a schedule shorter than the window
    ],
)
def test_leader_stints(leaders, epoch_s, t0, t1, want):
    assert leader_stints(np.array(leaders), epoch_s, t0, t1) == want


def test_schedule_policies_report_their_stints():
    # round robin over 200 s at 10 s: 20 stints; static: 1
    for policy, want in (("round_robin", 20), ("static", 1)):
        cfg = scenario_config("S2", seed=0, overrides={"leadership.policy": policy})
        assert comm_metrics(simulate_network(cfg), cfg)["leader_stints"] == want


def test_the_leadership_environment_refuses_a_dynamic_policy():
    # there the agent chooses the leaders; SamplingPeriod-v0's vector form now runs a dynamic
    # policy (one process per core, carrynet.gym.parallel, tests/test_gym_compiled.py)
    ov = {"leadership.policy": "airtime_deficit"}
    with pytest.raises(ValueError, match="decides during the run"):
        gym.make(cg.LEADERSHIP_ID, overrides=ov)
