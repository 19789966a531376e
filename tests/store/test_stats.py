"""Means, 95 % t intervals, paired differences, bands and the bootstrap against hand
computations (t quantiles from any t table: t_{0.975,1} = 12.7062, t_{0.975,2} = 4.30265,
t_{0.975,3} = 3.18245)."""

import math

import numpy as np
import pytest

from carrynet.store.stats import mean_ci, paired_bootstrap, paired_diff, t_band, t_quantile


def test_ci_of_one_to_three_by_hand():
    # values [1, 2, 3]: mean 2; sd = sqrt((1 + 0 + 1) / 2) = 1; t_{0.975,2} = 4.302652729749;
    # half-width = 4.302652729749 * 1 / sqrt(3) = 2.484138; interval [-0.484138, 4.484138]
    ci = mean_ci([1.0, 2.0, 3.0])
    assert (ci.n, ci.mean, ci.std) == (3, 2.0, 1.0)
    assert ci.lo == pytest.approx(2.0 - 2.484138, abs=1e-6)
    assert ci.hi == pytest.approx(2.0 + 2.484138, abs=1e-6)


def test_ci_of_one_to_four_by_hand():
    # values [1, 2, 3, 4]: mean 2.5; sd = sqrt(((1.5^2 + 0.5^2) * 2) / 3) = sqrt(5/3) = 1.29099;
    # t_{0.975,3} = 3.18245; half-width = 3.18245 * 1.29099 / sqrt(4) = 2.05426
    ci = mean_ci([1.0, 2.0, 3.0, 4.0])
    assert ci.n == 4 and ci.mean == 2.5
    assert ci.std == pytest.approx(1.29099, abs=1e-5)
    assert ci.lo == pytest.approx(2.5 - 2.05426, abs=1e-5)
    assert ci.hi == pytest.approx(2.5 + 2.05426, abs=1e-5)


def test_ci_edge_cases():
    assert mean_ci([]).n == 0 and math.isnan(mean_ci([]).mean)
    one = mean_ci([3.0, math.nan, math.inf])  # non-finite entries are dropped: one value
    assert (one.n, one.mean) == (1, 3.0) and math.isnan(one.std) and math.isnan(one.lo)
    const = mean_ci([2.0, 2.0, 2.0])
    assert (const.lo, const.hi) == (2.0, 2.0)


@pytest.mark.parametrize(
    ("df", "expected"), [(1, 12.7062), (2, 4.30265), (3, 3.18245), (9, 2.26216), (30, 2.04227)]
)
def test_t_quantile_table_values(df, expected):
    assert t_quantile(0.975, df) == pytest.approx(expected, abs=1e-5)


def test_paired_difference_by_hand():
    # cell x = [5, 7, 9] and reference r = [4, 5, 8] on seeds 0, 1, 2; seed 3 only in x
    # (ignored). d = x - r = [1, 2, 1]: mean 4/3 = 1.33333; sd = sqrt(((1/3)^2*2 + (2/3)^2)/2)
    # = sqrt(1/3) = 0.57735; half-width 4.30265 * 0.57735 / sqrt(3) = 1.43422. The unpaired
    # intervals would be far wider (sd of x alone is 2).
    d = paired_diff({0: 5.0, 1: 7.0, 2: 9.0, 3: 100.0}, {0: 4.0, 1: 5.0, 2: 8.0})
    assert d.n == 3
    assert d.mean == pytest.approx(4 / 3, abs=1e-12)
    assert d.std == pytest.approx(math.sqrt(1 / 3), abs=1e-12)
    assert d.hi - d.mean == pytest.approx(1.43422, abs=1e-5)


def test_t_band_by_hand():
    # bin 0: [1, 2, 3] -> mean 2, half-width 2.484138 (as above); bin 1: one finite value (7)
    # -> zero width; bin 2: none finite -> nan mean
    v = np.array([[1.0, 7.0, np.nan], [2.0, np.nan, np.nan], [3.0, np.nan, np.nan]])
    mean, lo, hi = t_band(v)
    assert mean[0] == 2.0 and hi[0] - 2.0 == pytest.approx(2.484138, abs=1e-6)
    assert mean[0] - lo[0] == pytest.approx(2.484138, abs=1e-6)
    assert (mean[1], lo[1], hi[1]) == (7.0, 7.0, 7.0)
    assert np.isnan(mean[2])


def test_paired_bootstrap_of_a_constant_ratio_has_zero_width():
    # a = b / 2 on every seed: every paired resample gives 1 - mean(a)/mean(b) = 0.5 exactly
    b = {0: 10.0, 1: 20.0, 2: 30.0}
    a = {s: v / 2 for s, v in b.items()}
    point, lo, hi = paired_bootstrap(a, b, lambda x, y: 1.0 - x / y)
    assert (point, lo, hi) == pytest.approx((0.5, 0.5, 0.5), abs=1e-12)


def test_paired_bootstrap_is_reproducible_and_brackets_the_point():
    a = {0: 1.0, 1: 3.0, 2: 2.0, 3: 5.0}
    b = {0: 2.0, 1: 2.5, 2: 4.0, 3: 4.5}
    first = paired_bootstrap(a, b, lambda x, y: x / y - 1.0)
    assert first == paired_bootstrap(a, b, lambda x, y: x / y - 1.0)  # fixed seed
    point, lo, hi = first
    assert point == pytest.approx(11.0 / 13.0 - 1.0)  # mean a = 2.75, mean b = 3.25
    assert lo < point < hi
    one = paired_bootstrap({0: 1.0}, {0: 2.0}, lambda x, y: x / y)
    assert one[0] == 0.5 and math.isnan(one[1]) and math.isnan(one[2])


def test_t_quantile_is_scipy_stats_bit_for_bit():
    from scipy.stats import t

    for df in [*range(1, 200), 999, 10_000]:
        for p in (0.975, 0.995, 0.9):
            assert t_quantile(p, df) == float(t.ppf(p, df))
