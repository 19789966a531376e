"""Means, 95 % t intervals and paired differences against hand computations."""

import math

import numpy as np
import pytest

from carrynet.experiments.stats import (
    mean_ci,
    paired_diff,
    t_quantile,
    t_quantile_fallback,
)


def test_ci_of_one_to_four_by_hand():
    # values [1, 2, 3, 4]: mean 2.5; sd = sqrt(((1.5^2 + 0.5^2) * 2) / 3) = sqrt(5/3) = 1.29099;
    # t_{0.975,3} = 3.18245; half-width = 3.18245 * 1.29099 / sqrt(4) = 2.05426
    ci = mean_ci([1.0, 2.0, 3.0, 4.0])
    assert ci.n == 4
    assert ci.mean == 2.5
    assert ci.std == pytest.approx(1.29099, abs=1e-5)
    assert ci.lo == pytest.approx(2.5 - 2.05426, abs=1e-5)
    assert ci.hi == pytest.approx(2.5 + 2.05426, abs=1e-5)


def test_ci_edge_cases():
    assert mean_ci([]).n == 0 and math.isnan(mean_ci([]).mean)
    one = mean_ci([3.0, math.nan])  # nan entries are dropped: one value, no interval
    assert (one.n, one.mean) == (1, 3.0) and math.isnan(one.lo)
    const = mean_ci([2.0, 2.0, 2.0])
    assert (const.lo, const.hi) == (2.0, 2.0)


def test_paired_difference_by_hand():
    # cell x = [5, 7, 9] and reference r = [4, 5, 8] on seeds 0, 1, 2; seed 3 only in x
    # (ignored). d = x - r = [1, 2, 1]: mean 4/3 = 1.33333; sd = sqrt(((1/3)^2*2 + (2/3)^2)/2)
    # = sqrt(1/3) = 0.57735; t_{0.975,2} = 4.30265; half-width 4.30265 * 0.57735 / sqrt(3)
    # = 1.43422. The unpaired intervals would be far wider (sd of x alone is 2).
    d = paired_diff({0: 5.0, 1: 7.0, 2: 9.0, 3: 100.0}, {0: 4.0, 1: 5.0, 2: 8.0})
    assert d.n == 3
    assert d.mean == pytest.approx(1.33333, abs=1e-5)
    assert d.std == pytest.approx(0.57735, abs=1e-5)
    assert d.hi - d.mean == pytest.approx(1.43422, abs=1e-5)


@pytest.mark.parametrize(
    ("df", "expected"), [(1, 12.7062), (3, 3.18245), (9, 2.26216), (30, 2.04227)]
)
def test_t_quantile_table_values(df, expected):
    # two-sided 95 % critical values from any t table
    assert t_quantile(0.975, df) == pytest.approx(expected, abs=1e-4)
    assert t_quantile_fallback(0.975, df) == pytest.approx(expected, abs=1e-4)


def test_fallback_agrees_with_scipy():
    stats = pytest.importorskip("scipy.stats")
    for df in (1, 2, 4, 7, 19, 99):
        for p in (0.6, 0.9, 0.975, 0.995, 0.025):
            assert t_quantile_fallback(p, df) == pytest.approx(stats.t.ppf(p, df), rel=1e-9)
    assert np.isfinite(t_quantile_fallback(0.975, 1000))
