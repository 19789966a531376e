"""The delay law in closed form: a discrete offset plus ``Exp(theta)`` plus ``U[lo, hi]``.

A packet's end-to-end delay is ``D = V + theta E + lo + (hi - lo) U`` with ``V`` a discrete
offset (TDMA: slot wait ``D_sched`` plus the queueing term ``D_q``; CSMA: the backoff), ``E``
standard exponential and ``U`` uniform on [0, 1), all independent (``docs/model.md`` §1). The
CDF of ``theta E + U[lo, hi]`` has a closed form (:func:`exp_uniform_cdf`); the law of ``D`` is
the finite mixture of its shifts by the values of ``V`` (:class:`DelayLaw`). Everything here is
plain arithmetic on numbers (seconds), no randomness.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

#: Size limit of the CSMA backoff distribution (backoff slots) the closed form enumerates.
MAX_BACKOFF_SLOTS = 1 << 22


def exp_uniform_cdf(y: np.ndarray, theta: float, lo: float, hi: float) -> np.ndarray:
    """``P(theta E + U[lo, hi] <= y)`` elementwise, y of any shape (s).

    With ``w = hi - lo`` and ``z = y - lo``: ``F = 0`` for ``z <= 0``, else
    ``F = (1/w) [min(z, w) - theta (exp(-(z - min(z, w))/theta) - exp(-z/theta))]``
    (the average over the uniform of the exponential's CDF); the limits ``theta = 0``
    (uniform) and ``w = 0`` (shifted exponential) are taken exactly.
    """
    y = np.asarray(y, dtype=np.float64)
    w = hi - lo
    z = y - lo
    if theta <= 0.0 and w <= 0.0:
        return (z >= 0.0).astype(np.float64)
    if theta <= 0.0:
        return np.clip(z / w, 0.0, 1.0)
    zp = np.maximum(z, 0.0)
    if w <= 0.0:
        return -np.expm1(-zp / theta)
    zc = np.minimum(zp, w)
    # exp(-(z - zc)/theta) - exp(-z/theta) = -exp(-(z - zc)/theta) expm1(-zc/theta)
    tail = -np.exp(-(zp - zc) / theta) * np.expm1(-zc / theta)
    return np.where(z > 0.0, (zc - theta * tail) / w, 0.0)


@dataclass(frozen=True)
class DelayLaw:
    """``D = V + theta E + U[lo, hi]``, ``V`` taking ``offsets_s[i]`` with probability
    ``weights[i]`` (both ``(K,)``, weights summing to 1); times in s."""

    offsets_s: np.ndarray
    weights: np.ndarray
    theta_s: float
    lo_s: float
    hi_s: float

    @classmethod
    def from_samples(
        cls, offsets_s: np.ndarray, theta_s: float, lo_s: float, hi_s: float
    ) -> DelayLaw:
        """The law whose offset is uniform over the given values (any shape; repeats are
        merged exactly, so the enumerated slot waits of a phase collapse to a few values)."""
        values, counts = np.unique(np.asarray(offsets_s, dtype=np.float64), return_counts=True)
        return cls(values, counts / counts.sum(), theta_s, lo_s, hi_s)

    def cdf(self, x: float) -> float:
        """``P(D <= x)``."""
        f = exp_uniform_cdf(x - self.offsets_s, self.theta_s, self.lo_s, self.hi_s)
        return float(np.dot(self.weights, f))

    @property
    def mean_s(self) -> float:
        """``E[V] + theta + (lo + hi)/2``."""
        return float(np.dot(self.weights, self.offsets_s)) + self.theta_s + self.mid_s

    @property
    def mid_s(self) -> float:
        return 0.5 * (self.lo_s + self.hi_s)

    @property
    def var_s2(self) -> float:
        """``Var V + theta^2 + (hi - lo)^2 / 12`` (s^2)."""
        m = float(np.dot(self.weights, self.offsets_s))
        var_v = float(np.dot(self.weights, (self.offsets_s - m) ** 2))
        return var_v + self.theta_s**2 + (self.hi_s - self.lo_s) ** 2 / 12.0

    @property
    def support_s(self) -> tuple[float, float]:
        """An interval ``[a, b]`` with ``F(a) = 0`` and ``1 - F(b) < 1e-15``."""
        a = float(self.offsets_s.min()) + self.lo_s
        b = float(self.offsets_s.max()) + self.hi_s + 36.0 * self.theta_s
        return a, b + 1e-12

    def quantile(self, q: float) -> float:
        """The ``q`` quantile (s): the root of ``F(x) = q`` by bisection (brentq)."""
        return mixture_quantile((self,), (1.0,), q)


def mixture_cdf(laws: Sequence[DelayLaw], weights: Sequence[float], x: float) -> float:
    """``sum_k weights[k] F_k(x)`` for weights summing to 1."""
    return float(sum(w * law.cdf(x) for law, w in zip(laws, weights, strict=True)))


def mixture_quantile(laws: Sequence[DelayLaw], weights: Sequence[float], q: float) -> float:
    """The ``q`` quantile (s) of the mixture ``sum_k weights[k] F_k``."""
    lo = min(law.support_s[0] for law in laws)
    hi = max(law.support_s[1] for law in laws)
    return _root(lambda x: mixture_cdf(laws, weights, x) - q, lo, hi)


def _root(fn: Callable[[float], float], lo: float, hi: float) -> float:
    if fn(lo) >= 0.0:
        return lo
    from scipy.optimize import brentq  # here, not at the top: scipy costs a second to import

    return float(brentq(fn, lo, hi, xtol=1e-12, rtol=1e-12, maxiter=200))


def csma_access(
    p_busy: float, w0: int, max_stages: int, backoff_slot_s: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """The CSMA access delay of [A7] by enumeration of the backoff slot counts.

    Stage ``k = 0..n_bo`` is busy with ``p_busy``; a busy stage adds ``U{0..W0 2^k - 1}``
    backoff slots; the packet is sent at the first idle stage and dropped when stage ``n_bo``
    is busy too. Returns ``(offsets_s (M,), weights (M,), p_drop)``: the access delay of a
    transmitted packet (``M`` slot counts times ``tau_bo``, weights conditional on
    transmission, summing to 1; empty when every packet is dropped) and
    ``p_drop = p_busy^(n_bo + 1)``.
    """
    total_slots = sum(w0 * 2**k for k in range(max_stages + 1))
    if total_slots > MAX_BACKOFF_SLOTS:
        raise ValueError(f"the backoff window ({total_slots} slots) is too large to enumerate")
    acc = np.zeros(total_slots + 1)
    pmf = np.ones(1)  # backoff slots accumulated before the current stage
    for k in range(max_stages + 1):
        acc[: pmf.size] += p_busy**k * (1.0 - p_busy) * pmf
        pmf = _add_uniform(pmf, w0 * 2**k)
    p_drop = p_busy ** (max_stages + 1)
    keep = acc > 0.0
    slots = np.nonzero(keep)[0]
    mass = acc[keep]
    weights = mass / mass.sum() if mass.size else mass
    return slots * backoff_slot_s, weights, p_drop


def _add_uniform(pmf: np.ndarray, width: int) -> np.ndarray:
    """The pmf of ``X + U{0..width-1}`` for ``X ~ pmf`` (a moving sum, O(size))."""
    c = np.concatenate(([0.0], np.cumsum(np.concatenate((pmf, np.zeros(width - 1))))))
    n = pmf.size + width - 1
    idx = np.arange(n)
    return (c[idx + 1] - c[np.maximum(idx + 1 - width, 0)]) / width


def ewma_excess_sq(mean_s: float, var_s2: float, alpha_l: float, d_star_s: float) -> float:
    """``E[max(0, D_hat - D*)^2]`` (s^2) for the stationary EWMA ``D_hat`` of independent
    delays with mean ``mean_s`` and variance ``var_s2``, under a normal approximation.

    ``D_hat = (1 - a) sum_i a^i D_{k-i}`` has mean ``E[D]`` and variance
    ``Var D (1 - a)^2 / (1 - a^2) = Var D (1 - a) / (1 + a)``; for ``X ~ N(mu, s^2)`` and
    ``m = mu - D*``: ``E[max(0, X - D*)^2] = (m^2 + s^2) Phi(m/s) + m s phi(m/s)``.
    """
    m = mean_s - d_star_s
    s2 = var_s2 * (1.0 - alpha_l) / (1.0 + alpha_l)
    if not math.isfinite(m):
        return math.nan
    if s2 <= 0.0:
        return max(0.0, m) ** 2
    s = math.sqrt(s2)
    z = m / s
    cdf = 0.5 * math.erfc(-z / math.sqrt(2.0))
    pdf = math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)
    return (m * m + s2) * cdf + m * s * pdf
