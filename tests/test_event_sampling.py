"""Event-triggered sampling (``sampling.policy = "event_triggered"``, docs/model.md §2): the
plain loop's "send now" on a hand-made schedule, the policy's rules on hand-made plant views,
and the policy with the plant (it sends at every command change and never less often than its
minimum rate)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import carrynet
from carrynet.config import RunConfig
from carrynet.cosim import Plants
from carrynet.errors import ConfigError
from carrynet.metrics import comm_metrics
from carrynet.net.episode import prepare
from carrynet.net.event import EventConsts, EventTriggered, plant_rule_fires
from carrynet.net.network import simulate_network
from carrynet.net.reference import ReferenceLoop
from carrynet.net.sampling import FixedPeriod, register_sampling
from carrynet.scenarios import scenario_config


class _TriggerAt(FixedPeriod):
    """The fixed period (0.060 s), checked every 10 ms, asking to send now at 0.10 s and at
    0.16 s (when a packet is due anyway)."""

    compiled = None
    triggers = True

    def tick_s(self, params, cfg):
        return 0.01

    def min_period_s(self, params, cfg):
        return 0.01

    def tick(self, t_s, dhat_s, state, consts, plant=None):
        return float(state[0])

    def send_now(self, t_s, last_sent_s, state, consts, plant=None):
        return abs(t_s - 0.10) < 1e-9 or abs(t_s - 0.16) < 1e-9


register_sampling("test_trigger_at", _TriggerAt())


def test_send_now_moves_the_next_packet_to_the_tick():
    cfg = RunConfig().with_overrides({"mission.n_segments": 1, "mission.segment_s": 1.0,
                                      "sampling.policy": "test_trigger_at"})  # fmt: skip
    assert not prepare(cfg).compiled  # a triggering policy runs in the plain loop
    log = simulate_network(cfg)
    # 0, 0.06; the trigger at 0.10 (before the packet due at 0.12); then every 0.06 from it:
    # 0.16 (the trigger there finds a packet due: nothing more), 0.22, ..., 0.94
    want = [0.0, 0.06] + [round(0.10 + 0.06 * k, 2) for k in range(15)]
    np.testing.assert_allclose(log.gen_time_s, want, atol=1e-12)
    # T_s(t) is the realised interval: 0.06, 0.04, then 0.06 (and 0.06 after 0.94)
    np.testing.assert_allclose(np.unique(np.round(log.ts_s, 9)), [0.04, 0.06], atol=1e-12)
    # J_rate = w_rate * mean T_f / T_s = 0.08 * 0.017 * 17 intervals of the 1 s window
    # (each interval contributes its length / its length) = 0.08 * 0.289 = 0.02312
    assert comm_metrics(log, cfg)["J_rate"] == pytest.approx(0.02312, rel=1e-9)


def _consts(**kw) -> EventConsts:
    base = {"tick_s": 0.004, "max_period_s": 0.12, "min_gap_s": 0.024,
            "on_command_change": True, "age_threshold_s": 0.2, "error_threshold_m": 0.001,
            "segment_s": 10.0, "n_segments": 20}  # fmt: skip
    return EventConsts(**{**base, **kw})


def _view(age, err, t=1.0):
    return SimpleNamespace(time_s=t, command_age_s=np.array(age),
                           formation_error_m=np.array(err))  # fmt: skip


def test_plant_rules():
    calm = _view([0.0, 0.15, 0.195, 0.05], [0.0008, 0.0009, 0.0007, 0.0008])
    c = _consts()
    # the oldest command: 0.195 + 0.004 s since the view = 0.199 <= 0.2; errors <= 1 mm
    assert not plant_rule_fires(1.004, calm, c)
    # 0.195 + 0.006 = 0.201 > 0.2
    assert plant_rule_fires(1.006, calm, c)
    assert not plant_rule_fires(1.006, calm, _consts(age_threshold_s=0.0))  # rule off
    bent = _view([0.0, 0.1, 0.1, 0.1], [0.0008, 0.0011, 0.0007, 0.0008])
    assert plant_rule_fires(1.0, bent, c)  # 1.1 mm > 1 mm
    assert not plant_rule_fires(1.0, bent, _consts(error_threshold_m=0.0))
    assert not plant_rule_fires(1.0, None, c)  # no plant: no plant rule


def test_send_now_rules():
    pol, bent = EventTriggered(), _view([0.0, 0.1, 0.1, 0.1], [0.0, 0.002, 0.0, 0.0])
    c = _consts()
    # a plant rule waits min_gap = 24 ms after the last packet
    assert not pol.send_now(1.020, 1.0, None, c, bent)
    assert pol.send_now(1.024, 1.0, None, c, bent)
    # a command change (segment 0 -> 1 at 10 s) sends at once, min_gap or not
    assert pol.send_now(10.0, 9.99, None, c, None)
    assert not pol.send_now(10.0, 9.99, None, _consts(on_command_change=False), None)
    assert not pol.send_now(9.996, 9.99, None, c, None)


def test_bad_gaps_are_config_errors():
    cfg = scenario_config("S1", overrides={"sampling.policy": "event_triggered",
                                           "sampling.params.min_gap_s": 0.2})  # fmt: skip
    with pytest.raises(ConfigError, match="min_gap_s=0.2 must not exceed"):
        prepare(cfg)


def test_command_changes_and_minimum_rate_alone():
    # both plant rules off, no plant: a packet every 0.12 s, and one at each change
    cfg = scenario_config("S1", overrides={
        "sampling.policy": "event_triggered", "mission.n_segments": 3,
        "sampling.params.age_threshold_s": 0.0, "sampling.params.error_threshold_m": 0.0,
    })  # fmt: skip
    log = ReferenceLoop(prepare(cfg)).finish()
    # each 10 s segment: 0.12 k < 10 for k = 0..83 (83 * 0.12 = 9.96): 84 packets, 3 segments
    assert len(log.gen_time_s) == 252
    gaps = np.round(np.diff(log.gen_time_s), 9)
    # 0.12 s throughout, except 10 - 9.96 = 0.04 s before each change
    assert sorted(set(gaps.tolist())) == [0.04, 0.12]
    np.testing.assert_allclose(log.gen_time_s[[84, 168]], [10.0, 20.0], atol=0)


@pytest.fixture(scope="module")
def with_plant():
    """The policy with the plant, 30 s (three segments), run twice with one seed; third, the
    same with the formation-error rule off (the age rule alone)."""
    plants = Plants()
    ov = {"sampling.policy": "event_triggered", "mission.n_segments": 3}
    age_only = {**ov, "sampling.params.error_threshold_m": 0.0}
    runs = [carrynet.run("S1", seed=5, overrides=ov, plants=plants) for _ in range(2)]
    return [*runs, carrynet.run("S1", seed=5, overrides=age_only, plants=plants)]


def test_sends_at_every_command_change_and_at_the_minimum_rate(with_plant):
    res = with_plant[0]
    gen = res.packets["gen_time_s"].to_numpy()
    gen_ns = np.rint(gen * 1e9).astype(np.int64)
    # a packet at each change of the command (10 s and 20 s), exactly
    assert {10_000_000_000, 20_000_000_000} <= set(gen_ns.tolist())
    gaps_ns = np.diff(gen_ns)
    # never silent longer than max_period_s = 0.12 s
    assert gaps_ns.max() <= 120_000_000
    # an interval shorter than min_gap_s = 24 ms ends at a command change
    short = np.nonzero(gaps_ns < 24_000_000)[0]
    assert set(gen_ns[short + 1].tolist()) <= {10_000_000_000, 20_000_000_000}
    # the plant rules fired: more than the 252 packets of changes and minimum rate alone
    assert len(gen) > 252
    # the age rule alone (the formation-error rule off, the fixture's third run): a packet
    # that opens a firing (more than min_gap + a tick = 28 ms after the last; the one 24 ms
    # later comes from the plant view's lag) is sent when a follower's command is older than
    # age_threshold_s = 0.2 s. The trace samples every 10 ms, so its age may be up to one
    # sample low: each shows an age above 0.2 - 0.011 = 0.189 s (a threshold of 0.1 s sends
    # at about 0.1 s and fails), and there are such packets.
    fired = [(tp, a) for tp, gap, a in _age_rule_packets(with_plant[2]) if gap > 0.028 + 1e-9]
    assert len(fired) >= 5
    assert min(a for _, a in fired) > 0.189, fired
    # and not later than needed: below 0.2 + 0.004 (a tick) + 0.011 = 0.215 s
    assert max(a for _, a in fired) < 0.215, fired


def _age_rule_packets(res, max_period_s=0.12):
    """(time, gap from the last packet, the oldest follower command age then) of each packet
    that neither a command change (every 10 s) nor the minimum rate explains: sent by a plant
    rule. The age is the trace's at its last 10 ms sample before the packet, advanced to the
    packet's time."""
    tr, gen = res.trace, res.packets["gen_time_s"].to_numpy()
    t = tr["time_s"].to_numpy()
    n = sum(c.endswith("_cmd_age_s") for c in tr.columns)
    ages = np.column_stack([tr[f"r{i}_cmd_age_s"].to_numpy() for i in range(n)])
    out = []
    for k in range(1, len(gen)):
        tp, gap = gen[k], gen[k] - gen[k - 1]
        if abs(tp - round(tp / 10.0) * 10.0) < 1e-9 or gap >= max_period_s - 1e-9:
            continue
        j = np.searchsorted(t, tp, side="right") - 1
        followers = [i for i in range(n) if i != int(tr["leader"].iloc[j])]
        out.append((tp, gap, float(ages[j, followers].max()) + (tp - t[j])))
    return out


def test_same_seed_same_result(with_plant):
    a, b = with_plant[:2]
    assert a.packets.equals(b.packets)
    assert {k: v for k, v in a.summary.items() if k != "wall_s"} == {
        k: v for k, v in b.summary.items() if k != "wall_s"
    }
