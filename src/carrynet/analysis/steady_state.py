"""The FF+PI controller's steady state per phase ([A8], ``docs/model.md`` §2 and §9).

In steady state the period ``T`` stops moving: the filter then holds ``T = T_c``, and ``T_c``
is constant only if the integral ``I`` is: either the error ``e = D_hat - L*`` is zero (or
inside the deadband ``|e| < delta``, where the controller stops integrating), or ``I`` sits at
an anti-windup clamp, which puts ``T`` at a bound. With ``D_hat`` at its stationary mean
``E[D | T]`` (the EWMA of the arrived delays; erasure is independent of the delay), the
steady period is the root of ``E[D | T] = L*`` on the periods the controller can apply (slot
multiples in ``[T_min, T_max]``, [A11]): the slot multiple with the smallest ``|e|`` when
``e`` reaches the deadband inside the bounds, else ``T_max`` (``e >= delta`` everywhere: the
delay exceeds the budget at every period) or ``align(T_min)`` (``e <= -delta`` everywhere).
Where ``e`` crosses zero between two slot multiples without entering the deadband the
controller dithers between them; the nearer one is reported. Transients (the start at
``T_fixed``, the unwinding of ``I`` after a congested phase) are not modelled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from carrynet.analysis.closed_form import phase_channels, phase_in_schedule
from carrynet.analysis.model import slot_periods_s
from carrynet.config import RunConfig


@dataclass(frozen=True)
class SteadyState:
    """The steady period of one phase (s), how it was found (``root``, ``T_max``, ``T_min``)
    and the error ``E[D | T] - L*`` there (s)."""

    period_s: float
    kind: str
    error_s: float


def feedforward_period_s(cfg: RunConfig) -> float:
    """``T_ff = T_f / rho*``, ``rho*`` inverting the queueing law at
    ``W* = max(eps, L* - B_floor)`` (the controller's feed-forward, [A8])."""
    p = cfg.sampling.params
    wq = max(p.eps_s, p.target_s - p.b_floor_s)
    tf = cfg.frame_s
    rho = 2 * wq / (tf + 2 * wq) if cfg.channel.queue_model == "md1" else wq / (tf + wq)
    return tf / rho


def ffpi_steady_state(cfg: RunConfig, k: int, earlier_s: list[float]) -> SteadyState:
    """The steady state of the FF+PI controller (``sampling.params`` of ``delay_aware``) in
    phase ``k``, the phases before it at their steady periods ``earlier_s`` (see the module
    docstring). Ties in ``|e|`` (a MAC whose delay does not depend on the period: CSMA) go
    to the period nearest the feed-forward ``T_ff``."""
    params = cfg.sampling.params
    periods = slot_periods_s(cfg)
    err = np.array([_mean_delay(cfg, k, earlier_s, p) - params.target_s for p in periods])
    if not np.isfinite(err).any():
        return SteadyState(float(periods[-1]), "T_max", float("nan"))
    band = params.deadband_s
    if np.nanmin(err) >= band:
        return SteadyState(float(periods[-1]), "T_max", float(err[-1]))
    if np.nanmax(err) <= -band:
        return SteadyState(float(periods[0]), "T_min", float(err[0]))
    a = np.abs(err)
    ties = np.flatnonzero(a <= np.nanmin(a) + 1e-12)
    i = ties[np.argmin(np.abs(periods[ties] - feedforward_period_s(cfg)))]
    return SteadyState(float(periods[i]), "root", float(err[i]))


def _mean_delay(cfg: RunConfig, k: int, earlier_s: list[float], period_s: float) -> float:
    """``E[D]`` of phase ``k`` at ``period_s`` (switched at the phase start)."""
    n_phases = len(cfg.channel.phases)
    schedule = [*earlier_s[:k], *([float(period_s)] * (n_phases - k))]
    res = phase_in_schedule(cfg, k, schedule, 0)
    return res.mean_delay_s if res is not None else float("nan")


def ffpi_steady_states(cfg: RunConfig) -> list[SteadyState]:
    """:func:`ffpi_steady_state` of every phase of ``cfg``, in order."""
    out: list[SteadyState] = []
    for k in range(len(phase_channels(cfg))):
        out.append(ffpi_steady_state(cfg, k, [s.period_s for s in out]))
    return out
