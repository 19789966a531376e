"""Designs as cells of the result store: an optimisation's spec, and the evaluation of a batch
of designs on common seeds through an executor, resumable like a study's runs.

A design is a set of dotted overrides on the spec's scenario; its cell runs for the spec's
seeds (the same for every design: common random numbers). The runs go into the store through
:func:`carrynet.experiments.executors.execute_run`, so a run whose record verifies is never run
again (:meth:`carrynet.store.writer.StoreWriter.is_done`), and the design's statistics are
read from its cell's summary (:func:`carrynet.store.tables.build_summary_table`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from carrynet.errors import ConfigError
from carrynet.experiments.definitions import Cell, Experiment
from carrynet.experiments.executors import Executor, execute_run
from carrynet.experiments.options import StudyOptions
from carrynet.experiments.space import Constraint, Objective, Param
from carrynet.experiments.study import PlannedRun, keeps_trace, plan
from carrynet.store.files import json_clean
from carrynet.store.integrity import Quarantine
from carrynet.store.tables import build_runs_table, build_summary_table
from carrynet.store.writer import StoreWriter

#: The paper's designs, evaluated beside the trials and marked on the front.
PAPER_DESIGNS = ("S0", "S1", "S2", "S2-RR")
TRIALS_EXPERIMENT = "optimize"
VERIFY_EXPERIMENT = "verify"


@dataclass(frozen=True)
class OptimizeSpec:
    """What an optimisation searches (``params``), for what (``objectives``, ``constraints``)
    and how a design is evaluated: ``scenario``, ``profile``, ``n_robots``, seeds
    ``seed_start .. seed_start + seeds - 1``, ``comm_only``, ``overrides`` (``--set`` and the
    horizon, under every design), ``plugins``."""

    scenario: str
    params: tuple[Param, ...]
    objectives: tuple[Objective, ...]
    constraints: tuple[Constraint, ...] = ()
    seeds: int = 5
    seed_start: int = 0
    profile: str = "nominal"
    n_robots: int = 4
    comm_only: bool = False
    overrides: dict[str, Any] = field(default_factory=dict)
    plugins: tuple[str, ...] = ()

    @classmethod
    def of(
        cls,
        study: StudyOptions,
        scenario: str,
        params: tuple[Param, ...],
        objectives: tuple[Objective, ...],
        constraints: tuple[Constraint, ...] = (),
        *,
        profile: str = "nominal",
        n_robots: int = 4,
        overrides: dict[str, Any] | None = None,
    ) -> OptimizeSpec:
        """The spec with the seeds, ``comm_only`` (None: False) and plugins of the ``study``
        options; ``overrides`` (``--set`` and the horizon) under every design."""
        return cls(
            scenario, tuple(params), tuple(objectives), tuple(constraints),
            seeds=study.seeds, seed_start=study.seed_start, profile=profile,
            n_robots=n_robots, comm_only=bool(study.comm_only),
            overrides=dict(overrides or {}), plugins=study.plugins,
        )  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        """What the study and the store are bound to (JSON)."""
        return json_clean(
            {
                "scenario": self.scenario,
                "profile": self.profile,
                "n_robots": self.n_robots,
                "params": [p.to_dict() for p in self.params],
                "objectives": [[o.metric, o.direction] for o in self.objectives],
                "constraints": [c.text() for c in self.constraints],
                "seeds": self.seeds,
                "seed_start": self.seed_start,
                "comm_only": self.comm_only,
                "overrides": self.overrides,
                "plugins": list(self.plugins),
            }
        )

    @property
    def metrics(self) -> list[str]:
        """The metrics the objectives and constraints read, each once."""
        names = [o.metric for o in self.objectives] + [c.metric for c in self.constraints]
        return list(dict.fromkeys(names))

    def design_cell(self, name: str, design: dict[str, Any], ref_cell: str | None) -> Cell:
        """The cell of ``design`` (dotted key -> value) named ``name``."""
        return Cell(
            name,
            self.scenario,
            self.profile,
            self.n_robots,
            param=",".join(design),
            overrides=tuple(design.items()),
            ref_cell=ref_cell,
        )

    def paper_cell(self, scenario: str, ref_cell: str | None) -> Cell:
        """The paper's design ``scenario`` (no searched value), named ``paper:<scenario>``."""
        return Cell(paper_name(scenario), scenario, self.profile, self.n_robots, ref_cell=ref_cell)


def paper_name(scenario: str) -> str:
    return f"paper:{scenario}"


def trial_name(number: int) -> str:
    return f"trial-{number:04d}"


@dataclass
class CellResult:
    """A design's evaluation: ``status`` ok or failed (``error``), and per metric its
    ``stats`` ``{n, mean, std, ci95_lo, ci95_hi}`` and ``by_seed`` ``{seed: value}``."""

    cell: str
    status: str
    error: str | None = None
    stats: dict[str, dict[str, float]] = field(default_factory=dict)
    by_seed: dict[str, dict[int, float]] = field(default_factory=dict)
    n_executed: int = 0
    wall_s: float = 0.0

    def mean(self, metric: str) -> float:
        return float(self.stats.get(metric, {}).get("mean", math.nan))


def evaluate(
    cells: Sequence[Cell],
    spec: OptimizeSpec,
    store: StoreWriter,
    ex: Executor,
    *,
    experiment: str,
    seed_start: int,
    seeds: int,
    traces: str = "none",
    notify: Callable[[str], None] | None = None,
) -> tuple[dict[str, CellResult], list[PlannedRun]]:
    """Run ``cells`` for seeds ``seed_start .. +seeds-1`` into ``store`` on ``ex`` (the runs
    already verified there are taken as they are) and read each cell's statistics. A cell
    whose configuration is refused, or any of whose runs failed, is ``failed``. Returns the
    results by cell name and the planned runs of the cells that planned."""
    t0 = time.perf_counter()
    results: dict[str, CellResult] = {}
    rows: list[PlannedRun] = []
    planned: list[Cell] = []
    for cell in cells:
        try:
            rows_c = plan(
                [Experiment(experiment, "", (cell,))],
                seeds,
                comm_only=spec.comm_only,
                overrides=spec.overrides,
                seed_start=seed_start,
            )
        except ConfigError as exc:
            results[cell.name] = CellResult(cell.name, "failed", str(exc))
            continue
        rows += rows_c
        planned.append(cell)
    unique = {r.run_id: r.config for r in rows}
    quarantine = Quarantine(store)
    keep = {rid: keeps_trace(traces, cfg, seed_start) for rid, cfg in unique.items()}
    todo = [
        rid
        for rid in unique
        if not store.is_done(rid, need_trace=keep[rid], quarantine=quarantine, notify=notify)
    ]
    tasks = [(unique[r], spec.comm_only, str(store.root), spec.plugins, keep[r]) for r in todo]
    lost: dict[str, str] = {}
    if tasks:
        for i, res in ex.run(execute_run, tasks):
            if isinstance(res, BaseException):
                lost[todo[i]] = f"{type(res).__name__}: {res}".splitlines()[0]
    exp = Experiment(experiment, "", tuple(planned))
    runs = build_runs_table(store, rows, lost)
    summary = build_summary_table(runs, [exp])
    wall = time.perf_counter() - t0
    for cell in planned:
        results[cell.name] = _cell_result(cell, runs, summary, len(todo), wall)
    return results, rows


def _cell_result(
    cell: Cell, runs: pd.DataFrame, summary: pd.DataFrame, n_executed: int, wall_s: float
) -> CellResult:
    mine = runs[runs["cell"] == cell.name]
    bad = mine[mine["status"] != "ok"]
    if len(bad):
        first = bad.iloc[0]
        err = f"seed {first['seed']}: {first['error']}"
        return CellResult(cell.name, "failed", err, n_executed=n_executed, wall_s=wall_s)
    s = summary[summary["cell"] == cell.name].set_index("metric")
    ok = mine.set_index("seed")
    stats = {
        m: {k: float(s.at[m, k]) for k in ("n", "mean", "std", "ci95_lo", "ci95_hi")}
        for m in s.index
    }
    by_seed = {m: {int(seed): float(v) for seed, v in ok[m].items()} for m in s.index if m in ok}
    return CellResult(cell.name, "ok", None, stats, by_seed, n_executed, wall_s)


def objective_values(res: CellResult, objectives: Sequence[Objective]) -> list[float] | None:
    """The objectives' means (None when one is not finite: the trial fails)."""
    vals = [res.mean(o.metric) for o in objectives]
    return vals if all(math.isfinite(v) for v in vals) else None


def cell_attrs(res: CellResult, spec: OptimizeSpec) -> dict[str, Any]:
    """What a trial records of its cell: per objective/constraint metric ``{n, mean, std,
    ci95_lo, ci95_hi}`` and the constraint values (Optuna's: ``<= 0`` is feasible)."""
    out: dict[str, Any] = {
        "cell": res.cell,
        "stats": json_clean({m: res.stats.get(m, {}) for m in spec.metrics}),
        "n_executed": res.n_executed,
    }
    if spec.constraints:
        out["constraint"] = [c.violation(res.mean(c.metric)) for c in spec.constraints]
    return out
