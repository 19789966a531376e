"""The communication layer: exact packet logs, fast kernel vs plain reference, seeds,
loss against the model's own expectation, and fairness of round-robin rotation."""

import dataclasses
import hashlib
import os
import subprocess
import sys

import numpy as np
import pytest

from carrynet.config import RunConfig
from carrynet.metrics import comm_metrics, cov, gini, jain
from carrynet.net.episode import prepare
from carrynet.net.network import run_compiled, simulate_network
from carrynet.net.packets import ChannelDraws
from carrynet.net.reference import run_reference
from carrynet.profiles import Phase
from carrynet.scenarios import scenario_config

FIELDS = (
    "gen_time_s",
    "sender",
    "tx_time_s",
    "delay_s",
    "status",
    "ts_time_s",
    "ts_s",
    "dhat_time_s",
    "dhat_s",
)


def _tiny(mac, leader):
    """N=2 (frame 2*4 + 1 = 9 ms), 100 ms horizon, T_s = 30 ms, one constant-jitter phase:
    D_base = 0.01 E + 0.01 with E the exponential draw."""
    ov = {
        "mac.name": mac,
        "mission.n_segments": 1,
        "mission.segment_s": 0.1,
        "sampling.t_fixed_s": 0.03,
        "channel.d_max_s": 0.1,
        "leadership.static_leader": leader,
    }
    if mac == "csma":
        ov["mac.params.max_stages"] = 2
    cfg = RunConfig(n_robots=2).with_overrides(ov)
    return cfg.with_phases([Phase(0.0, 0.01, 0.01, 0.01, 0.0)])


def _both(cfg, draws, mac_draws):
    """The compiled kernel and the reference loop on the same hand-made draws."""
    ep = prepare(cfg)
    ep = dataclasses.replace(
        ep,
        capacity=draws.exp_std.shape[0],
        draws=draws,
        mac=dataclasses.replace(ep.mac, draws=np.ascontiguousarray(mac_draws, dtype=float)),
    )
    return run_compiled(ep), run_reference(ep)


def test_exact_tdma_log():
    cfg = _tiny("tdma", leader=1)
    draws = ChannelDraws(
        exp_std=np.array([1.0, 2.0, 0.5, 10.0, 0, 0]),
        jitter_u=np.zeros(6),
        erase_u=np.array([0.5, 0.01, 0.5, 0.5, 0, 0]),
    )
    for log in _both(cfg, draws, np.zeros((6, 0))):
        # packets at 0, 30, 60, 90 ms from robot 1 (slot offset 4 ms, frame 9 ms):
        #   0 ms -> k=ceil(-4/9)=0 -> 4 ms;   30 -> ceil(26/9)=3 -> 31 ms;
        #   60 -> ceil(56/9)=7 -> 67 ms;      90 -> ceil(86/9)=10 -> 94 ms
        np.testing.assert_allclose(log.gen_time_s, [0.0, 0.03, 0.06, 0.09])
        np.testing.assert_allclose(log.tx_time_s, [0.004, 0.031, 0.067, 0.094])
        assert log.sender.tolist() == [1, 1, 1, 1]
        # D_q = rho T_f/(1-rho), rho = 0.009/0.03 = 0.3: 0.3*0.009/0.7 = 0.00385714
        # D_base = 0.01 E + 0.01 = 0.02, 0.03, 0.015, 0.11
        dq = 0.3 * 0.009 / 0.7
        np.testing.assert_allclose(
            log.delay_s,
            [0.004 + 0.02 + dq, 0.001 + 0.03 + dq, 0.007 + 0.015 + dq, 0.004 + 0.11 + dq],
        )
        # erasure u = 0.01 < p = 0.05 erases packet 1; packet 3: D = 0.1179 > D_max 0.1, late
        assert log.status.tolist() == [0, 1, 0, 2]
        # D_hat: packet 0 arrives at 0.0278571 (first sample), packet 2 at 0.0858571:
        # 0.7 * 0.0278571 + 0.3 * 0.0258571 = 0.0272571; packet 3 arrives after the horizon
        d0, d2 = 0.004 + 0.02 + dq, 0.007 + 0.015 + dq
        np.testing.assert_allclose(log.dhat_time_s, [d0, 0.06 + d2], rtol=1e-12)
        np.testing.assert_allclose(log.dhat_s, [d0, 0.7 * d0 + 0.3 * d2], rtol=1e-12)
        assert log.dhat_s[1] == pytest.approx(0.0272571429, abs=1e-10)


def test_exact_csma_log():
    cfg = _tiny("csma", leader=0)
    busy = np.array([[0.5, 0, 0], [0.1, 0.5, 0], [0.1, 0.2, 0.1], [0.1, 0.2, 0.9]] + [[0] * 3] * 2)
    backoff = np.array([[0, 0, 0], [0.7, 0, 0], [0.5, 0.5, 0.5], [0.99, 0.5, 0]] + [[0] * 3] * 2)
    draws = ChannelDraws(
        exp_std=np.ones(6),
        jitter_u=np.zeros(6),
        erase_u=np.array([0.5, 0.5, 0.5, 0.05, 0, 0]),
    )
    for log in _both(cfg, draws, np.concatenate((busy, backoff), axis=1)):
        # access: idle -> 0; busy (1 slot) idle -> 2 ms; busy x3 -> dropped;
        # busy (floor(0.99*2)=1), busy (floor(0.5*4)=2), idle -> 3 slots = 6 ms
        # D = access + D_base (0.02); no slot wait, no queueing term
        np.testing.assert_allclose(log.delay_s, [0.02, 0.022, np.nan, 0.026])
        np.testing.assert_allclose(log.tx_time_s, [0.0, 0.032, np.nan, 0.096])
        # erasure p = 1 - (1 - 0.05)(1 - 0.03) = 0.0785 > 0.05: packet 3 erased
        assert log.status.tolist() == [0, 0, 3, 1]
    m = comm_metrics(log, cfg)
    # airtime: robot 0 transmitted packets 0, 1, 3 (the dropped one used none): 3 * 4 ms
    assert m["airtime_s"] == pytest.approx([0.012, 0.0])
    assert (m["packets_dropped"], m["packets_erased"], m["packets_delivered"]) == (1, 1, 2)
    assert m["loss_rate"] == pytest.approx(0.5)  # 1 - delivered/attempted = 1 - 2/4
    assert m["mean_delay_s"] == pytest.approx((0.02 + 0.022 + 0.026) / 3)


CASES = [
    ("S0", {}),
    ("S1", {}),
    ("S2", {}),
    ("Baseline", {}),
    ("S2-RR", {}),
    ("S1", {"channel.queue_model": "md1"}),
    ("S2", {"channel.profile": "harsh"}),
    ("S2", {"n_robots": 8}),
    ("Baseline", {"channel.profile": "harsh"}),
]


@pytest.mark.parametrize("name, ov", CASES)
def test_kernel_equals_reference(name, ov):
    for seed in (0, 5):
        cfg = scenario_config(name, seed=seed, overrides=ov)
        fast, ref = simulate_network(cfg), simulate_network(cfg, force_reference=True)
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(fast, f), getattr(ref, f), err_msg=f)


_DIGEST = """
import hashlib, sys
from carrynet.net.network import simulate_network
from carrynet.scenarios import scenario_config
log = simulate_network(scenario_config(sys.argv[1], seed=int(sys.argv[2])))
h = hashlib.sha256()
for f in ("gen_time_s", "sender", "tx_time_s", "delay_s", "status", "ts_s", "dhat_s", "leaders"):
    h.update(getattr(log, f).tobytes())
print(h.hexdigest())
"""


def _digest_in_new_process(name, seed, hash_seed):
    env = dict(os.environ, PYTHONHASHSEED=str(hash_seed))
    out = subprocess.run(
        [sys.executable, "-c", _DIGEST, name, str(seed)], env=env, capture_output=True,
        text=True, check=True,
    )  # fmt: skip
    return out.stdout.strip()


def test_same_seed_same_log_in_fresh_processes_and_seeds_differ():
    # a fresh interpreter with another hash seed must give the same packet log: no global
    # random state, no dependence on dict or set order; another seed must change it
    a = _digest_in_new_process("S2", 11, 1)
    b = _digest_in_new_process("S2", 11, 2)
    log = simulate_network(scenario_config("S2", seed=11))
    h = hashlib.sha256()
    for f in ("gen_time_s", "sender", "tx_time_s", "delay_s", "status", "ts_s", "dhat_s",
              "leaders"):  # fmt: skip
        h.update(getattr(log, f).tobytes())
    assert a == b == h.hexdigest()
    assert _digest_in_new_process("S2", 12, 1) != a


def test_common_random_numbers_across_scenarios():
    d0 = ChannelDraws.draw(3, 100)
    d1 = ChannelDraws.draw(3, 500)
    # packet j sees the same delay and erasure draws whatever the scenario
    np.testing.assert_array_equal(d0.exp_std, d1.exp_std[:100])
    np.testing.assert_array_equal(d0.erase_u, d1.erase_u[:100])


def _expected_s0_loss(cfg):
    """P(loss) of each S0 packet from the model's formulas: erasure p, else late when
    Exp(theta) + U[a, b] > D_max - wait - D_q (wait from the slot schedule)."""
    from carrynet.net.channel import queue_delay_s
    from carrynet.net.mac.tdma import next_slot_ns, to_ns

    ts, tf = cfg.sampling.t_fixed_s, cfg.frame_s
    dq = queue_delay_s(tf, ts, 0)
    t_ns = np.arange(int(cfg.horizon_s / ts) + 2) * to_ns(ts)
    t_ns = t_ns[t_ns < to_ns(cfg.horizon_s)]
    u = (np.arange(4000) + 0.5) / 4000  # midpoint rule over the uniform jitter
    probs = []
    for t in t_ns:
        ph = [p for p in cfg.channel.phases if p.start_s <= t * 1e-9][-1]
        p_e = min(1.0, cfg.channel.p_loss + ph.extra_loss)
        wait = (next_slot_ns(int(t), 0, to_ns(cfg.frame.slot_s), to_ns(tf)) - t) * 1e-9
        c = (
            cfg.channel.d_max_s
            - wait
            - dq
            - (ph.jitter_lo_s + (ph.jitter_hi_s - ph.jitter_lo_s) * u)
        )
        p_late = np.mean(np.where(c < 0, 1.0, np.exp(-np.maximum(c, 0) / ph.exp_mean_s)))
        probs.append(p_e + (1 - p_e) * p_late)
    return float(np.mean(probs))


def test_s0_loss_matches_the_models_expectation():
    cfg = scenario_config("S0")
    expected = _expected_s0_loss(cfg)
    # rough hand check: 60 s at 0.05, 60 s at ~0.40 (0.25 erasure + late tail), 80 s at ~0.07
    assert 0.15 < expected < 0.18
    losses = [
        comm_metrics(simulate_network(cfg.replace(seed=s)), cfg)["loss_rate"] for s in range(150)
    ]
    se = np.std(losses, ddof=1) / np.sqrt(len(losses))
    assert abs(np.mean(losses) - expected) < 4 * se


def test_fairness_indices_of_one_leader():
    for n in (2, 4, 8, 12):
        x = np.zeros(n)
        x[0] = 3.7  # one robot holds all the airtime
        assert jain(x) == pytest.approx(1 / n)  # (sum x)^2 / (N sum x^2) = x^2 / (N x^2)
        assert gini(x) == pytest.approx((n - 1) / n)  # 2 (N-1) x / (2 N^2 x / N)
        assert cov(x) == pytest.approx(np.sqrt(n - 1))  # std = x sqrt(N-1)/N, mean = x/N
    assert (jain(np.ones(4)), gini(np.ones(4)), cov(np.ones(4))) == (1.0, 0.0, 0.0)


def _rr_fixed(n):
    cfg = scenario_config("S2-RR", n_robots=n, overrides={"sampling.policy": "fixed"})
    return cfg, comm_metrics(simulate_network(cfg), cfg)


def test_round_robin_airtime_n4_is_fair_up_to_rounding():
    cfg, m = _rr_fixed(4)
    counts = np.array(m["airtime_s"]) / cfg.frame.slot_s
    # 200 s = 20 epochs of 10 s, five per robot (five whole 40 s cycles); 10/0.06 = 166.7
    # packets per epoch, so counts differ by at most one packet per epoch
    assert counts.sum() == m["packets_attempted"]
    assert counts.max() - counts.min() <= 5
    assert m["jain"] > 1 - 1e-4


def test_round_robin_airtime_n8_two_and_a_half_cycles():
    _, m = _rr_fixed(8)
    # 20 epochs over 8 robots: robots 0-3 lead 3 epochs, robots 4-7 lead 2
    # Jain = (4*3 + 4*2)^2 / (8 (4*9 + 4*4)) = 400 / 416 = 0.9615
    assert m["jain"] == pytest.approx(400 / 416, abs=2e-3)


def test_static_leader_airtime_is_one_robot():
    cfg = scenario_config("S0")
    m = comm_metrics(simulate_network(cfg), cfg)
    assert m["jain"] == pytest.approx(0.25) and m["gini"] == pytest.approx(0.75)
    assert m["cov"] == pytest.approx(np.sqrt(3))
