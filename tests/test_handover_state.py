"""The controller state at a change of leader (``leadership.handover``, docs/model.md §3):
``shared`` (one state passed on, the default), ``per_robot`` (each robot's own state, frozen
while it does not lead) and ``reset`` (each new leader starts from the initial state). Both
event loops give identical packet logs under every reading; comm-only, short horizons."""

from __future__ import annotations

import math

import numpy as np
import pytest

from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.metrics import comm_metrics
from carrynet.net.episode import prepare
from carrynet.net.network import run_compiled
from carrynet.net.packets import DELIVERED, LATE, PacketLog
from carrynet.net.reference import run_reference
from carrynet.scenarios import scenario_config

FIELDS = ("gen_time_s", "sender", "tx_time_s", "delay_s", "status", "ts_time_s", "ts_s",
          "dhat_time_s", "dhat_s")  # fmt: skip
ALPHA_L = 0.7


def _cfg(mode: str, seed: int = 0, policy: str = "random", t_rot_s: float = 5.0) -> RunConfig:
    """S2 (FF+PI), 60 s (through the congested phase from 60 s: not reached), 12 epochs."""
    return scenario_config(
        "S2",
        seed=seed,
        overrides={
            "leadership.handover": mode,
            "leadership.policy": policy,
            "leadership.t_rot_s": t_rot_s,
            "mission.n_segments": 6,
            "channel.profile": "harsh",
        },
    )


def _handovers(log: PacketLog) -> np.ndarray:
    """Indices of the packets whose sender differs from the previous packet's."""
    return np.nonzero(np.diff(log.sender) != 0)[0] + 1


@pytest.mark.parametrize("mode", ["shared", "per_robot", "reset"])
@pytest.mark.parametrize(("policy", "seed"), [("random", 0), ("random", 1), ("round_robin", 2)])
def test_kernel_and_reference_give_identical_logs(mode, policy, seed):
    ep = prepare(_cfg(mode, seed, policy))
    a, b = run_compiled(ep), run_reference(ep)
    assert len(_handovers(a)) >= 5
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


@pytest.mark.parametrize("mode", ["per_robot", "reset"])
def test_differs_from_shared_only_from_the_first_handover_on(mode):
    shared = run_compiled(prepare(_cfg("shared", 1)))
    other = run_compiled(prepare(_cfg(mode, 1)))
    j = int(_handovers(shared)[0])  # first packet of the second leader
    t_h = shared.gen_time_s[j]
    # the first j packets are identical, and packet j is generated at the same time (its
    # first leader's period scheduled it; its queueing delay follows the new leader's) ...
    for f in ("gen_time_s", "sender", "tx_time_s", "delay_s", "status"):
        np.testing.assert_array_equal(getattr(shared, f)[:j], getattr(other, f)[:j])
    assert (shared.gen_time_s[j], shared.sender[j]) == (other.gen_time_s[j], other.sender[j])
    # ... and so are the T_s and D_hat series up to the handover (excluded)
    for t, v in (("ts_time_s", "ts_s"), ("dhat_time_s", "dhat_s")):
        k_s = np.searchsorted(getattr(shared, t), t_h)
        k_o = np.searchsorted(getattr(other, t), t_h)
        assert k_s == k_o
        np.testing.assert_array_equal(getattr(shared, v)[:k_s], getattr(other, v)[:k_o])
    # from the handover on they differ
    n = min(len(shared.gen_time_s), len(other.gen_time_s))
    assert len(shared.gen_time_s) != len(other.gen_time_s) or not np.array_equal(
        shared.gen_time_s[:n], other.gen_time_s[:n]
    )


def _handover_points(log: PacketLog) -> list[tuple[int, int, int]]:
    """``(packet index, T_s series index, D_hat series index)`` of each handover: the series
    point recorded at the new leader's first packet (the last point at that time)."""
    out = []
    for j in _handovers(log):
        t = log.gen_time_s[j]
        k_ts = int(np.searchsorted(log.ts_time_s, t, side="right")) - 1
        k_dh = int(np.searchsorted(log.dhat_time_s, t, side="right")) - 1
        assert log.ts_time_s[k_ts] == t and log.dhat_time_s[k_dh] == t
        out.append((int(j), k_ts, k_dh))
    return out


def test_reset_starts_each_leader_at_the_initial_period():
    log = run_compiled(prepare(_cfg("reset", 0)))
    points = _handover_points(log)
    assert len(points) >= 5
    for j, k_ts, k_dh in points:
        # T_s = T_fixed = 0.060 s and no delay estimate at the new leader's first packet, so
        # its next packet follows 60 ms later (no update before the first D_hat sample)
        assert log.ts_s[k_ts] == 0.06
        assert math.isnan(log.dhat_s[k_dh])
        assert log.gen_time_s[j + 1] - log.gen_time_s[j] == pytest.approx(0.06, abs=1e-12)


def _ewma(d0: float, delays: list[float]) -> float:
    d = d0
    for x in delays:
        d = x if math.isnan(d) else ALPHA_L * d + (1 - ALPHA_L) * x
    return d


def test_per_robot_resumes_the_frozen_state_with_its_own_arrivals():
    # round robin over 4 robots, T_rot = 5 s: robot 0 leads [0, 5) and again [20, 25)
    log = run_compiled(prepare(_cfg("per_robot", 3, "round_robin")))
    points = _handover_points(log)
    (j1, ts1, dh1), (_, _, _), (_, _, _), (j4, ts4, dh4) = points[:4]
    assert log.sender[j1 - 1] == 0 and log.sender[j4] == 0 and log.gen_time_s[j4] >= 20.0
    # robots 1, 2, 3 lead for the first time: the initial state (T_fixed, no D_hat)
    for _, k_ts, k_dh in points[:3]:
        assert log.ts_s[k_ts] == 0.06 and math.isnan(log.dhat_s[k_dh])
    # robot 0 resumes the period in force when it handed over (the point before robot 1's)
    assert log.ts_s[ts4] == log.ts_s[ts1 - 1]
    # ... and its D_hat: the one it handed over with, updated by the arrivals of its own
    # packets after the handover (in arrival order), and by nothing else
    t1 = log.gen_time_s[j1]
    arrival = log.gen_time_s + log.delay_s
    arrived = (np.isin(log.status, (DELIVERED, LATE)) & (log.sender == 0) & (arrival > t1)
               & (log.gen_time_s < t1))  # fmt: skip
    order = np.argsort(arrival[arrived], kind="stable")
    late_delays = list(log.delay_s[arrived][order])
    assert len(late_delays) >= 1  # packets of robot 0 still in flight at the handover
    assert log.dhat_s[dh4] == pytest.approx(_ewma(log.dhat_s[dh1 - 1], late_delays), rel=1e-12)


def test_static_leader_is_the_same_under_every_reading():
    base = scenario_config("S1", overrides={"mission.n_segments": 3})
    logs = [run_compiled(prepare(base.with_overrides({"leadership.handover": m})))
            for m in ("shared", "per_robot", "reset")]  # fmt: skip
    for log in logs[1:]:
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(logs[0], f), getattr(log, f), err_msg=f)


def test_unknown_handover_is_a_config_error():
    with pytest.raises(ConfigError, match="leadership.handover='swap' is not one of shared"):
        RunConfig().with_overrides({"leadership.handover": "swap"})


def test_no_delay_estimate_after_a_handover_counts_as_no_violation():
    # D_hat .10 from 0, none (a new leader without an estimate) from .5, over [0, 1)
    log = PacketLog(
        gen_time_s=np.array([0.0]),
        sender=np.array([0]),
        tx_time_s=np.array([0.0]),
        delay_s=np.array([0.1]),
        status=np.array([DELIVERED], dtype=np.int8),
        ts_time_s=np.array([0.0]),
        ts_s=np.array([0.034]),
        dhat_time_s=np.array([0.0, 0.5]),
        dhat_s=np.array([0.1, math.nan]),
        leaders=np.zeros(1, dtype=np.int64),
        t_rot_s=10.0,
        horizon_s=1.0,
    )
    cfg = RunConfig().with_overrides({"mission.n_segments": 1, "mission.segment_s": 1.0})
    out = comm_metrics(log, cfg)
    # J_D = 1.2 * (.5 * (.10 - .06)^2 + .5 * 0) = 1.2 * .0008 = .00096
    assert out["J_D"] == pytest.approx(0.00096, rel=1e-12)
    # mean D_hat = .5 * .10 + .5 * 0 = .05
    assert out["mean_dhat_s"] == pytest.approx(0.05, rel=1e-12)
