"""The joint-loss statistic of per-(packet, receiver) outcomes (carrynet.analysis.receivers),
on hand-made logs with hand-derived values, and the parametric channel's shared fate."""

import math

import numpy as np
import pytest

from carrynet.analysis.receivers import joint_loss, lost_matrix, pair_losses

S = -1  # the sender's code in rx_status


def test_independent_followers_have_no_correlation():
    # robot 0 sends every packet; followers 1 and 2 see all four (lost1, lost2) combinations
    # once: p1 = p2 = 2/4 = 0.5, p_both = 1/4 = 0.25 = p1 p2: phi = 0, lift = 1.
    # 1 erased, 2 late, 3 dropped are all lost; 0 delivered is not.
    st = np.array([[S, 0, 0], [S, 0, 1], [S, 2, 0], [S, 3, 1]])
    (pair,) = pair_losses(st)  # pairs (0, 1), (0, 2) have no packet robot 0 did not send
    assert (pair.i, pair.j, pair.packets) == (1, 2, 4)
    assert (pair.p_i, pair.p_j, pair.p_both) == (0.5, 0.5, 0.25)
    assert pair.independent == 0.25 and pair.phi == 0.0 and pair.lift == 1.0


def test_perfectly_correlated_followers_have_phi_one():
    # one packet lost by both, three by neither: p = 1/4, p_both = 1/4, p^2 = 1/16;
    # phi = (1/4 - 1/16) / sqrt(1/4 * 3/4 * 1/4 * 3/4) = (3/16) / (3/16) = 1; lift = 1/p = 4
    st = np.array([[S, 1, 1], [S, 0, 0], [S, 0, 0], [S, 0, 0]])
    (pair,) = pair_losses(st)
    assert (pair.p_i, pair.p_j, pair.p_both) == (0.25, 0.25, 0.25)
    assert pair.phi == pytest.approx(1.0, abs=1e-15) and pair.lift == 4.0


def test_pairs_count_only_the_packets_neither_sent_and_the_selection():
    # N = 3, senders 0, 1, 2, 0. Pair (0, 1): packet 2 only (sender 2), lost by 0 alone:
    # p0 = 1, p1 = 0, p_both = 0 (phi nan: an indicator is constant). Pair (0, 2): packet 1,
    # both lost: p = 1, phi nan. Pair (1, 2): packets 0 and 3, robot 1 lost packet 0 and
    # robot 2 lost both: p1 = 1/2, p2 = 1, p_both = 1/2.
    st = np.array([[S, 1, 1], [1, S, 1], [1, 0, S], [S, 0, 1]])
    p01, p02, p12 = pair_losses(st)
    assert (p01.i, p01.j, p01.packets, p01.p_i, p01.p_j, p01.p_both) == (0, 1, 1, 1.0, 0.0, 0.0)
    assert math.isnan(p01.phi) and math.isnan(p01.lift)
    assert (p02.packets, p02.p_both) == (1, 1.0) and math.isnan(p02.phi)
    assert (p12.packets, p12.p_i, p12.p_j, p12.p_both) == (2, 0.5, 1.0, 0.5)
    # selecting packets 0 and 3 leaves pair (1, 2) alone
    (only,) = pair_losses(st, np.array([True, False, False, True]))
    assert (only.i, only.j, only.packets) == (1, 2, 2)
    # the summary: p_lost = mean over pairs of (p_i + p_j) / 2 = (0.5 + 1 + 0.75) / 3 = 0.75,
    # p_both = (0 + 1 + 0.5) / 3 = 0.5, independent = (0 + 1 + 0.5) / 3 = 0.5; phi: none defined
    j = joint_loss(st)
    assert (j.pairs, j.p_lost, j.p_both, j.independent) == (3, 0.75, 0.5, 0.5)
    assert math.isnan(j.phi) and j.lift == 1.0
    lost, follower = lost_matrix(st)
    assert lost.sum() == 6 and follower.sum() == 8


def test_mixed_shared_and_independent_loss_hand_case():
    # 8 packets from robot 0 to followers 1, 2: 2 lost by both (a collision), 1 lost by 1
    # alone, 1 by 2 alone, 4 by neither. p1 = p2 = 3/8, p_both = 2/8 = 1/4, p1 p2 = 9/64;
    # phi = (16/64 - 9/64) / (3/8 * 5/8) = (7/64) / (15/64) = 7/15; lift = (1/4) / (9/64) = 16/9
    st = np.array([[S, 1, 1], [S, 1, 1], [S, 1, 0], [S, 0, 1]] + [[S, 0, 0]] * 4)
    (pair,) = pair_losses(st)
    assert pair.p_both == 0.25 and pair.independent == 9 / 64
    assert pair.phi == pytest.approx(7 / 15, rel=1e-12)
    assert pair.lift == pytest.approx(16 / 9, rel=1e-12)
    j = joint_loss(st)
    assert j.phi == pytest.approx(7 / 15, rel=1e-12) and j.p_lost == 0.375


def test_no_pair_is_all_nan():
    j = joint_loss(np.array([[S, 0]]))
    assert j.pairs == 0 and math.isnan(j.p_lost) and math.isnan(j.phi)


def test_the_parametric_channel_is_one_shared_fate():
    """Every receiver of the parametric channel holds the packet's one fate: phi = 1 for
    every follower pair, p_both = p_i = p_j."""
    from carrynet.api import run

    res = run("S0", seed=3, comm_only=True)
    st = res.log.receiver_status(res.config.n_robots)
    pairs = pair_losses(st)
    # S0's leader is robot 0 for the whole run: the pairs of followers 1, 2, 3
    assert [(p.i, p.j) for p in pairs] == [(1, 2), (1, 3), (2, 3)]
    for p in pairs:
        assert 0.0 < p.p_i < 1.0
        assert p.p_i == p.p_j == p.p_both
        assert p.phi == pytest.approx(1.0, rel=1e-12)
