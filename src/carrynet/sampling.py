"""Sampling policies: how often the leader broadcasts, §III-D and [A8].

A policy is an object with three methods, called by the network's event loop:

- ``initial_period_s()``: the period before any feedback;
- ``on_delay(t_s, delay_s)``: a delay sample from a packet that arrived at ``t_s`` (erased
  packets give none, late ones do, [A6]);
- ``on_tick(t_s) -> period_s``: every ``tick_s`` (``K T_f``; ``None`` for no ticks) the period
  that applies from the next sample on.

Built-in policies (``fixed``, ``delay_aware``) also run inside the compiled network kernel; a
registered user policy runs through the plain event loop (:mod:`carrynet.network_reference`).
The scalar update functions below are the one specification both paths execute.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from numba import njit

from carrynet.channel import QUEUE_MODELS
from carrynet.config import RunConfig
from carrynet.errors import ConfigError


def ewma(dhat_s: float, delay_s: float, alpha_l: float) -> float:
    """``D_hat <- alpha_L D_hat + (1 - alpha_L) D_k``; the first sample initialises (nan in)."""
    if math.isnan(dhat_s):
        return delay_s
    return alpha_l * dhat_s + (1.0 - alpha_l) * delay_s


def feedforward_period_s(
    frame_s: float, target_s: float, b_floor_s: float, eps_s: float, queue_model: int
) -> float:
    """``T_ff = T_f / rho*`` where ``rho*`` inverts the queueing law at
    ``W_q* = max(eps, L* - B_floor)``: paper ``rho* = W/(T_f + W)``, M/D/1 ``2W/(T_f + 2W)``."""
    wq = max(eps_s, target_s - b_floor_s)
    rho = wq / (frame_s + wq) if queue_model == 0 else 2.0 * wq / (frame_s + 2.0 * wq)
    return frame_s / rho


def align_period_s(period_s: float, slot_s: float, t_min_s: float, t_max_s: float) -> float:
    """Clamp to ``[T_min, T_max]``, then round up to a whole number of slots, staying inside
    the bounds (so 0.022 -> 0.024 and 0.12 -> 0.12 with 4 ms slots) [A11]."""
    p = min(max(period_s, t_min_s), t_max_s)
    k = math.ceil(p / slot_s - 1e-9)
    if k * slot_s > t_max_s + 1e-12:
        k -= 1
    k = max(k, 1)
    return k * slot_s


def ffpi_update(
    filt_s: float,
    integ: float,
    dhat_s: float,
    t_ff_s: float,
    dt_u_s: float,
    target_s: float,
    deadband_s: float,
    kp: float,
    ki: float,
    gamma: float,
    beta_up: float,
    beta_down: float,
    t_min_s: float,
    t_max_s: float,
) -> tuple[float, float]:
    """One controller update ([A8] steps 2a-2d). Returns the new unrounded filter state and
    integral; the applied period is ``align_period_s(filter state)``.

    ``e = D_hat - L*`` (0 inside the deadband), ``I <- I + e dt_u`` clamped so that
    ``T_ff + (1-gamma) K_i I`` stays in ``[T_min, T_max]``;
    ``T_c = T_ff + (1-gamma)(K_p e + K_i I)``;
    ``T <- beta T_prev + (1-beta) T_c`` with ``beta_up`` when ``T_c > T_prev``, else ``beta_down``.
    """
    e = dhat_s - target_s
    if abs(e) < deadband_s:
        e = 0.0
    integ = integ + e * dt_u_s
    gain = (1.0 - gamma) * ki
    if gain > 0.0:
        lo = (t_min_s - t_ff_s) / gain
        hi = (t_max_s - t_ff_s) / gain
        integ = min(max(integ, lo), hi)
    t_c = t_ff_s + (1.0 - gamma) * (kp * e + ki * integ)
    beta = beta_up if t_c > filt_s else beta_down
    return beta * filt_s + (1.0 - beta) * t_c, integ


ewma_nb = njit(cache=True)(ewma)
align_period_s_nb = njit(cache=True)(align_period_s)
ffpi_update_nb = njit(cache=True)(ffpi_update)


class FixedPeriod:
    """S0 and Baseline: ``T_s = T_fixed`` throughout (not slot-rounded)."""

    kernel_id = 0

    def __init__(self, cfg: RunConfig):
        self.period_s = cfg.sampling.t_fixed_s
        self.alpha_l = cfg.sampling.alpha_l
        self.tick_s: float | None = None

    def initial_period_s(self) -> float:
        return self.period_s

    def on_delay(self, t_s: float, delay_s: float) -> None:
        """A fixed period ignores feedback."""

    def on_tick(self, t_s: float) -> float:
        return self.period_s


class DelayAwareFFPI:
    """S1 and S2: the feed-forward + PI controller with asymmetric filter and slot alignment."""

    kernel_id = 1

    def __init__(self, cfg: RunConfig):
        s = cfg.sampling
        self.s = s
        self.slot_s = cfg.tdma.slot_s
        self.tick_s = s.k_frames * cfg.frame_s
        self.t_ff_s = feedforward_period_s(
            cfg.frame_s, s.target_s, s.b_floor_s, s.eps_s, QUEUE_MODELS[cfg.channel.queue_model]
        )
        self.filt_s = s.t_fixed_s
        self.period_s = s.t_fixed_s
        self.integ = 0.0
        self.dhat_s = math.nan

    def initial_period_s(self) -> float:
        return self.period_s

    def on_delay(self, t_s: float, delay_s: float) -> None:
        self.dhat_s = ewma(self.dhat_s, delay_s, self.s.alpha_l)

    def on_tick(self, t_s: float) -> float:
        if math.isnan(self.dhat_s):
            return self.period_s
        s = self.s
        self.filt_s, self.integ = ffpi_update(
            self.filt_s,
            self.integ,
            self.dhat_s,
            self.t_ff_s,
            self.tick_s,
            s.target_s,
            s.deadband_s,
            s.kp,
            s.ki,
            s.gamma,
            s.beta_up,
            s.beta_down,
            s.t_min_s,
            s.t_max_s,
        )
        self.period_s = align_period_s(self.filt_s, self.slot_s, s.t_min_s, s.t_max_s)
        return self.period_s


SamplingFactory = Callable[[RunConfig], object]
SAMPLING_POLICIES: dict[str, SamplingFactory] = {
    "fixed": FixedPeriod,
    "delay_aware": DelayAwareFFPI,
}


def register_sampling(name: str, factory: SamplingFactory) -> None:
    """Make ``factory(cfg)`` available as ``sampling.policy = name``."""
    SAMPLING_POLICIES[name] = factory


def make_policy(cfg: RunConfig):
    try:
        return SAMPLING_POLICIES[cfg.sampling.policy](cfg)
    except KeyError:
        raise ConfigError(
            f"sampling.policy={cfg.sampling.policy!r} is not one of "
            f"{', '.join(sorted(SAMPLING_POLICIES))}"
        ) from None
