"""The oracle schedule (``sampling.policy = "oracle"``, ``docs/model.md`` §9): per-phase
optimum by brute force, the compiled policy against the reference loop, its schedule against
the closed form's enumeration, and its closed form against the simulator."""

import math

import numpy as np
import pytest

from carrynet.analysis import analyze, oracle_periods_s
from carrynet.analysis.closed_form import phase_in_schedule
from carrynet.analysis.model import generation_schedule, to_ns
from carrynet.analysis.oracle import oracle_tick_ns
from carrynet.errors import ConfigError
from carrynet.net.network import simulate_network
from carrynet.net.oracle import OracleConsts, oracle_tick
from carrynet.net.packets import DELIVERED, DROPPED
from carrynet.profiles import Phase
from carrynet.scenarios import scenario_config

FIELDS = ("gen_time_s", "sender", "tx_time_s", "delay_s", "status", "ts_time_s", "ts_s",
          "dhat_time_s", "dhat_s")  # fmt: skip
# S0 N=4 (T_max everywhere), N=2 nominal (it switches: 0.108 s while congested), and a
# J_rate-free objective whose optimum is inside the bounds (0.068 s = 4 T_f: no slot wait)
CASES = [
    ("S0", "nominal", 4, {}),
    ("S0", "harsh", 4, {}),
    ("S0", "nominal", 2, {}),
    ("Baseline", "harsh", 4, {"metrics.w_rate": 0.0}),
    ("S0", "harsh", 4, {"metrics.w_rate": 0.0}),
]


def _cfg(scenario, profile, n, ov, policy="oracle"):
    return scenario_config(
        scenario, profile=profile, n_robots=n, overrides={**ov, "sampling.policy": policy}
    )


@pytest.mark.parametrize("case", CASES)
def test_oracle_period_beats_every_slot_multiple(case):
    cfg = _cfg(*case)
    periods = oracle_periods_s(cfg)
    s, slot = cfg.sampling, cfg.frame.slot_s
    grid = [k * slot for k in range(math.ceil(s.t_min_s / slot), math.floor(s.t_max_s / slot) + 1)]
    tick, n = oracle_tick_ns(cfg), len(periods)
    for k, p in enumerate(periods):
        assert s.t_min_s <= p <= s.t_max_s
        assert p / slot == pytest.approx(round(p / slot), abs=1e-9)
        best = phase_in_schedule(cfg, k, periods, tick).J_combined
        for q in grid:  # the phases before k at the oracle's periods, phase k (and on) at q
            other = phase_in_schedule(cfg, k, [*periods[:k], *([q] * (n - k))], tick)
            assert best <= other.J_combined + 1e-15, (k, p, q)


def test_known_optima():
    assert oracle_periods_s(_cfg(*CASES[0])) == pytest.approx([0.12] * 3)
    assert oracle_periods_s(_cfg(*CASES[2])) == pytest.approx([0.12, 0.108, 0.12])
    assert oracle_periods_s(_cfg(*CASES[4])) == pytest.approx([0.068] * 3)


def test_oracle_tick_by_hand():
    c = OracleConsts(0.0, 5.0, 9.0, 9.0, 9.0, 9.0, 9.0, 9.0,
                     0.1, 0.2, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3)  # fmt: skip
    state = np.zeros(1)
    got = [oracle_tick(t, math.nan, state, c) for t in (0.0, 4.999, 5.0, 8.0, 9.0, 1e6)]
    assert got == [0.1, 0.1, 0.2, 0.2, 0.3, 0.3]
    assert oracle_tick.py_func(5.0, 0.0, state, c) == 0.2


def test_compiled_equals_reference_and_the_closed_forms_schedule():
    cfg = _cfg(*CASES[2]).replace(seed=3)
    compiled, reference = simulate_network(cfg), simulate_network(cfg, force_reference=True)
    for f in FIELDS:
        assert np.array_equal(getattr(compiled, f), getattr(reference, f), equal_nan=True), f
    # the enumerated schedule is the run's: generation times and the T_s step function
    periods = oracle_periods_s(cfg)
    starts = np.array([p.start_s for p in cfg.channel.phases])
    sched = generation_schedule(to_ns(cfg.horizon_s), starts, periods, oracle_tick_ns(cfg))
    assert np.array_equal(sched.gen_ns * 1e-9, compiled.gen_time_s)
    change = np.flatnonzero(np.diff(compiled.ts_s)) + 1
    assert compiled.ts_time_s[change] == pytest.approx(sched.ts_time_s[1:])  # 60.003, 120.006
    assert compiled.ts_s[0] == periods[0] and set(compiled.ts_s) == set(periods)


def test_closed_form_matches_the_simulated_oracle():
    """The oracle's closed form is exact (no steady-state approximation): loss, mean delay
    and C_comm per phase and mission within 3 SE of 20 seeds."""
    cfg = _cfg(*CASES[2])
    res = analyze(cfg)
    assert not res.steady_state and res.periods_s == res.oracle_periods_s
    assert res.oracle_J_combined == res.mission.J_combined
    m, groups = cfg.metrics, [*res.phases, res.mission]
    vals = {(r.name, k): [] for r in groups for k in ("loss_rate", "mean_delay_s", "C_comm")}
    for seed in range(20):
        log = simulate_network(cfg.replace(seed=seed))
        for r in groups:
            sel = (log.gen_time_s >= r.start_s) & (log.gen_time_s < r.end_s)
            st = log.status[sel]
            d = log.delay_s[sel][st != DROPPED]
            loss = 1.0 - np.mean(st == DELIVERED)
            vals[r.name, "loss_rate"].append(loss)
            vals[r.name, "mean_delay_s"].append(d.mean())
            vals[r.name, "C_comm"].append(m.alpha * loss + m.beta * d.mean())
    for r in groups:
        for key in ("loss_rate", "mean_delay_s", "C_comm"):
            v = vals[r.name, key]
            se = np.std(v, ddof=1) / math.sqrt(len(v))
            assert abs(np.mean(v) - getattr(r, key)) <= 3 * se, (r.name, key)


def test_oracle_is_no_worse_than_s0_per_phase():
    for profile in ("nominal", "harsh"):
        oracle = analyze(_cfg("S0", profile, 4, {}))
        s0 = analyze(scenario_config("S0", profile=profile))
        for a, b in zip(oracle.phases, s0.phases, strict=True):
            assert a.J_combined <= b.J_combined


def test_oracle_refusals():
    cfg = scenario_config("S0", overrides={"sampling.policy": "oracle"})
    with pytest.raises(ConfigError, match="oracle.*channel.loss_model='gilbert_elliott'"):
        simulate_network(cfg.with_overrides({"channel.loss_model": "gilbert_elliott"}))
    phases = [Phase(float(i), 0.0, 0.02, 0.015, 0.0) for i in range(9)]
    with pytest.raises(ConfigError, match="at most 8 channel phases"):
        simulate_network(cfg.with_phases(phases))
