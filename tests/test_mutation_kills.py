"""Hand-derived values of the channel's and the metrics' small functions, at their edges: the
tests that kill the mutants the other tests let survive (``python -m tests.mutation``). Each
expected value has its arithmetic in a comment; the compiled (``*_nb``) forms must agree."""

from __future__ import annotations

import numpy as np
import pytest

from carrynet import metrics
from carrynet.net import channel
from carrynet.profiles import Phase


@pytest.mark.parametrize("fn", [channel.utilisation, channel.utilisation_nb])
def test_utilisation_is_capped(fn):
    assert fn(0.016, 0.064) == pytest.approx(0.25)  # 16 / 64
    assert fn(0.06, 0.05) == 0.95  # 1.2, capped at RHO_CAP
    assert fn(0.095, 0.1) == pytest.approx(0.95)  # exactly at the cap
    assert channel.RHO_CAP == 0.95


@pytest.mark.parametrize("fn", [channel.queue_delay_s, channel.queue_delay_s_nb])
def test_queue_delay_paper_and_md1(fn):
    # rho = 0.016 / 0.064 = 0.25: paper 0.25 x 0.016 / 0.75 = 5.333 ms; M/D/1 half of it
    assert fn(0.016, 0.064, 0) == pytest.approx(0.016 / 3)
    assert fn(0.016, 0.064, 1) == pytest.approx(0.016 / 6)
    # saturated: rho = 0.95: paper 0.95 x 0.06 / 0.05 = 1.14 s; M/D/1 0.57 s
    assert fn(0.06, 0.05, 0) == pytest.approx(1.14)
    assert fn(0.06, 0.05, 1) == pytest.approx(0.57)
    # "none": no queue term (the calibrated form of a channel whose queue ns-3 measures)
    assert fn(0.016, 0.064, 2) == 0.0
    assert fn(0.06, 0.05, 2) == 0.0
    assert channel.QUEUE_MODELS == {"paper": 0, "md1": 1, "none": 2}


@pytest.mark.parametrize("fn", [channel.phase_index, channel.phase_index_nb])
def test_phase_index_at_the_boundaries(fn):
    starts = np.array([0.0, 60.0, 120.0])
    got = [fn(t, starts) for t in (-1.0, 0.0, 59.999, 60.0, 119.9, 120.0, 500.0)]
    assert got == [0, 0, 0, 1, 1, 2, 2]  # the last phase whose start is <= t
    assert fn(5.0, np.array([0.0])) == 0


@pytest.mark.parametrize("fn", [channel.base_delay_s, channel.base_delay_s_nb])
def test_base_delay_from_the_raw_draws(fn):
    # theta E + j0 + (j1 - j0) U = 0.015 x 2 + 0 + 0.02 x 0.5 = 0.04
    assert fn(2.0, 0.5, 0.015, 0.0, 0.02) == pytest.approx(0.04)
    # E = 0, U = 0: j0 = 0.01; U = 1: j1 = 0.03
    assert fn(0.0, 0.0, 0.015, 0.01, 0.03) == pytest.approx(0.01)
    assert fn(0.0, 1.0, 0.015, 0.01, 0.03) == pytest.approx(0.03)
    assert fn(1.0, 0.25, 0.02, 0.01, 0.05) == pytest.approx(0.04)  # 0.02 + 0.01 + 0.01


def test_phase_table_combines_the_losses():
    phases = (Phase(0.0, 0.0, 0.02, 0.015, 0.0, "good"), Phase(60.0, 0.05, 0.12, 0.05, 0.3, "bad"),
              Phase(120.0, 0.01, 0.03, 0.02, 0.99, "worst"))  # fmt: skip
    t = channel.PhaseTable.from_phases(phases, 0.05, 0.1)
    # min(1, 0.05 + extra) then 1 - (1 - p)(1 - 0.1): 1 - 0.95 x 0.9 = 0.145,
    # 1 - 0.65 x 0.9 = 0.415, min(1, 1.04) = 1 -> 1
    np.testing.assert_allclose(t.p_erase, [0.145, 0.415, 1.0])
    np.testing.assert_array_equal(t.start_s, [0.0, 60.0, 120.0])
    np.testing.assert_array_equal(t.jitter_lo_s, [0.0, 0.05, 0.01])
    np.testing.assert_array_equal(t.jitter_hi_s, [0.02, 0.12, 0.03])
    np.testing.assert_array_equal(t.exp_mean_s, [0.015, 0.05, 0.02])
    for a in (t.start_s, t.jitter_lo_s, t.jitter_hi_s, t.exp_mean_s, t.p_erase):
        assert a.dtype == np.float64
    # no MAC loss: p_loss + extra alone
    np.testing.assert_allclose(channel.PhaseTable.from_phases(phases, 0.05).p_erase,
                               [0.05, 0.35, 1.0])  # fmt: skip


def test_fairness_indices_on_integers_and_flags():
    # integers whose squares overflow int64 (4e9^2 = 1.6e19 > 9.2e18) and booleans: the
    # indices are computed in float64
    big = [4_000_000_000, 4_000_000_000]
    assert metrics.jain(big) == 1.0 and metrics.gini(big) == 0.0 and metrics.cov(big) == 0.0
    flags = np.array([True, False, False, False])
    # Jain (1)^2 / (4 x 1) = 0.25; Gini: 6 ordered pairs differ by 1, 6 / (2 x 16 x 0.25) = 0.75
    assert metrics.jain(flags) == pytest.approx(0.25)
    assert metrics.gini(flags) == pytest.approx(0.75)
    assert metrics.cov(flags) == pytest.approx(np.sqrt(3.0))  # sd sqrt(3)/4 over mean 1/4
    assert metrics.jain([0, 0]) == 1.0 and metrics.gini([0, 0]) == 0.0
    assert metrics.cov([0, 0]) == 0.0


def test_step_mean_refuses_an_empty_window():
    with pytest.raises(ValueError, match="^empty evaluation window$"):
        metrics.step_mean(np.array([0.0]), np.array([1.0]), 5.0, 5.0)
    # 1 on [0, 2), 3 on [2, 4): mean 2 over [0, 4); before t_s[0] = 1: 'before' = 7
    assert metrics.step_mean(np.array([1.0, 2.0]), np.array([1.0, 3.0]), 0.0, 4.0, 7.0) == (
        pytest.approx((7 * 1 + 1 * 1 + 3 * 2) / 4)
    )


def test_leader_stints_at_the_window_edges():
    leaders = np.array([0, 1, 1, 3, 0, 1])  # epochs of 10 s
    # [30, 60) covers epochs 3, 4, 5: leaders 3, 0, 1 -> 3 stints (epoch 2 is outside)
    assert metrics.leader_stints(leaders, 10.0, 30.0, 60.0) == 3
    # [0, 30): 0, 1, 1 -> 2 stints (the repeated 1 is one stint)
    assert metrics.leader_stints(leaders, 10.0, 0.0, 30.0) == 2
    # [10, 30): 1, 1 -> 1 stint; [25, 35): epochs 2 and 3 -> 2
    assert metrics.leader_stints(leaders, 10.0, 10.0, 30.0) == 1
    assert metrics.leader_stints(leaders, 10.0, 25.0, 35.0) == 2
    # beyond the schedule: none; the whole of it: 0|1 1|3|0|1 -> 5
    assert metrics.leader_stints(leaders, 10.0, 60.0, 80.0) == 0
    assert metrics.leader_stints(leaders, 10.0, 0.0, 200.0) == 5
    assert metrics.leader_stints(np.array([2, 2, 2]), 10.0, 0.0, 30.0) == 1
