"""A study's plan: every (experiment, cell, seed) with its resolved configuration and run id
(:func:`plan`), each configuration resolved once per cell, not once per run."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

from carrynet.config import MissionConfig, RunConfig
from carrynet.errors import ConfigError
from carrynet.experiments.definitions import Cell, Experiment
from carrynet.net.episode import check_comm_only
from carrynet.store.index import RunIndex
from carrynet.store.integrity import check_run
from carrynet.store.layout import Layout, run_key, run_keys
from carrynet.store.writer import satisfies


@dataclass(frozen=True, slots=True)  # slots: one of these per run, kept for the whole study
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
    seed_start: int = 0,
) -> list[PlannedRun]:
    """Every (experiment, cell, seed) with its resolved configuration; seeds ``S..S+R-1``
    (``S = seed_start``) are shared by all cells (common random numbers). A configuration
    error raises ConfigError.

    Each configuration (a cell and ``overrides``) is resolved once, for seed 0; a seed's
    configuration is that one with its ``seed`` (:func:`seed_configs`), and a configuration
    shared by several experiments is resolved once for all."""
    if seeds < 1:
        raise ConfigError(f"--seeds must be at least 1, got {seeds}")
    if seed_start < 0:
        raise ConfigError(f"--seed-start must be at least 0, got {seed_start}")
    seed_list = range(seed_start, seed_start + seeds)
    rows = []
    resolved: dict[str, tuple[list[dict[str, Any]], list[str], str, int]] = {}
    for exp in experiments:
        for cell in exp.cells:
            key = repr((cell.scenario, cell.profile, cell.n_robots, cell.overrides, overrides))
            if key not in resolved:
                try:
                    resolved[key] = _resolve_cell(cell, seed_list, comm_only, overrides)
                except ConfigError as exc:
                    raise ConfigError(f"{exp.name} {cell.name}: {exc}") from None
            cfgs, rids, profile, n = resolved[key]
            rows += [
                PlannedRun(exp.name, cell, seed, rids[i], profile, n, cfgs[i])
                for i, seed in enumerate(seed_list)
            ]
    return rows


def seed_configs(
    cell: Cell,
    seeds: int | range,
    overrides: dict[str, Any] | None,
    first: RunConfig | None = None,
) -> list[dict[str, Any]]:
    """The configuration dicts (:meth:`RunConfig.to_dict`) of ``cell`` for ``seeds`` (a
    range, or ``R`` for ``0..R-1``): resolved once, each seed's a shallow copy with its
    ``seed`` (the sections are shared, and never changed). A cell or ``overrides`` that sets
    the seed itself is resolved for every seed. ``first``: the cell's configuration for the
    first seed, if known."""
    seed_list = range(seeds) if isinstance(seeds, int) else seeds
    if any(k == "seed" for k, _ in cell.overrides) or "seed" in (overrides or {}):
        return [cell.config(seed, overrides).to_dict() for seed in seed_list]
    base = (first or cell.config(seed_list[0], overrides)).to_dict()
    return [{**base, "seed": seed} for seed in seed_list]


def _resolve_cell(
    cell: Cell, seeds: range, comm_only: bool, overrides: dict[str, Any] | None
) -> tuple[list[dict[str, Any]], list[str], str, int]:
    """``(configs, run ids, profile, team size)`` of one cell, in the order of ``seeds``."""
    first = cell.config(seeds[0], overrides)
    check_comm_only(first, comm_only)
    cfgs = seed_configs(cell, seeds, overrides, first)
    if (
        len(cfgs) > 1
        and all(c.keys() == cfgs[0].keys() for c in cfgs)
        and all(c[k] is cfgs[0][k] for c in cfgs for k in c if k != "seed")
    ):  # one configuration but the seed: encoded once (run_keys)
        rids = run_keys(cfgs[0], [c["seed"] for c in cfgs], comm_only)
    else:
        rids = [run_key(c, comm_only) for c in cfgs]
    return cfgs, rids, first.channel.profile, first.n_robots


TRACE_POLICIES = ("all", "first", "none")


def keeps_trace(policy: str, config: dict[str, Any], first_seed: int = 0) -> bool:
    """Whether a run keeps its full trace under ``policy`` (see :func:`run_study`)."""
    if policy not in TRACE_POLICIES:
        raise ConfigError(f"--traces={policy!r} is not one of {', '.join(TRACE_POLICIES)}")
    return policy == "all" or (policy == "first" and config.get("seed") == first_seed)


# ---- the dry run: what a study would do, without doing it ------------------------------------
#: Rough cost of one run when the store holds no measured one, fitted to 2-core runs:
#: communication-only about 0.2 ms per simulated second plus 3 ms of bookkeeping; with the
#: plant about (0.43 s + 52 ms per robot) per 200 s.
COMM_S_PER_SIM_S = 2e-4
COMM_BOOK_S = 3e-3
PLANT_S_PER_SIM_S = 0.43 / 200.0
PLANT_S_PER_ROBOT_SIM_S = 0.052 / 200.0


def modelled_run_s(config: dict[str, Any], comm_only: bool) -> float:
    """The rough wall time (s) of one run of ``config`` on one core (the constants above)."""
    mission = config.get("mission", {})
    horizon_s = float(mission.get("n_segments", 20)) * float(mission.get("segment_s", 10.0))
    if comm_only:
        return COMM_BOOK_S + COMM_S_PER_SIM_S * horizon_s
    n = int(config.get("n_robots", 4))
    return COMM_BOOK_S + horizon_s * (PLANT_S_PER_SIM_S + PLANT_S_PER_ROBOT_SIM_S * n)


@dataclass(frozen=True)
class PlanSummary:
    """What a study would do: its cells, rows (cell x seed), distinct runs, those already
    done (in the store, or in the main store for a reading), and an estimate of the time
    the rest would take on ``jobs`` workers (``per_run_s`` measured from the store's own
    records when it has some, else :func:`modelled_run_s`)."""

    name: str
    out_dir: str
    cells: int
    rows: int
    distinct: int
    done: int
    reused: int
    jobs: int
    per_run_s: float
    measured: bool

    @property
    def todo(self) -> int:
        return self.distinct - self.done - self.reused

    @property
    def estimate_s(self) -> float:
        return self.todo * self.per_run_s / max(self.jobs, 1)

    def line(self) -> str:
        """One line: ``<name>: C cells, R rows, U runs: D done, K reused, T to run, ~E s``."""
        how = "measured" if self.measured else "modelled"
        parts = [f"{self.done} already in the store"]
        if self.reused:
            parts.append(f"{self.reused} reused from the main store")
        return (
            f"{self.name}: {self.cells} cells, {self.rows} rows, {self.distinct} distinct runs "
            f"({', '.join(parts)}, {self.todo} to run); about {_duration(self.estimate_s)} "
            f"on {self.jobs} workers ({self.per_run_s * 1e3:.1f} ms a run, {how}) -> "
            f"{self.out_dir}"
        )


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


def dry_run_summary(
    store: Layout,
    experiments: list[Experiment],
    rows: list[PlannedRun],
    comm_only: bool,
    retry_failed: bool,
    traces: str,
    jobs: int | None,
    adopt_from: Layout | None,
    manifest_extra: dict[str, Any] | None,
    will_adopt: frozenset[str] = frozenset(),
) -> PlanSummary:
    """What :func:`~carrynet.experiments.study.run_study` would do: the runs found by the
    store's index (:mod:`carrynet.store.index`), else their records checked (their files by
    size, not hashed); a run of ``adopt_from`` (the main store) or among
    ``will_adopt`` (the main study's plan, run first) counts as reused."""
    unique: dict[str, dict[str, Any]] = {}
    for r in rows:
        unique.setdefault(r.run_id, r.config)
    done = reused = 0
    walls: list[float] = []
    indexes = {id(s): RunIndex(s) for s in (store, adopt_from) if s is not None}  # read-only
    for rid, cfg in unique.items():
        need = keeps_trace(traces, cfg)
        if rid in will_adopt and not store.record_path(rid).exists():
            reused += 1
            continue
        for source in (store, adopt_from):
            if source is None:
                continue
            rec = indexes[id(source)].lookup(rid)  # else the record read, files by size
            if rec is None:
                chk = check_run(source, rid, hash_files=False)
                rec = chk.record if chk.ok else None
            if rec is not None:
                if satisfies(rec, retry_failed=retry_failed, need_trace=need):
                    done, reused = (done + 1, reused) if source is store else (done, reused + 1)
                    walls.append(float(rec.get("wall_s") or 0.0))
                break
    todo_cfgs = list(unique.values())[:200]  # the model's mean over a sample
    modelled = sum(modelled_run_s(c, comm_only) for c in todo_cfgs) / max(len(todo_cfgs), 1)
    name = str((manifest_extra or {}).get("study", "study")).replace(":", " ")
    return PlanSummary(
        name=name,
        out_dir=str(store.root),
        cells=sum(len(e.cells) for e in experiments),
        rows=len(rows),
        distinct=len(unique),
        done=done,
        reused=reused,
        jobs=jobs or os.cpu_count() or 1,
        per_run_s=(sum(walls) / len(walls) + COMM_BOOK_S) if walls else modelled,
        measured=bool(walls),
    )
