"""Fit the parametric channel to observed delays and losses, phase by phase.

The parametric delay of a packet is ``D = V + D_base`` with ``V`` the part that is
deterministic in the model (TDMA: the slot wait ``D_sched`` plus the queueing term ``D_q``)
and ``D_base = theta E + j0 + (j1 - j0) U`` (``docs/model.md`` §1). Given the *residuals*
``r = D - V`` of the received packets of one phase, this module fits ``(theta, j0, j1)``, and
from the share of (packet, receiver) pairs lost it fits the erasure probability. Computing
``V`` needs the MAC (``carrynet.experiments.calibration`` does it); here everything is plain
arithmetic on arrays, no simulation (``docs/ns3-validation.md``, "Calibration").

Two estimators of ``theta E + U[j0, j1]``, both under ``j0 >= 0``, ``j0 <= j1`` and
``theta >= THETA_MIN_S``:

- ``moments``: match the sample mean ``m``, variance ``v`` and third central moment ``mu3``
  (``E = theta + (j0 + j1)/2``, ``Var = theta^2 + w^2/12``, ``mu3 = 2 theta^3``, ``w = j1 - j0``;
  the uniform adds no skew). When the constraints bind, the mean is kept exactly, then the
  variance as closely as allowed (see :func:`fit_moments`).
- ``mle`` (the default): maximum likelihood of the convolution density
  ``f(x) = [exp(-max(0, x - j1)/theta) - exp(-(x - j0)/theta)] / w`` for ``x >= j0``
  (``exp(-(x - j0)/theta)/theta`` at ``w = 0``), started from the moment fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from carrynet.errors import ConfigError
from carrynet.profiles import Phase

#: The smallest exponential mean a fit returns (s): 1 us, far below any delay of interest, so
#: that a phase with (almost) constant delay gets a finite fit.
THETA_MIN_S = 1e-6
#: Fewer received samples than this in a phase: no delay fit (a one-line error).
MIN_SAMPLES = 10
METHODS = ("mle", "moments")


@dataclass(frozen=True)
class ExpUniformFit:
    """``theta E + U[j0, j1]`` fitted to ``n`` residuals (s); ``sample_mean_s`` is theirs."""

    exp_mean_s: float
    jitter_lo_s: float
    jitter_hi_s: float
    n: int
    sample_mean_s: float
    method: str

    @property
    def mean_s(self) -> float:
        """The fitted law's mean ``theta + (j0 + j1)/2``."""
        return self.exp_mean_s + 0.5 * (self.jitter_lo_s + self.jitter_hi_s)


def _moments(x: np.ndarray) -> tuple[float, float, float]:
    m = float(np.mean(x))
    c = x - m
    return m, float(np.mean(c * c)), float(np.mean(c * c * c))


def fit_moments(x: np.ndarray, theta_min_s: float = THETA_MIN_S) -> ExpUniformFit:
    """Method of moments with the constraints. ``theta = (mu3/2)^(1/3)`` clipped to
    ``[theta_min, min(sqrt(v), m)]``, ``w = sqrt(12 (v - theta^2))``, ``j0 = m - theta - w/2``.
    If ``j0 < 0``: ``j0 = 0`` and ``(theta, w)`` solve ``theta + w/2 = m``,
    ``theta^2 + w^2/12 = v``, i.e. ``theta = (m + sqrt(12 v - 3 m^2)) / 4`` (the root with
    ``w >= 0``), which exists for ``m^2/4 <= v <= m^2``; beyond, the nearest end (a uniform on
    ``[0, 2m]`` less ``theta``, or the exponential ``theta = m``). The mean is always ``m``
    (unless ``m < theta_min``). ``x``: ``(n,)`` residuals, s."""
    x = np.asarray(x, dtype=np.float64)
    m, v, mu3 = _moments(x)
    theta = max(theta_min_s, min(math.sqrt(v), max(m, theta_min_s), np.cbrt(max(mu3, 0.0) / 2.0)))
    w = math.sqrt(max(0.0, 12.0 * (v - theta * theta)))
    j0 = m - theta - 0.5 * w
    if j0 < 0.0:
        disc = 12.0 * v - 3.0 * m * m
        theta = (m + math.sqrt(disc)) / 4.0 if disc >= 0.0 else m / 4.0
        theta = min(max(theta, theta_min_s), max(m, theta_min_s))
        j0, w = 0.0, max(0.0, 2.0 * (m - theta))
    return ExpUniformFit(float(theta), float(j0), float(j0 + w), int(x.size), m, "moments")


def log_density(x: np.ndarray, theta: float, lo: float, hi: float) -> np.ndarray:
    """``log f(x)`` of ``theta E + U[lo, hi]`` elementwise (``-inf`` below ``lo``);
    ``theta > 0``, ``hi >= lo``."""
    x = np.asarray(x, dtype=np.float64)
    w = hi - lo
    z = x - lo
    out = np.full(x.shape, -np.inf)
    ok = z > 0.0
    if w <= 0.0:
        out[ok] = -math.log(theta) - z[ok] / theta
        return out
    zk = z[ok]
    tail = zk > w
    val = np.empty(zk.shape)
    # above hi: exp(-(z - w)/theta) (1 - exp(-w/theta)) / w
    val[tail] = -(zk[tail] - w) / theta + math.log(-math.expm1(-w / theta)) - math.log(w)
    # in [lo, hi]: (1 - exp(-z/theta)) / w
    val[~tail] = np.log(-np.expm1(-zk[~tail] / theta)) - math.log(w)
    out[ok] = val
    return out


def fit_mle(x: np.ndarray, theta_min_s: float = THETA_MIN_S) -> ExpUniformFit:
    """Maximum likelihood under ``0 <= j0 < min(x)``, ``w >= 0``, ``theta >= theta_min``
    (L-BFGS-B on ``(j0, w, theta)`` scaled by the sample's spread, started from
    :func:`fit_moments`, and from the shifted exponential ``j0 = min(x), w = 0``; the better
    of the two). ``x``: ``(n,)`` residuals, s."""
    x = np.asarray(x, dtype=np.float64)
    start = fit_moments(x, theta_min_s)
    xmin = float(np.min(x))
    scale = max(float(np.std(x)), theta_min_s)
    # j0 strictly below the smallest sample, so that every sample has a positive density
    hi_j0 = max(0.0, xmin - 1e-9 * scale)

    def nll(p: np.ndarray) -> float:
        j0, w, th = p[0] * scale, p[1] * scale, p[2] * scale
        val = -float(np.sum(log_density(x, th, j0, j0 + w)))
        return val if math.isfinite(val) else 1e300

    bounds = [(0.0, hi_j0 / scale), (0.0, None), (theta_min_s / scale, None)]
    best = None
    starts = (
        (min(start.jitter_lo_s, hi_j0), start.jitter_hi_s - start.jitter_lo_s, start.exp_mean_s),
        (hi_j0, 0.0, max(theta_min_s, float(np.mean(x)) - hi_j0)),
    )
    for j0, w, th in starts:
        p0 = np.array([min(j0, hi_j0), w, max(th, theta_min_s)]) / scale
        res = minimize(nll, p0, method="L-BFGS-B", bounds=bounds)
        if best is None or res.fun < best.fun:
            best = res
    j0, w, th = (float(v) * scale for v in best.x)
    j0 = min(max(j0, 0.0), hi_j0)
    return ExpUniformFit(max(th, theta_min_s), j0, j0 + max(w, 0.0), int(x.size),
                         float(np.mean(x)), "mle")  # fmt: skip


def fit_exp_uniform(
    x: np.ndarray, method: str = "mle", theta_min_s: float = THETA_MIN_S
) -> ExpUniformFit:
    """Fit ``theta E + U[j0, j1]`` to the residuals ``x`` ``(n,)`` s by ``method``. Residuals
    below 0 cannot come from the law (``j0 >= 0``): they are an error naming how many."""
    x = np.asarray(x, dtype=np.float64)
    if method not in METHODS:
        raise ConfigError(f"calibration method {method!r} is not one of {', '.join(METHODS)}")
    if x.size < MIN_SAMPLES:
        raise ConfigError(f"{x.size} received packets are too few to fit a delay law "
                          f"(at least {MIN_SAMPLES})")  # fmt: skip
    if not np.all(np.isfinite(x)):
        raise ConfigError("the residual delays must be finite")
    neg = int(np.count_nonzero(x < 0.0))
    if neg:
        raise ConfigError(
            f"{neg} of {x.size} residual delays are below 0 (min {float(np.min(x)):.3g} s): "
            "the observed delay is below the model's deterministic part"
        )
    return fit_mle(x, theta_min_s) if method == "mle" else fit_moments(x, theta_min_s)


@dataclass(frozen=True)
class PhaseFit:
    """One phase's fit: its window ``[start_s, end_s)`` (by generation time), the
    (packet, receiver) pairs observed and lost, the loss share and the delay fit."""

    name: str
    start_s: float
    end_s: float
    n_pairs: int
    n_lost: int
    delay: ExpUniformFit

    @property
    def loss(self) -> float:
        return self.n_lost / self.n_pairs if self.n_pairs else float("nan")


@dataclass(frozen=True)
class ChannelFit:
    """The fitted channel: ``p_loss`` (the smallest phase loss) and one :class:`Phase` per
    window with ``extra_loss = loss - p_loss`` (so ``p_loss + extra`` is each phase's loss)."""

    p_loss: float
    fits: tuple[PhaseFit, ...]

    @property
    def phases(self) -> tuple[Phase, ...]:
        return tuple(
            Phase(
                f.start_s,
                f.delay.jitter_lo_s,
                f.delay.jitter_hi_s,
                f.delay.exp_mean_s,
                max(0.0, f.loss - self.p_loss),
                f.name,
            )  # fmt: skip
            for f in self.fits
        )


def fit_channel(
    gen_time_s: np.ndarray,
    residual_s: np.ndarray,
    lost: np.ndarray,
    windows: list[tuple[str, float, float]],
    method: str = "mle",
) -> ChannelFit:
    """Fit each window ``(name, start_s, end_s)`` (the first starts at 0) to the pairs whose
    generation time falls in it. Inputs are per (packet, receiver) pair, shape ``(M,)``:
    ``gen_time_s``, ``residual_s`` (delay less the model's deterministic part; ignored where
    lost) and ``lost`` (bool: never received). The loss of a phase is its lost share; the
    returned ``p_loss`` is the smallest of them and each phase's ``extra_loss`` the rest."""
    gen = np.asarray(gen_time_s, dtype=np.float64)
    res = np.asarray(residual_s, dtype=np.float64)
    lost = np.asarray(lost, dtype=bool)
    if not (gen.shape == res.shape == lost.shape):
        raise ValueError("gen_time_s, residual_s and lost must have one shape")
    fits = []
    for name, t0, t1 in windows:
        sel = (gen >= t0) & (gen < t1)
        n, n_lost = int(np.count_nonzero(sel)), int(np.count_nonzero(sel & lost))
        try:
            d = fit_exp_uniform(res[sel & ~lost], method)
        except ConfigError as exc:
            raise ConfigError(f"phase {name!r} [{t0:g}, {t1:g}) s: {exc}") from None
        fits.append(PhaseFit(name, float(t0), float(t1), n, n_lost, d))
    p_loss = min(f.loss for f in fits)
    return ChannelFit(float(p_loss), tuple(fits))
