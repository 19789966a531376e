"""Loss models: Bernoulli (the paper's) and Gilbert-Elliott bursts at equal mean loss."""

import numpy as np
import pytest

from carrynet.errors import ConfigError
from carrynet.net.loss import ge_transition
from carrynet.net.network import simulate_network
from carrynet.profiles import Phase
from carrynet.scenarios import scenario_config


def test_transition_probabilities_by_hand():
    # L = 0.2, B = 5: r = 1/5 = 0.2; p = 0.2 * 0.2 / 0.8 = 0.05; p/(p+r) = 0.05/0.25 = 0.2
    p, r = ge_transition(0.2, 5.0)
    assert (p, r) == (pytest.approx(0.05), pytest.approx(0.2))
    assert p / (p + r) == pytest.approx(0.2)
    # B = 1: r = 1, p = L / (1 - L); L = 0.5 is the largest reachable (p = 1)
    assert ge_transition(0.5, 1.0) == (pytest.approx(1.0), 1.0)


def _cfg(burst, loss=0.2, seed=0, model="gilbert_elliott"):
    ov = {
        "channel.loss_model": model,
        "channel.p_loss": loss,
        "channel.d_max_s": 10.0,  # no deadline misses: erasure alone
        "mission.n_segments": 100,  # 1,000 s at T_s = 0.06: 16,667 packets a run
    }
    if model == "gilbert_elliott":
        ov["channel.loss_params.burst_packets"] = burst
    cfg = scenario_config("S0", seed=seed, overrides=ov)
    return cfg.with_phases([Phase(0.0, 0.0, 0.0, 0.001, 0.0)])


def _runs(lost):
    """Lengths of the runs of consecutive True."""
    edges = np.diff(np.concatenate(([0], lost.astype(np.int8), [0])))
    return np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)


@pytest.mark.parametrize("burst", [1.0, 2.0, 5.0, 10.0])
def test_stationary_loss_and_mean_burst(burst):
    losses, bursts = [], []
    for seed in range(4):
        lost = simulate_network(_cfg(burst, seed=seed)).status == 1
        losses.append(lost.mean())
        bursts.append(_runs(lost))
    b = np.concatenate(bursts)
    # stationary loss p/(p+r) = 0.2; the runs are independent, so the standard error of the
    # loss is about sd(run length + gap) / mean(cycle) / sqrt(n cycles): use 4 seeds' spread
    se = np.std(losses, ddof=1) / 2
    assert abs(np.mean(losses) - 0.2) < max(4 * se, 0.01)
    # burst lengths are geometric with mean 1/r = B, variance (1 - r) / r^2
    r = 1 / burst
    assert abs(b.mean() - burst) < 4 * np.sqrt((1 - r) / r**2 / b.size) + 1e-12


def test_own_stream_leaves_the_other_draws_alone():
    ge, be = simulate_network(_cfg(5.0)), simulate_network(_cfg(5.0, model="bernoulli"))
    # same generation times and delays: only which packets are erased differs
    np.testing.assert_array_equal(ge.gen_time_s, be.gen_time_s)
    np.testing.assert_array_equal(ge.delay_s, be.delay_s)
    assert not np.array_equal(ge.status, be.status)


def test_kernel_equals_reference():
    cfg = scenario_config(
        "S2",
        seed=3,
        profile="harsh",
        overrides={"channel.loss_model": "gilbert_elliott", "channel.loss_params.burst_packets": 3},
    )
    fast, ref = simulate_network(cfg), simulate_network(cfg, force_reference=True)
    for f in ("gen_time_s", "sender", "delay_s", "status", "ts_s", "dhat_s"):
        np.testing.assert_array_equal(getattr(fast, f), getattr(ref, f), err_msg=f)


def test_unreachable_loss_and_bad_burst_are_one_line_errors():
    with pytest.raises(ConfigError, match=r"cannot give a phase's mean loss 0\.6"):
        simulate_network(_cfg(1.0, loss=0.6))
    with pytest.raises(ConfigError, match=r"burst_packets=0\.5 is out of range"):
        _cfg(0.5)


@pytest.mark.parametrize(
    "sets, message",
    [
        (["channel.loss_model=gilbert_elliott", "channel.loss_params.burst_packets=0.5"],
         "channel.loss_params.burst_packets=0.5 is out of range"),
        (["mac.params.clock_sigma_s=-0.001"], "mac.params.clock_sigma_s=-0.001 is out of range"),
        (["mac.name=tdma_negotiated", "mac.params.handover_frames=-1"],
         "mac.params.handover_frames=-1 is out of range"),
        (["mac.name=tdma_negotiated", "mac.params.p_collide=1.5"],
         "mac.params.p_collide=1.5 is out of range"),
    ],
)  # fmt: skip
def test_bad_values_of_the_new_parts_are_one_line_usage_errors(sets, message, capsys):
    from carrynet.cli import main

    args = ["run", "S2", "--comm-only"]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
