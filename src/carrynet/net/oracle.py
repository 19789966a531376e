"""The oracle sampling policy (``sampling.policy = "oracle"``, ``docs/model.md`` §9).

A piecewise-constant schedule: in each channel phase the fixed period (a slot multiple in
``[T_min, T_max]``) that minimises the phase's closed-form ``J_combined``, computed by
:func:`carrynet.analysis.oracle_periods_s` from the configuration's phases before the run. It
knows the channel in advance, as an oracle does, and ignores ``D_hat``; it bounds what a
phase-wise fixed period can achieve.

It ticks every frame and returns the period of the phase active at the tick; it starts with
the first phase's period. Its constants hold up to :data:`MAX_PHASES` phase starts and
periods as numbers (the kernel passes a part's constants as a float64 array); phases beyond
the configuration's count repeat its last phase, so the tick needs no phase count.
"""

from __future__ import annotations

from typing import NamedTuple

from carrynet.analysis import oracle_period_s, oracle_periods_s
from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.net.lazyjit import njit
from carrynet.net.sampling import SamplingBase, register_sampling
from carrynet.params import Params

MAX_PHASES = 8


class OracleConsts(NamedTuple):
    """Phase ``i`` starts at ``t{i}`` (s, non-decreasing) and has period ``p{i}`` (s)."""

    t0: float
    t1: float
    t2: float
    t3: float
    t4: float
    t5: float
    t6: float
    t7: float
    p0: float
    p1: float
    p2: float
    p3: float
    p4: float
    p5: float
    p6: float
    p7: float


@njit(cache=True)
def oracle_tick(t_s, dhat_s, state, c):
    """The period of the last phase started at ``t_s`` (``D_hat`` is not used)."""
    p = c.p0
    if t_s >= c.t1:
        p = c.p1
    if t_s >= c.t2:
        p = c.p2
    if t_s >= c.t3:
        p = c.p3
    if t_s >= c.t4:
        p = c.p4
    if t_s >= c.t5:
        p = c.p5
    if t_s >= c.t6:
        p = c.p6
    if t_s >= c.t7:
        p = c.p7
    return p


class OracleSchedule(SamplingBase):
    """Per-phase closed-form optimal periods, known in advance; ticks every frame."""

    compiled = oracle_tick

    def tick_s(self, params: Params, cfg: RunConfig) -> float:
        return cfg.frame_s

    def initial_period_s(self, params: Params, cfg: RunConfig) -> float:
        return oracle_period_s(cfg, 0)

    def constants(self, params: Params, cfg: RunConfig) -> OracleConsts:
        phases = cfg.channel.phases
        if len(phases) > MAX_PHASES:
            raise ConfigError(
                f"sampling.policy='oracle' supports at most {MAX_PHASES} channel phases, "
                f"got {len(phases)}"
            )
        periods = oracle_periods_s(cfg)
        pad = MAX_PHASES - len(phases)
        starts = [p.start_s for p in phases] + [phases[-1].start_s] * pad
        return OracleConsts(*starts, *(periods + [periods[-1]] * pad))


register_sampling("oracle", OracleSchedule())
