"""Statistics over seeds: mean, standard deviation, 95 % Student-t intervals, paired
differences (common random numbers: cell and reference share seeds).

The t quantile comes from :mod:`scipy.stats` when scipy is installed and otherwise from
:func:`t_quantile_fallback` (bisection on the Student-t CDF written with the regularized
incomplete beta function; agrees with scipy to about 1e-10).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 500):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-15:
            break
    return h


def _betainc(a: float, b: float, x: float) -> float:
    """Regularized incomplete beta ``I_x(a, b)``."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    lbt = (
        math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    )
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(lbt) * _betacf(a, b, x) / a
    return 1.0 - math.exp(lbt) * _betacf(b, a, 1.0 - x) / b


def t_cdf(t: float, df: float) -> float:
    """Student-t CDF: ``1 - I_{df/(df+t^2)}(df/2, 1/2) / 2`` for ``t >= 0``."""
    tail = 0.5 * _betainc(0.5 * df, 0.5, df / (df + t * t))
    return 1.0 - tail if t >= 0 else tail


def t_quantile_fallback(p: float, df: float) -> float:
    """Student-t quantile by bisection on :func:`t_cdf` (no scipy needed)."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"p must be in (0, 1), got {p}")
    if p < 0.5:
        return -t_quantile_fallback(1.0 - p, df)
    lo, hi = 0.0, 1.0
    while t_cdf(hi, df) < p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_cdf(mid, df) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-13 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


def t_quantile(p: float, df: float) -> float:
    """Student-t quantile ``t_{p, df}`` (scipy if available, else the fallback)."""
    try:
        from scipy.stats import t as student_t
    except ImportError:  # pragma: no cover - depends on the environment
        return t_quantile_fallback(p, df)
    return float(student_t.ppf(p, df))


@dataclass(frozen=True)
class Interval:
    """Mean of ``n`` finite values with sample std (ddof=1) and a two-sided t interval."""

    n: int
    mean: float
    std: float
    lo: float
    hi: float


def mean_ci(values: np.ndarray | list[float], level: float = 0.95) -> Interval:
    """Mean and ``level`` Student-t interval over the finite entries of ``values`` (shape
    ``(R,)``): ``mean +- t_{(1+level)/2, n-1} * std / sqrt(n)``.

    n = 0: all nan; n = 1: the value, std and interval nan; constant values: zero width.
    """
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return Interval(0, math.nan, math.nan, math.nan, math.nan)
    mean = float(x.mean())
    if n == 1:
        return Interval(1, mean, math.nan, math.nan, math.nan)
    std = float(x.std(ddof=1))
    half = t_quantile(0.5 + level / 2.0, n - 1) * std / math.sqrt(n)
    return Interval(n, mean, std, mean - half, mean + half)


def paired_diff(
    x_by_seed: dict[int, float], ref_by_seed: dict[int, float], level: float = 0.95
) -> Interval:
    """Paired difference ``x - ref`` over the seeds where both are finite, with its t
    interval (the interval of the per-seed differences, not of two independent means)."""
    seeds = sorted(set(x_by_seed) & set(ref_by_seed))
    d = np.array([x_by_seed[s] - ref_by_seed[s] for s in seeds], dtype=float)
    return mean_ci(d, level)
