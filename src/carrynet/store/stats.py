"""Statistics over seeds, the one place carrynet computes them: mean, sample standard deviation,
95 % Student-t intervals (the t quantile from :data:`scipy.stats.t`), paired differences
(common random numbers: a cell and its reference share seeds), the t-band of a time series and
the paired bootstrap of a ratio of means. See docs/experiments.md for how the summary uses them.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

LEVEL = 0.95
BOOTSTRAP_RESAMPLES = 4000
BOOTSTRAP_SEED = 20240601


def _student_t():
    """:data:`scipy.stats.t`, imported on first use (scipy.stats costs a second to import)."""
    from scipy.stats import t

    return t


@functools.lru_cache(maxsize=4096)
def t_quantile(p: float, df: float) -> float:
    """Student-t quantile ``t_{p, df}`` (``p`` in (0, 1), ``df > 0``): what
    ``scipy.stats.t.ppf(p, df)`` gives, bit for bit (its ``_ppf`` is this
    ``scipy.special.stdtrit``, times scale 1 plus loc 0), without importing scipy.stats;
    remembered, as a summary asks for a few (p, df) many times."""
    from scipy.special import stdtrit

    return float(stdtrit(df, p))


@dataclass(frozen=True)
class Interval:
    """Mean of ``n`` finite values with sample std (ddof = 1) and a two-sided t interval
    ``[lo, hi]``; all in the unit of the values."""

    n: int
    mean: float
    std: float
    lo: float
    hi: float


def mean_ci(values: np.ndarray | list[float], level: float = LEVEL) -> Interval:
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
    x_by_seed: dict[int, float], ref_by_seed: dict[int, float], level: float = LEVEL
) -> Interval:
    """Paired difference ``x - ref`` over the seeds where both are given, with its t
    interval (the interval of the per-seed differences, not of two independent means)."""
    seeds = sorted(set(x_by_seed) & set(ref_by_seed))
    d = np.array([x_by_seed[s] - ref_by_seed[s] for s in seeds], dtype=float)
    return mean_ci(d, level)


def prediction_interval(
    mean: float, std: float, n: int, level: float = LEVEL
) -> tuple[float, float]:
    """The ``level`` interval in which one more run (one seed) falls, from ``n`` runs with
    sample ``std``: ``mean +- t_{(1+level)/2, n-1} * std * sqrt(1 + 1/n)``; nan for n < 2."""
    if n < 2 or not math.isfinite(std):
        return math.nan, math.nan
    half = float(_student_t().ppf(0.5 + level / 2.0, n - 1)) * std * math.sqrt(1.0 + 1.0 / n)
    return mean - half, mean + half


def t_band(values: np.ndarray, level: float = LEVEL) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs and its t-band, per time bin: ``values`` has shape ``(runs, bins)``;
    returns ``(mean, lo, hi)``, each ``(bins,)``. Non-finite entries are left out per bin; a
    bin with fewer than two finite values has a zero-width band (nan mean when it has none)."""
    v = np.asarray(values, dtype=float)
    finite = np.isfinite(v)
    n = finite.sum(axis=0)
    x = np.where(finite, v, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, x.sum(axis=0) / n, np.nan)
        dev = np.where(finite, v - mean, 0.0)
        sd = np.sqrt((dev**2).sum(axis=0) / np.maximum(n - 1, 1))
        tq = np.where(n > 1, _student_t().ppf(0.5 + level / 2.0, np.maximum(n - 1, 1)), 0.0)
        half = np.nan_to_num(tq * sd / np.sqrt(np.maximum(n, 1)))
    return mean, mean - half, mean + half


def paired_bootstrap(
    a_by_seed: dict[int, float],
    b_by_seed: dict[int, float],
    fn: Callable[[np.ndarray, np.ndarray], np.ndarray],
    level: float = LEVEL,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float, float]:
    """``fn(mean a, mean b)`` and its ``level`` percentile interval over ``resamples`` bootstrap
    resamples with a fixed ``seed``: paired by seed when both have the same seeds (two or
    more), otherwise resampled independently; ``(point, nan, nan)`` with fewer than two values.
    ``fn`` works elementwise on arrays (e.g. ``lambda x, y: 1 - x / y``)."""
    a_seeds, b_seeds = sorted(a_by_seed), sorted(b_by_seed)
    av = np.array([a_by_seed[s] for s in a_seeds], dtype=float)
    bv = np.array([b_by_seed[s] for s in b_seeds], dtype=float)
    point = float(fn(av.mean(), bv.mean()))
    rng = np.random.default_rng(seed)
    if a_seeds == b_seeds and len(a_seeds) >= 2:
        idx = rng.integers(0, len(av), size=(resamples, len(av)))
        stats = fn(av[idx].mean(axis=1), bv[idx].mean(axis=1))
    elif len(av) >= 2 and len(bv) >= 2:
        ia = rng.integers(0, len(av), size=(resamples, len(av)))
        ib = rng.integers(0, len(bv), size=(resamples, len(bv)))
        stats = fn(av[ia].mean(axis=1), bv[ib].mean(axis=1))
    else:
        return point, math.nan, math.nan
    tail = round(50.0 * (1.0 - level), 12)  # 2.5 for level 0.95
    lo, hi = np.nanpercentile(stats, [tail, 100.0 - tail])
    return point, float(lo), float(hi)
