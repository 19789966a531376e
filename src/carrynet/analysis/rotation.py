"""Expected airtime fairness of uniform random leader reassignment (the paper's S2, [A9]):
closed forms for Jain's index when ``K`` equal stints go to robots drawn independently and
uniformly from ``N`` (``docs/model.md``, "Fairness of random rotation").

The counts ``c = (c_1..c_N)`` of stints per robot are multinomial ``(K; 1/N, ..., 1/N)`` and
Jain's index of the airtimes is ``J = K^2 / (N sum_i c_i^2)``. Its mean is exact here by
dynamic programming over the distribution of ``S = sum_i c_i^2``; ``E[S] = K (K + N - 1) / N``
gives Jensen's lower bound ``E[J] >= K / (K + N - 1)``. With unequal stints (weights ``w``),
``K`` becomes the effective count ``(sum w)^2 / sum w^2`` (:func:`effective_stints`).
"""

from __future__ import annotations

import math

import numpy as np


def random_jain_mean(n_robots: int, n_stints: int) -> float:
    """Exact ``E[J]`` for ``n_stints`` equal stints assigned uniformly at random.

    ``P(c) = K! / (prod c_i!) N^-K``: the DP carries ``f(u, s) = sum prod 1 / c_i!`` over the
    robots so far, ``u = sum c_i`` stints used and ``s = sum c_i^2`` (arrays ``(K+1, K^2+1)``),
    then ``P(S = s) = K! N^-K f(K, s)`` (in logs, so large ``K`` does not overflow).
    """
    n, k = int(n_robots), int(n_stints)
    if n < 1 or k < 1:
        raise ValueError(f"need n_robots >= 1 and n_stints >= 1, got {n}, {k}")
    s_max = k * k
    inv_fact = np.array([1.0 / math.factorial(c) for c in range(k + 1)])
    f = np.zeros((k + 1, s_max + 1))
    f[0, 0] = 1.0
    for _ in range(n):
        g = np.zeros_like(f)
        for c in range(k + 1):
            g[c:, c * c :] += inv_fact[c] * f[: k + 1 - c, : s_max + 1 - c * c]
        f = g
    s = np.arange(s_max + 1)
    log_norm = math.lgamma(k + 1) - k * math.log(n)
    p = f[k] * math.exp(log_norm)
    ok = p > 0
    return float(np.sum(p[ok] * k * k / (n * s[ok])))


def random_jain_bound(n_robots: int, n_stints: float) -> float:
    """Jensen's lower bound (and first-order value) ``K / (K + N - 1)`` of ``E[J]``."""
    return float(n_stints / (n_stints + n_robots - 1))


def effective_stints(weights: np.ndarray) -> float:
    """``(sum w)^2 / sum w^2`` of the stints' airtimes ``(K,)``: ``K`` when they are equal.

    With leaders drawn uniformly and independently, ``E[sum_i A_i^2] = (1 - 1/N) sum w^2 +
    (sum w)^2 / N``, so :func:`random_jain_bound` holds with this count in place of ``K``."""
    w = np.asarray(weights, dtype=np.float64)
    s2 = float(np.sum(w * w))
    return float(np.sum(w) ** 2 / s2) if s2 > 0 else 0.0


__all__ = ["effective_stints", "random_jain_bound", "random_jain_mean"]
