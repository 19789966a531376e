"""Closed form of the expected Jain index of uniform random leader reassignment
(``carrynet.analysis.rotation``), against hand values and Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest

from carrynet.analysis.rotation import effective_stints, random_jain_bound, random_jain_mean


def test_hand_values():
    # N=2, K=2: counts (2,0) or (0,2) w.p. 1/2 -> J = 4 / (2 * 4) = 1/2; (1,1) w.p. 1/2 -> 1
    assert random_jain_mean(2, 2) == pytest.approx(0.75, rel=1e-12)
    # N=2, K=3: (3,0),(0,3) w.p. 2/8 -> 9/18; (2,1),(1,2) w.p. 6/8 -> 9/10: 0.125 + 0.675
    assert random_jain_mean(2, 3) == pytest.approx(0.8, rel=1e-12)
    assert random_jain_mean(4, 1) == pytest.approx(0.25, rel=1e-12)  # one stint: 1/N
    assert random_jain_mean(1, 7) == pytest.approx(1.0, rel=1e-12)
    assert random_jain_bound(4, 20) == pytest.approx(20 / 23)


@pytest.mark.parametrize(("n", "k"), [(4, 20), (12, 20), (16, 5), (4, 80)])
def test_against_monte_carlo(n, k):
    rng = np.random.default_rng(12345)
    c = rng.multinomial(k, np.full(n, 1.0 / n), size=100_000)
    j = k * k / (n * np.sum(c * c, axis=1))
    se = j.std() / np.sqrt(j.size)
    exact = random_jain_mean(n, k)
    assert abs(exact - j.mean()) < 4 * se, (exact, j.mean(), se)
    assert random_jain_bound(n, k) <= exact  # Jensen: E[1/S] >= 1/E[S]


def test_effective_stints():
    assert effective_stints(np.ones(20)) == pytest.approx(20.0)
    # (1 + 1 + 2)^2 / (1 + 1 + 4) = 16 / 6
    assert effective_stints(np.array([1.0, 1.0, 2.0])) == pytest.approx(16 / 6)


def test_bad_arguments():
    with pytest.raises(ValueError, match="n_stints"):
        random_jain_mean(4, 0)
