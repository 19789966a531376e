"""The oracle schedule: per phase, the fixed period that minimises the phase's closed-form
``J_combined`` (``docs/model.md`` §9).

The candidates are the slot multiples in ``[T_min, T_max]`` (the periods the FF+PI
controller can apply, [A11]); each phase is evaluated on its own
(:func:`~carrynet.analysis.closed_form.phase_alone`: generations from the phase start at the
candidate period), and the cheapest wins (the shortest on a tie). The sampling policy
``oracle`` (:mod:`carrynet.net.oracle`) applies the result; it knows the channel's phases in
advance, as no real controller can, so its ``J_combined`` bounds what a phase-wise fixed
period can reach.
"""

from __future__ import annotations

import numpy as np

from carrynet.analysis.closed_form import check_supported, phase_alone, phase_channels
from carrynet.analysis.model import slot_periods_s
from carrynet.config import RunConfig


def phase_costs(cfg: RunConfig, k: int) -> tuple[np.ndarray, np.ndarray]:
    """``(periods (n,) s, J_combined (n,))`` of phase ``k`` at every candidate period (nan
    where the evaluation window misses the phase)."""
    periods = slot_periods_s(cfg)
    cost = []
    for p in periods:
        res = phase_alone(cfg, k, float(p))
        cost.append(res.J_combined if res is not None else np.nan)
    return periods, np.array(cost)


def oracle_period_s(cfg: RunConfig, k: int) -> float:
    """The oracle's period for phase ``k`` (s): the candidate of least ``J_combined``
    (``T_max`` when nothing of the phase is evaluated)."""
    check_supported(cfg, "sampling.policy='oracle'", sampling=False)
    periods, cost = phase_costs(cfg, k)
    if not np.isfinite(cost).any():
        return float(periods[-1])
    return float(periods[int(np.nanargmin(cost))])


def oracle_periods_s(cfg: RunConfig) -> list[float]:
    """The oracle's period of every phase, ``(n_phases,)`` s."""
    return [oracle_period_s(cfg, k) for k in range(len(phase_channels(cfg)))]
