"""The sub-studies of the paper's override readings (:mod:`carrynet.store.readings`): which
experiments each reading runs again, with its overrides on the cells it applies to, and where
(``DIR/readings/<name>/``). :func:`carrynet.experiments.study.run_readings` runs them."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from carrynet.experiments.definitions import Experiment
from carrynet.store.readings import Reading, reading_dir, readings


@dataclass(frozen=True)
class ReadingPlan:
    """One override reading's sub-study: its experiments, its sub-store and what its manifest
    records of the reading."""

    name: str
    experiments: list[Experiment]
    out_dir: Path
    manifest_extra: dict[str, Any]


def reading_experiments(reading: Reading, experiments: list[Experiment]) -> list[Experiment]:
    """The experiments of ``experiments`` that the override ``reading`` affects, with its
    overrides added to the cells it applies to (after the cells' own); the other cells are
    left as they are (their runs are the main study's)."""
    out = []
    for exp in experiments:
        if exp.name not in reading.experiments:
            continue
        cells = tuple(
            replace(c, overrides=c.overrides + reading.overrides)
            if reading.applies_to(c.scenario)
            else c
            for c in exp.cells
        )
        out.append(replace(exp, cells=cells))
    return out


def plans(
    root: Path, experiments: list[Experiment], reading_list: tuple[Reading, ...] | None = None
) -> list[ReadingPlan]:
    """The sub-study of each override reading of ``reading_list`` (default: the registered
    ones) into ``root/readings/<name>/``; readings that affect none of ``experiments``, and
    column readings, have none."""
    out = []
    for r in readings() if reading_list is None else reading_list:
        exps = reading_experiments(r, experiments) if r.kind == "override" else []
        if exps:
            info = {"name": r.name, "overrides": dict(r.overrides), "scenarios": list(r.scenarios)}
            out.append(ReadingPlan(r.name, exps, reading_dir(root, r.name), {"reading": info}))
    return out
