"""A study's plan: every (experiment, cell, seed) with its resolved configuration and run id
(:func:`plan`), each configuration resolved once per cell, not once per run."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from carrynet.config import MissionConfig, RunConfig
from carrynet.errors import ConfigError
from carrynet.experiments.definitions import Cell, Experiment
from carrynet.net.episode import check_comm_only
from carrynet.store.layout import run_key


@dataclass(frozen=True)
class PlannedRun:
    """One (experiment, cell, seed) of a study with its resolved configuration (as
    :meth:`RunConfig.to_dict`) and run id; ``profile`` and ``n_robots`` as resolved (an
    override may change the cell's)."""

    experiment: str
    cell: Cell
    seed: int
    run_id: str
    profile: str
    n_robots: int
    config: dict[str, Any] = field(repr=False)


def horizon_overrides(horizon_s: float | None) -> dict[str, Any]:
    """``--horizon-s T`` -> ``{"mission.n_segments": T / segment_s}`` (T a positive multiple
    of the 10 s segment)."""
    if horizon_s is None:
        return {}
    seg_s = MissionConfig().segment_s
    n = horizon_s / seg_s
    if not (horizon_s > 0 and math.isfinite(n) and abs(n - round(n)) < 1e-9 and round(n) >= 1):
        raise ConfigError(
            f"--horizon-s must be a positive multiple of {seg_s:g} s, got {horizon_s:g}"
        )
    return {"mission.n_segments": int(round(n))}


def plan(
    experiments: list[Experiment],
    seeds: int,
    *,
    comm_only: bool,
    overrides: dict[str, Any] | None = None,
) -> list[PlannedRun]:
    """Every (experiment, cell, seed) with its resolved configuration; seeds ``0..R-1`` are
    shared by all cells (common random numbers). A configuration error raises ConfigError.

    Each configuration (a cell and ``overrides``) is resolved once, for seed 0; a seed's
    configuration is that one with its ``seed`` (:func:`seed_configs`), and a configuration
    shared by several experiments is resolved once for all."""
    if seeds < 1:
        raise ConfigError(f"--seeds must be at least 1, got {seeds}")
    rows = []
    resolved: dict[str, tuple[list[dict[str, Any]], list[str], str, int]] = {}
    for exp in experiments:
        for cell in exp.cells:
            key = repr((cell.scenario, cell.profile, cell.n_robots, cell.overrides, overrides))
            if key not in resolved:
                try:
                    resolved[key] = _resolve_cell(cell, seeds, comm_only, overrides)
                except ConfigError as exc:
                    raise ConfigError(f"{exp.name} {cell.name}: {exc}") from None
            cfgs, rids, profile, n = resolved[key]
            rows += [
                PlannedRun(exp.name, cell, seed, rids[seed], profile, n, cfgs[seed])
                for seed in range(seeds)
            ]
    return rows


def seed_configs(
    cell: Cell, seeds: int, overrides: dict[str, Any] | None, first: RunConfig | None = None
) -> list[dict[str, Any]]:
    """The configuration dicts (:meth:`RunConfig.to_dict`) of ``cell`` for seeds
    ``0..seeds-1``: resolved once, each seed's a shallow copy with its ``seed`` (the sections
    are shared, and never changed). A cell or ``overrides`` that sets the seed itself is
    resolved for every seed. ``first``: the cell's configuration for seed 0, if known."""
    if any(k == "seed" for k, _ in cell.overrides) or "seed" in (overrides or {}):
        return [cell.config(seed, overrides).to_dict() for seed in range(seeds)]
    base = (first or cell.config(0, overrides)).to_dict()
    return [{**base, "seed": seed} for seed in range(seeds)]


def _resolve_cell(
    cell: Cell, seeds: int, comm_only: bool, overrides: dict[str, Any] | None
) -> tuple[list[dict[str, Any]], list[str], str, int]:
    """``(configs by seed, run ids by seed, profile, team size)`` of one cell."""
    first = cell.config(0, overrides)
    check_comm_only(first, comm_only)
    cfgs = seed_configs(cell, seeds, overrides, first)
    return cfgs, [run_key(c, comm_only) for c in cfgs], first.channel.profile, first.n_robots
