"""``analyze(cfg)``: the closed form of a configuration's communication metrics, per phase and
for the whole mission, at the periods its sampling policy applies.

- ``fixed``: ``T_fixed`` throughout (exact);
- ``oracle``: the oracle's per-phase periods (:mod:`carrynet.analysis.oracle`), switched at
  the first tick (one frame) at or after each phase start, as the policy does (exact);
- ``delay_aware``: the FF+PI controller's steady-state period of each phase
  (:mod:`carrynet.analysis.steady_state`), switched at the phase start; transients are not
  modelled (``steady_state`` is True).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from carrynet.analysis.closed_form import Result, check_supported, evaluate, phase_channels
from carrynet.analysis.model import generation_schedule, to_ns
from carrynet.analysis.oracle import oracle_periods_s, oracle_tick_ns
from carrynet.analysis.steady_state import ffpi_steady_states
from carrynet.config import RunConfig


@dataclass(frozen=True)
class Analysis:
    """The closed form of one configuration: one :class:`Result` per phase the evaluation
    window overlaps, the whole mission, the periods applied per phase (s) and, for
    comparison, the oracle's periods and ``J_combined``."""

    cfg: RunConfig
    steady_state: bool
    periods_s: list[float]
    phases: list[Result]
    mission: Result
    oracle_periods_s: list[float]
    oracle_J_combined: float
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``carrynet analyze --json``: the mission's keys at the top,
        ``phases`` a list of per-phase objects with the same keys and ``name``."""
        cfg = self.cfg
        out: dict[str, Any] = {
            "scenario": cfg.scenario,
            "profile": cfg.channel.profile,
            "n_robots": cfg.n_robots,
            "mac": cfg.mac.name,
            "sampling_policy": cfg.sampling.policy,
            "steady_state": self.steady_state,
        }
        mission = self.mission.to_dict()
        mission.pop("name")
        out.update(mission)
        out["phases"] = [r.to_dict() for r in self.phases]
        out["oracle_periods_s"] = list(self.oracle_periods_s)
        out["oracle_J_combined"] = self.oracle_J_combined
        out["notes"] = list(self.notes)
        return out


def schedule_for(cfg: RunConfig, periods_s: list[float], tick_ns: int) -> list[Result]:
    """The closed form (phases, then mission) at per-phase periods switched as
    :func:`~carrynet.analysis.model.generation_schedule` says."""
    starts = np.array([c.start_s for c in phase_channels(cfg)])
    sched = generation_schedule(to_ns(cfg.horizon_s), starts, periods_s, tick_ns)
    return evaluate(cfg, sched, periods_s)


def analyze(cfg: RunConfig) -> Analysis:
    """The closed form of ``cfg`` (no Monte Carlo); a :class:`ConfigError` for a
    configuration it does not cover (:func:`check_supported`)."""
    check_supported(cfg)
    n_phases = len(cfg.channel.phases)
    oracle = oracle_periods_s(cfg)
    oracle_tick = oracle_tick_ns(cfg)
    notes: list[str] = []
    steady = cfg.sampling.policy == "delay_aware"
    if cfg.sampling.policy == "fixed":
        periods, tick = [cfg.sampling.t_fixed_s] * n_phases, 0
    elif cfg.sampling.policy == "oracle":
        periods, tick = oracle, oracle_tick
    else:
        states = ffpi_steady_states(cfg)
        periods, tick = [s.period_s for s in states], 0
        notes.append(
            "delay_aware: closed form at each phase's steady-state T_s of the FF+PI controller "
            "(E[D | T_s] = L* on the slot grid, or a bound); transients are not modelled"
        )
    results = schedule_for(cfg, periods, tick)
    if steady:
        results = [
            replace(r, extra={"steady_state_kind": states[r.index].kind,
                              "steady_error_s": states[r.index].error_s})
            for r in results[:-1]
        ] + results[-1:]  # fmt: skip
    oracle_j = (
        results[-1].J_combined
        if cfg.sampling.policy == "oracle"
        else (schedule_for(cfg, oracle, oracle_tick)[-1].J_combined)
    )
    return Analysis(
        cfg=cfg,
        steady_state=steady,
        periods_s=list(periods),
        phases=results[:-1],
        mission=results[-1],
        oracle_periods_s=oracle,
        oracle_J_combined=oracle_j,
        notes=notes,
    )
