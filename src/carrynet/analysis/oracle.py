"""The oracle schedule: per phase, the fixed period that minimises the phase's closed-form
``J_combined`` (``docs/model.md`` §9).

The candidates are the slot multiples in ``[T_min, T_max]`` (the periods the FF+PI
controller can apply, [A11]). The phases are chosen in order: phase ``k`` is evaluated exactly
as the oracle policy runs it (:func:`~carrynet.analysis.closed_form.phase_in_schedule`: the
earlier phases at their chosen periods, the switch at the first tick, one frame, at or after
the phase start, so that its slot waits continue from the earlier generation times), and the
cheapest candidate wins (the shortest on a tie). The sampling policy ``oracle``
(:mod:`carrynet.net.oracle`) applies the result; it knows the channel's phases in advance, as
no real controller can.
"""

from __future__ import annotations

import numpy as np

from carrynet.analysis.closed_form import check_supported, phase_channels, phase_in_schedule
from carrynet.analysis.model import slot_periods_s, to_ns
from carrynet.config import RunConfig


def oracle_tick_ns(cfg: RunConfig) -> int:
    """The oracle policy's tick: one frame (ns)."""
    return to_ns(cfg.frame_s)


def phase_costs(cfg: RunConfig, k: int, earlier_s: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """``(periods (n,) s, J_combined (n,))`` of phase ``k`` at every candidate period, the
    phases before it at ``earlier_s`` (``(k,)`` s); nan where the evaluation window misses
    the phase."""
    n_phases = len(cfg.channel.phases)
    periods = slot_periods_s(cfg)
    cost = []
    for p in periods:
        schedule = [*earlier_s[:k], *([float(p)] * (n_phases - k))]
        res = phase_in_schedule(cfg, k, schedule, oracle_tick_ns(cfg))
        cost.append(res.J_combined if res is not None else np.nan)
    return periods, np.array(cost)


def oracle_periods_s(cfg: RunConfig, n: int | None = None) -> list[float]:
    """The oracle's periods of the first ``n`` phases (all by default), ``(n,)`` s; a phase
    the evaluation window misses gets ``T_max``."""
    check_supported(cfg, "sampling.policy='oracle'", sampling=False)
    n = len(phase_channels(cfg)) if n is None else n
    chosen: list[float] = []
    for k in range(n):
        periods, cost = phase_costs(cfg, k, chosen)
        best = int(np.nanargmin(cost)) if np.isfinite(cost).any() else len(periods) - 1
        chosen.append(float(periods[best]))
    return chosen


def oracle_period_s(cfg: RunConfig, k: int) -> float:
    """The oracle's period of phase ``k`` (s)."""
    return oracle_periods_s(cfg, k + 1)[k]
