"""The runs and summary tables from hand-made run records, against hand computations."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import pandas as pd
import pytest

from carrynet.store.tables import (
    SUMMARY_COLUMNS,
    build_runs_table,
    build_summary_table,
    flatten_config,
    metric_columns,
)
from carrynet.store.writer import StoreWriter


@dataclass(frozen=True)
class Cell:
    name: str
    scenario: str = "S2"
    param: str | None = None
    param_value: float = math.nan
    ref_cell: str | None = None


@dataclass(frozen=True)
class Exp:
    name: str
    cells: tuple[Cell, ...]


@dataclass(frozen=True)
class Run:
    experiment: str
    cell: Cell
    seed: int
    run_id: str
    profile: str = "nominal"
    n_robots: int = 3
    config: dict[str, Any] = field(default_factory=dict)


REF = Cell("ref")
CELL = Cell("x", ref_cell="ref")
EXP = Exp("e", (CELL, REF))
# metric m per seed: cell x = [1, 2, 3] (seed 3 failed), reference = [1, 1, 2]
X = {0: 1.0, 1: 2.0, 2: 3.0}
R = {0: 1.0, 1: 1.0, 2: 2.0}


def _store(tmp_path) -> tuple[StoreWriter, list[Run]]:
    store = StoreWriter(tmp_path)
    store.create()
    rows = []
    for cell, values in ((CELL, X), (REF, R)):
        for seed in range(4):
            rid = f"{cell.name}{seed}"
            cfg = {"seed": seed, "sampling": {"policy": "p", "params": {"kp": 1.5}}, "l": [1]}
            rows.append(Run("e", cell, seed, rid, config=cfg))
            if seed == 3 and cell is CELL:
                store.write_run({"run_id": rid, "status": "failed", "error": "E: x"}, None, None)
                continue
            summary = {
                "m": values.get(seed, 5.0),
                "gap": None if seed == 0 else 1.0,
                "airtime_s": [0.5, 0.25, None],
                "seed": seed,
                "scenario": "S2",
            }
            trace = pd.DataFrame({"time_s": [0.0]})
            rec = {"run_id": rid, "status": "ok", "error": None, "summary": summary}
            store.write_run(dict(rec, comm_only=True, carrynet_version="v"), trace, trace)
    return store, rows


def test_flatten_config_at_any_depth():
    cfg = {"a": {"b": {"c": 1}, "d": [1, 2]}, "e": "x"}
    assert flatten_config(cfg, "cfg.") == {"cfg.a.b.c": 1, "cfg.e": "x"}
    assert flatten_config(cfg, keep_lists=True) == {"a.b.c": 1, "a.d": [1, 2], "e": "x"}


def test_runs_table_one_row_per_planned_run(tmp_path):
    store, rows = _store(tmp_path)
    lost = {"ref3": "BrokenProcessPool: worker died"}
    (store.record_path("ref3")).unlink()  # no record: lost
    runs = build_runs_table(store, rows, lost)
    assert len(runs) == 8
    assert list(runs.columns[:11]) == [
        "experiment", "cell", "scenario", "profile", "n_robots", "param", "param_value",
        "seed", "run_id", "status", "error",
    ]  # fmt: skip
    by_id = runs.set_index("run_id")
    assert by_id.loc["x3", "status"] == "failed" and by_id.loc["x3", "error"] == "E: x"
    assert by_id.loc["ref3", "error"] == "BrokenProcessPool: worker died"
    assert math.isnan(by_id.loc["x0", "gap"])  # None in the record -> nan
    assert by_id.loc["x1", "airtime_s_r1"] == 0.25 and math.isnan(by_id.loc["x1", "airtime_s_r2"])
    assert by_id.loc["x1", "cfg.sampling.params.kp"] == 1.5  # nested sections flatten
    assert "cfg.l" not in runs  # lists stay in the JSON record
    assert set(metric_columns(runs)) == {"m", "gap", "airtime_s_r0", "airtime_s_r1", "airtime_s_r2"}


def test_summary_intervals_and_paired_differences_by_hand(tmp_path):
    store, rows = _store(tmp_path)
    summary = build_summary_table(build_runs_table(store, rows), [EXP])
    assert list(summary.columns) == list(SUMMARY_COLUMNS)
    s = summary.set_index(["cell", "metric"])
    x = s.loc[("x", "m")]
    # x = [1, 2, 3] (the failed seed 3 is left out): mean 2, sd 1, t_{0.975,2} = 4.30265,
    # half-width 4.30265 / sqrt(3) = 2.48414
    assert (x["n"], x["mean"], x["std"]) == (3, 2.0, 1.0)
    assert x["ci95_hi"] - 2.0 == pytest.approx(2.48414, abs=1e-5)
    assert 2.0 - x["ci95_lo"] == pytest.approx(2.48414, abs=1e-5)
    # paired by seed against ref = [1, 1, 2] (ref's seed 3 has no partner): d = [0, 1, 1],
    # mean 2/3, sd = sqrt(((2/3)^2 + 2 (1/3)^2) / 2) = sqrt(1/3), half-width
    # 4.30265 * 0.57735 / sqrt(3) = 1.43422
    assert x["ref_cell"] == "ref" and x["diff_n"] == 3
    assert x["diff_mean"] == pytest.approx(2 / 3, abs=1e-12)
    assert x["diff_ci95_hi"] - x["diff_mean"] == pytest.approx(1.43422, abs=1e-5)
    # ref = [1, 1, 2, 5] over four seeds: mean 9/4; no reference of its own
    r = s.loc[("ref", "m")]
    assert (r["n"], r["mean"]) == (4, 2.25)
    assert r["diff_n"] == 0 and math.isnan(r["diff_mean"]) and pd.isna(r["ref_cell"])
    # gap is None on seed 0: n counts finite values only
    assert s.loc[("x", "gap"), "n"] == 2 and s.loc[("x", "gap"), "std"] == 0.0
    assert (s.loc[("x", "m"), "profile"], s.loc[("x", "m"), "n_robots"]) == ("nominal", 3)


def test_summary_of_nothing(tmp_path):
    empty = build_runs_table(StoreWriter(tmp_path), [])
    assert list(build_summary_table(empty, [EXP]).columns) == list(SUMMARY_COLUMNS)
