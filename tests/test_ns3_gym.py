"""The Gymnasium environments over ns-3 (``network.simulator = "ns3"``, docs/ns3.md, "Gym"):
an agent that plays the fixed period, FF+PI or round-robin leadership reproduces ``carrynet
run`` over ns-3 packet for packet (per-receiver outcomes included), an episode can be reset
mid-way (ns-3 runs one episode per process at a time) and a missing ns-3 is refused in one line
when the environment is made.

Reduced form by default (one 10 s mission segment); ``CARRYNET_FULL=1`` runs the whole 200 s
mission. The closed loop with the plant is marked slow."""

from __future__ import annotations

import importlib.util
import math
import os

import numpy as np
import pytest

import carrynet
from carrynet.cosim import Plants
from carrynet.gym import FfpiPolicy, LeadershipEnv, SamplingPeriodEnv
from carrynet.net.ns3 import runtime

pytestmark = pytest.mark.skipif(not runtime.installed(), reason='needs pip install -e ".[ns3]"')
FULL = os.environ.get("CARRYNET_FULL") == "1"
SEGMENTS = 20 if FULL else 1
NS3 = {"network.simulator": "ns3"}


def _episode(env, policy, seed):
    obs, info = env.reset(seed=seed)
    rewards, infos = [], [info]
    while True:
        obs, r, term, trunc, info = env.step(policy(obs, info))
        assert not trunc and np.all(np.isfinite(obs))
        rewards.append(r)
        infos.append(info)
        if term:
            return np.array(rewards), infos


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))


def _reference(scenario, profile, seed, comm_only=True, plants=None):
    ov = {**NS3, "mission.n_segments": SEGMENTS}
    return carrynet.run(scenario, profile=profile, seed=seed, comm_only=comm_only,
                        overrides=ov, plants=plants)  # fmt: skip


def test_the_fixed_period_over_ns3_reproduces_carrynet_run():
    env = SamplingPeriodEnv("S0", profile="nominal-ns3", horizon_s=10.0 * SEGMENTS, overrides=NS3)
    rewards, infos = _episode(env, lambda o, i: np.array([0.06]), seed=3)
    ref = _reference("S0", "nominal-ns3", 3)
    log = env.packet_log()
    assert log.per_receiver  # ns-3's own outcome at each follower
    assert ref.packets.equals(log.to_frame())
    assert np.array_equal(ref.log.dhat_s, log.dhat_s)
    got = infos[-1]["metrics"]
    for k in ("J_D", "J_rate", "C_loss", "C_delay", "J_combined", "loss_rate", "mean_delay_s"):
        assert got[k] == ref.summary[k], k
    assert rewards.sum() == pytest.approx(-ref.summary["J_combined"], rel=1e-12, abs=1e-15)
    # 802.11 at 6 Mbit/s: a few ms beyond the slot wait, not the parametric model's tens
    assert got["mean_delay_s"] < 0.02
    env.close()


def test_ffpi_over_ns3_reproduces_S1_and_a_reset_mid_episode_is_clean():
    env = SamplingPeriodEnv("S1", profile="edge-ns3", horizon_s=10.0 * SEGMENTS,
                            overrides={**NS3, "network.ns3.fading": "nakagami",
                                       "network.ns3.tx_power_dbm": -23.7142})  # fmt: skip
    env.reset(seed=1)
    for _ in range(5):  # part of an episode, then a new one: ns-3 freed and built again
        env.step(np.array([0.03]))
    pol = FfpiPolicy(env.opts.cfg)
    rewards, infos = _episode(env, lambda o, i: pol(i), seed=5)
    ref = carrynet.run("S1", profile="edge-ns3", seed=5, comm_only=True,
                       overrides={**NS3, "mission.n_segments": SEGMENTS,
                                  "network.ns3.fading": "nakagami",
                                  "network.ns3.tx_power_dbm": -23.7142})  # fmt: skip
    log = env.packet_log()
    assert ref.packets.equals(log.to_frame())
    assert np.array_equal(ref.log.ts_s, log.ts_s)
    got = infos[-1]["metrics"]
    assert all(_same(got[k], ref.summary[k]) for k in got if k != "wall_s"), "summary differs"
    assert got["loss_rate"] > 0.0  # edge-ns3's faded links lose packets
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.reset(seed=0)


def test_round_robin_leadership_over_ns3_reproduces_S2_RR():
    env = LeadershipEnv("S2-RR", profile="nominal-ns3", horizon_s=10.0 * SEGMENTS,
                        overrides=NS3)  # fmt: skip
    _, infos = _episode(env, lambda o, i: i["epoch"] % 4, seed=2)
    ref = _reference("S2-RR", "nominal-ns3", 2)
    assert ref.packets.equals(env.packet_log().to_frame())
    got = infos[-1]["metrics"]
    assert all(_same(got[k], ref.summary[k]) for k in got if k != "wall_s")
    env.close()


@pytest.mark.slow
def test_with_the_plant_ffpi_over_ns3_reproduces_carrynet_run():
    plants = Plants()
    env = SamplingPeriodEnv("S1", profile="nominal-ns3", horizon_s=10.0 * SEGMENTS,
                            comm_only=False, overrides=NS3, plants=plants)  # fmt: skip
    pol = FfpiPolicy(env.opts.cfg)
    _, infos = _episode(env, lambda o, i: pol(i), seed=4)
    ref = _reference("S1", "nominal-ns3", 4, comm_only=False, plants=plants)
    assert ref.packets.equals(env.packet_log().to_frame())
    got = infos[-1]["metrics"]
    for k in ("J_combined", "loss_rate", "mean_delay_s", "J_imb_mean"):
        assert _same(got[k], ref.summary[k]), k
    env.close()


def test_without_ns3_the_environment_is_refused_in_one_line(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "ns3" else real(name, *a))  # fmt: skip
    with pytest.raises(ValueError, match=r"^network.simulator=ns3 needs ns-3.*pip install -e"):
        SamplingPeriodEnv("S0", profile="nominal-ns3", overrides=NS3)
    with pytest.raises(ValueError, match="ns-3 profile: set network.simulator=ns3"):
        LeadershipEnv("S2", profile="nominal-ns3")  # an ns-3 profile, parametric simulator
