"""The closed form (``carrynet analyze``, ``docs/model.md`` §9): its formulas against the
network's, hand-derived small cases, parity with the simulator over 20 seeds (comm-only), the
FF+PI steady state, and the command line."""

import json
import math

import numpy as np
import pytest

from carrynet.analysis import analyze
from carrynet.analysis.closed_form import evaluate
from carrynet.analysis.distribution import csma_access, ewma_excess_sq, exp_uniform_cdf
from carrynet.analysis.model import (
    align_period_s,
    generation_schedule,
    phase_of,
    queue_delay_s,
    slot_periods_s,
    slot_wait_ns,
    to_ns,
)
from carrynet.analysis.steady_state import feedforward_period_s
from carrynet.cli import main
from carrynet.config import RunConfig
from carrynet.metrics import comm_metrics
from carrynet.net import channel, sampling
from carrynet.net.mac.csma import access
from carrynet.net.mac.tdma import next_slot_ns
from carrynet.net.network import simulate_network
from carrynet.net.packets import DELIVERED, DROPPED
from carrynet.profiles import Phase
from carrynet.scenarios import scenario_config

SEEDS = 20


# ---- the restated formulas agree with the network's ---------------------------------------
def test_model_formulas_match_the_network():
    rng = np.random.default_rng(1)
    t = rng.integers(0, 10**11, 300)
    i = rng.integers(0, 4, (300, 1))
    wait = slot_wait_ns(t, i, 4_000_000, 17_000_000)
    expect = [
        next_slot_ns(int(a), int(b), 4_000_000, 17_000_000) - a
        for a, b in zip(t, i[:, 0], strict=True)
    ]
    assert wait[:, 0].tolist() == expect
    for p in (0.017, 0.024, 0.06, 0.12, 0.01):
        for name, code in channel.QUEUE_MODELS.items():
            assert queue_delay_s(0.017, p, name) == channel.queue_delay_s(0.017, p, code)
    for p in (0.0, 0.021, 0.0301, 0.05, 0.119, 1.0):
        for hi in (0.12, 0.118):
            ours = align_period_s(p, 0.004, 0.022, hi)
            assert ours == sampling.align_period_s(p, 0.004, 0.022, hi)
    starts = np.array([0.0, 60.0, 120.0])
    for tn in (0, 59_999_999_999, 60_000_000_000, 130_000_000_000):
        assert phase_of(np.array([tn]), starts)[0] == channel.phase_index(tn * 1e-9, starts)
    cfg = scenario_config("S1")
    p = cfg.sampling.params
    for model, code in channel.QUEUE_MODELS.items():
        c = cfg.with_overrides({"channel.queue_model": model})
        assert feedforward_period_s(c) == sampling.feedforward_period_s(
            c.frame_s, p.target_s, p.b_floor_s, p.eps_s, code
        )
    # the reachable periods: 0.024 ... 0.120 s with 4 ms slots
    assert slot_periods_s(cfg) == pytest.approx(np.arange(6, 31) * 0.004)


def test_schedule_is_the_simulators():
    """The enumerated generation times of S0 are the simulator's, exactly."""
    cfg = scenario_config("S0")
    sched = generation_schedule(to_ns(cfg.horizon_s), np.array([0.0, 60.0, 120.0]), [0.06] * 3, 0)
    log = simulate_network(cfg)
    assert np.array_equal(sched.gen_ns * 1e-9, log.gen_time_s)


# ---- hand-derived cases -------------------------------------------------------------------
def test_exp_uniform_cdf_by_hand():
    # theta = 0.01, U[0, 0.02]: inside, F(0.01) = (1/0.02)(0.01 - 0.01 (1 - e^-1)) = e^-1 / 2
    # = 0.183940; beyond, F(0.03) = 1 - (0.01/0.02)(e^-1 - e^-3) = 1 - 0.5 (0.3678794 - 0.0497871)
    # = 1 - 0.5 * 0.318092 = 0.840954; below the support 0
    f = exp_uniform_cdf(np.array([-0.1, 0.0, 0.01, 0.03]), 0.01, 0.0, 0.02)
    assert f == pytest.approx([0.0, 0.0, 0.1839397, 0.8409538], abs=1e-7)
    # the limits: pure uniform, pure shifted exponential, a point
    assert exp_uniform_cdf(np.array([0.015]), 0.0, 0.01, 0.02)[0] == pytest.approx(0.5)
    assert exp_uniform_cdf(np.array([0.02]), 0.01, 0.01, 0.01)[0] == pytest.approx(1 - math.e**-1)
    assert exp_uniform_cdf(np.array([0.009, 0.01]), 0.0, 0.01, 0.01).tolist() == [0.0, 1.0]
    # it is the CDF of theta E + U: against quadrature of its density
    y = np.linspace(0.0, 0.2, 41)
    u = np.linspace(0.04, 0.10, 20001)
    numeric = [np.trapezoid(np.clip(1 - np.exp(-(v - u) / 0.04), 0, None), u) / 0.06 for v in y]
    assert exp_uniform_cdf(y, 0.04, 0.04, 0.10) == pytest.approx(numeric, abs=1e-6)


def _one_phase(n_robots, period_s, horizon_s, leader=0, **ov):
    """One phase (theta = 0.01 s, no jitter: U[0.01, 0.01]), p_loss 0.1, D_max 0.05 s."""
    base = {
        "mission.n_segments": 1,
        "mission.segment_s": horizon_s,
        "sampling.t_fixed_s": period_s,
        "channel.p_loss": 0.1,
        "channel.d_max_s": 0.05,
        "leadership.static_leader": leader,
    }
    cfg = RunConfig(n_robots=n_robots).with_overrides({**base, **ov})
    return cfg.with_phases([Phase(0.0, 0.01, 0.01, 0.01, 0.0, "only")])


def test_one_phase_deterministic_wait_by_hand():
    # N = 2: T_f = 2 * 4 + 1 = 9 ms; T_s = 18 ms = 2 T_f, leader 1 (slot at 4 ms): every packet
    # waits exactly W = 4 ms. rho = 9/18 = 0.5, D_q = 0.5 * 9 ms / 0.5 = 9 ms.
    # D = 0.004 + 0.009 + 0.01 + 0.01 E = 0.023 + 0.01 E.
    cfg = _one_phase(2, 0.018, 1.8, leader=1, **{"metrics.d_star_s": 0.03})
    ph = analyze(cfg).phases[0]
    assert ph.n_packets == 100 and ph.law.offsets_s == pytest.approx([0.013])
    assert ph.mean_delay_s == pytest.approx(0.033)  # 0.023 + 0.01
    # P(D > 0.05) = exp(-(0.05 - 0.023)/0.01) = e^-2.7 = 0.0672055
    assert 1 - ph.p_on_time == pytest.approx(math.exp(-2.7))
    # p95: 0.023 + 0.01 ln 20 = 0.0529573
    assert ph.p95_delay_s == pytest.approx(0.023 + 0.01 * math.log(20), abs=1e-9)
    # loss = 0.1 + 0.9 * 0.0672055 = 0.1604850; C_comm = 0.15 * 0.160485 + 0.15 * 0.033
    loss = 0.1 + 0.9 * math.exp(-2.7)
    assert ph.loss_rate == pytest.approx(loss)
    assert ph.C_comm == pytest.approx(0.15 * loss + 0.15 * 0.033)
    # J_rate = 0.08 * 9 / 18 = 0.04
    assert ph.J_rate == pytest.approx(0.04)
    # J_D: EWMA variance 0.01^2 (1 - 0.7)/(1 + 0.7) = 1.76471e-5, s = 4.20084e-3; m = 0.033 -
    # 0.03 = 0.003, z = 0.714143, Phi = 0.762431, phi = 0.309147:
    # (9e-6 + 1.76471e-5) 0.762431 + 0.003 * 4.20084e-3 * 0.309147 = 2.42126e-5; times 1.2
    j_d = ph.J_D
    assert j_d == pytest.approx(1.2 * 2.42126e-5, rel=1e-4)
    assert ph.J_combined == pytest.approx(ph.J_D + ph.J_rate + ph.C_comm)


def test_one_phase_periodic_wait_by_hand():
    # N = 2, T_f = 9 ms, T_s = 12 ms, leader 0 (slot at 0): t_j = 0, 12, 24, 36 ... ms wait
    # 0, 6 (to 18), 3 (to 27), 0 (36) ...: W uniform on {0, 3, 6} ms over 30 packets (0.36 s).
    # rho = 9/12 = 0.75, D_q = 0.75 * 9 / 0.25 = 27 ms; offsets 27, 30, 33 ms, each 1/3.
    ph = analyze(_one_phase(2, 0.012, 0.36)).phases[0]
    assert ph.law.offsets_s == pytest.approx([0.027, 0.030, 0.033])
    assert ph.law.weights == pytest.approx([1 / 3] * 3)
    # E[D] = 0.030 + 0.01 + 0.01 = 0.05; Var = Var W + theta^2 = 6e-6 + 1e-4
    assert ph.mean_delay_s == pytest.approx(0.05)
    assert ph.law.var_s2 == pytest.approx(6e-6 + 1e-4)
    # P(D <= 0.05) = mean over W of 1 - exp(-(0.05 - 0.01 - V)/0.01) with V = 27, 30, 33 ms
    p_on = np.mean([1 - math.exp(-(0.04 - v) / 0.01) for v in (0.027, 0.030, 0.033)])
    assert ph.p_on_time == pytest.approx(p_on)


def test_csma_access_by_hand():
    # p_busy 0.5, W0 = 2, n_bo = 1: stage 0 idle (0.5): 0 slots; stage 0 busy, +U{0,1}, stage 1
    # idle (0.25): 0 or 1 slot, 0.125 each; busy twice (0.25): dropped.
    # Transmitted: P(0) = (0.5 + 0.125)/0.75 = 5/6, P(1) = 1/6.
    offsets, weights, p_drop = csma_access(0.5, 2, 1, 0.002)
    assert offsets == pytest.approx([0.0, 0.002]) and weights == pytest.approx([5 / 6, 1 / 6])
    assert p_drop == pytest.approx(0.25)
    # the default [A7] against the MAC's own access function over many draws
    off, w, pd = csma_access(0.3, 2, 5, 0.002)
    rng = np.random.default_rng(3)
    draws = [access(rng.random(6), rng.random(6), 0.3, 2, 5, 0.002) for _ in range(40000)]
    delays = np.array([d for d, dropped in draws if not dropped])
    assert pd == pytest.approx(0.3**6) and np.mean([dr for _, dr in draws]) < 0.003
    assert delays.mean() == pytest.approx(float(np.dot(w, off)), rel=0.03)


def test_ewma_excess_limits():
    # no spread: the deterministic estimate max(0, m)^2
    assert ewma_excess_sq(0.08, 0.0, 0.7, 0.06) == pytest.approx(0.02**2)
    assert ewma_excess_sq(0.05, 0.0, 0.7, 0.06) == 0.0
    # far above the target: m^2 + s^2
    assert ewma_excess_sq(0.5, 1e-4, 0.7, 0.06) == pytest.approx(0.44**2 + 1e-4 * 0.3 / 1.7)


# ---- parity with the simulator ------------------------------------------------------------
def _sim_groups(cfg, groups):
    """Per seed and group ``(name, t0, t1, p95_cf)``: loss, mean delay, C_comm, the fraction
    of delays at or below the closed-form p95, P(D <= D_max)."""
    m = cfg.metrics
    rows = {g[0]: [] for g in groups}
    for seed in range(SEEDS):
        log = simulate_network(cfg.replace(seed=seed))
        for name, t0, t1, q95 in groups:
            sel = (log.gen_time_s >= t0) & (log.gen_time_s < t1)
            st = log.status[sel]
            d = log.delay_s[sel][st != DROPPED]
            loss = 1.0 - np.mean(st == DELIVERED)
            rows[name].append(
                {
                    "loss_rate": loss,
                    "mean_delay_s": d.mean(),
                    "C_comm": m.alpha * loss + m.beta * d.mean(),
                    "p95": np.mean(d <= q95),
                    "p_on_time": np.mean(d <= cfg.channel.d_max_s),
                }
            )
    return rows


def _within_3se(values, target):
    v = np.asarray(values)
    se = v.std(ddof=1) / math.sqrt(v.size)
    return abs(v.mean() - target) <= 3 * se, f"{v.mean():.6f} vs {target:.6f} (SE {se:.2g})"


@pytest.mark.parametrize("profile", ["nominal", "harsh"])
@pytest.mark.parametrize("scenario", ["S0", "Baseline"])
def test_closed_form_matches_simulation(scenario, profile):
    """Per phase and whole mission: loss, mean delay, C_comm, P(D <= D_max) within 3 SE of
    20 seeds; the simulated fraction of delays at or below the closed-form p95 within 3 SE
    of 0.95."""
    cfg = scenario_config(scenario, profile=profile)
    res = analyze(cfg)
    results = [*res.phases, res.mission]
    rows = _sim_groups(cfg, [(r.name, r.start_s, r.end_s, r.p95_delay_s) for r in results])
    for r in results:
        for key in ("loss_rate", "mean_delay_s", "C_comm", "p_on_time", "p95"):
            target = 0.95 if key == "p95" else getattr(r, key)
            ok, msg = _within_3se([x[key] for x in rows[r.name]], target)
            assert ok, f"{scenario} {profile} {r.name} {key}: {msg}"


def test_mission_summary_matches_comm_metrics_and_j_d_loosely():
    """The mission values against ``comm_metrics`` itself; ``J_D`` (normal approximation of
    the stationary EWMA) only loosely: it runs 5-15 % above the simulated time average."""
    cfg = scenario_config("S0", profile="harsh")
    res = analyze(cfg).mission
    sims = [comm_metrics(simulate_network(cfg.replace(seed=s)), cfg) for s in range(SEEDS)]
    for key in ("loss_rate", "mean_delay_s", "C_comm"):
        ok, msg = _within_3se([s[key] for s in sims], getattr(res, key))
        assert ok, f"{key}: {msg}"
    assert np.mean([s["J_rate"] for s in sims]) == pytest.approx(res.J_rate)
    assert np.mean([s["J_D"] for s in sims]) == pytest.approx(res.J_D, rel=0.2)


@pytest.mark.parametrize("leadership", ["random", "round_robin"])
def test_rotating_leader_at_a_fixed_period(leadership):
    """A random leader's slot wait is the uniform mixture over the slots (exact in
    expectation); round robin is deterministic."""
    cfg = scenario_config(
        "S2", overrides={"sampling.policy": "fixed", "leadership.policy": leadership}
    )
    res = analyze(cfg).mission
    rows = _sim_groups(cfg, [("mission", 0.0, cfg.horizon_s, res.p95_delay_s)])["mission"]
    for key in ("loss_rate", "mean_delay_s", "p95"):
        ok, msg = _within_3se([x[key] for x in rows], 0.95 if key == "p95" else getattr(res, key))
        assert ok, f"{leadership} {key}: {msg}"


def test_evaluation_window():
    """A window of 30-90 s: half of 'good' and half of 'congested'."""
    cfg = scenario_config(
        "S0", overrides={"metrics.window_start_s": 30.0, "metrics.window_end_s": 90.0}
    )
    res = analyze(cfg)
    assert [(r.name, r.start_s, r.end_s) for r in res.phases] == [
        ("good", 30.0, 60.0),
        ("congested", 60.0, 90.0),
    ]
    assert res.mission.n_packets == 1000
    sims = [comm_metrics(simulate_network(cfg.replace(seed=s)), cfg) for s in range(SEEDS)]
    ok, msg = _within_3se([s["loss_rate"] for s in sims], res.mission.loss_rate)
    assert ok, msg


# ---- adaptive scenarios: the steady state ---------------------------------------------------
def test_ffpi_steady_state():
    nominal = analyze(scenario_config("S1"))
    assert nominal.steady_state
    assert nominal.periods_s == pytest.approx([0.028, 0.12, 0.028])
    kinds = [r.extra["steady_state_kind"] for r in nominal.phases]
    assert kinds == ["root", "T_max", "root"]
    # at the root, E[D] meets L* = 0.06 s inside the deadband (5 ms)
    assert abs(nominal.phases[0].mean_delay_s - 0.06) < 0.005
    harsh = analyze(scenario_config("S2", profile="harsh"))
    assert harsh.periods_s == pytest.approx([0.12] * 3)
    # the simulated controller settles there: its period over 30-60 s, 20 seeds
    cfg = scenario_config("S1")
    late_good = []
    for seed in range(SEEDS):
        log = simulate_network(cfg.replace(seed=seed))
        keep = (log.ts_time_s >= 30.0) & (log.ts_time_s < 60.0)
        late_good.append(np.median(log.ts_s[keep]))
    assert np.median(late_good) == pytest.approx(0.028, abs=0.0041)


def test_evaluate_takes_any_schedule():
    """Different periods per phase: packets and J_rate follow the schedule."""
    cfg = scenario_config("S0")
    sched = generation_schedule(to_ns(200.0), np.array([0.0, 60.0, 120.0]), [0.03, 0.12, 0.06], 0)
    res = evaluate(cfg, sched, [0.03, 0.12, 0.06])
    assert [r.n_packets for r in res[:3]] == [2000, 500, 1334]
    assert res[1].J_rate == pytest.approx(0.08 * 0.017 / 0.12)
    # mission J_rate: time average of T_f / T_s
    tf = 0.017
    mean_rate = (60 * tf / 0.03 + 60 * tf / 0.12 + 80 * tf / 0.06) / 200
    assert res[3].J_rate == pytest.approx(0.08 * mean_rate)


# ---- the command line -----------------------------------------------------------------------
def test_cli_json(tmp_path, capsys):
    out = tmp_path / "a.json"
    assert main(["analyze", "S0", "--profile", "harsh", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    keys = {"loss_rate", "mean_delay_s", "p95_delay_s", "C_comm", "J_combined", "J_rate", "J_D"}
    assert keys | {"phases", "steady_state", "p_on_time"} <= set(data)
    assert data["steady_state"] is False and data["profile"] == "harsh"
    assert [p["name"] for p in data["phases"]] == ["good", "congested", "recovery"]
    assert all(keys | {"name", "p_on_time"} <= set(p) for p in data["phases"])
    text = capsys.readouterr().out
    assert "congested" in text and "mission" in text and "oracle" in text


def test_cli_adaptive_says_steady_state(capsys):
    assert main(["analyze", "S1", "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["steady_state"] is True
    assert data["phases"][1]["steady_state_kind"] == "T_max"
    assert main(["analyze", "S2", "--robots", "6"]) == 0
    assert "steady state" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, fragment",
    [
        (
            ["--plugin", "examples/slotted_aloha.py", "--set", "mac.name=slotted_aloha"],
            "mac.name='slotted_aloha'",
        ),
        (["--set", "channel.loss_model=gilbert_elliott"], "channel.loss_model='gilbert_elliott'"),
        (
            ["--plugin", "examples/custom_sampling.py", "--set", "sampling.policy=aimd"],
            "sampling.policy='aimd'",
        ),  # fmt: skip
    ],
)
def test_cli_refuses_what_it_has_no_closed_form_for(args, fragment, capsys):
    assert main(["analyze", "S0", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0] and "no closed form" in err[0], err
