"""The study's numbers are bit-identical to those recorded before the open-architecture
redesign (``tests/fixtures``, written by ``carrynet reproduce`` at commit 9ab1919).

- ``regression_all_2seeds_comm.parquet``: every experiment, seeds 0 and 1, communication only;
- ``regression_main_2seeds_plant.parquet``: ``reproduce --only main --seeds 2`` with the plant.

Each row is one run's summary; the run is redone from its experiment cell and compared
exactly (no tolerance). Cell names follow today's configuration keys (``sampling.kp`` became
``sampling.params.kp``). The plant's recorded numbers come from the site/refsite actuator
coupling, kept as ``plant.coupling = "actuators"``: with it they are bit-identical; the default
compiled-callback coupling evaluates the same force law in another order, so its numbers agree to
rounding (``docs/model.md`` §6).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from carrynet.api import run_config
from carrynet.cosim import Plants
from carrynet.experiments.definitions import paper_experiments

FIXTURES = Path(__file__).parent / "fixtures"
_ID = ("experiment", "cell", "scenario", "profile", "n_robots", "param", "param_value", "seed")
_RENAMED = {"sampling.kp": "sampling.params.kp"}
#: Metrics computed through LAPACK (``np.polyfit``'s least squares): its blocked kernels are
#: chosen per CPU, so their last bits differ between machines (measured: V_peak_slope
#: 7.739670310440307e-06 here against the fixture's 7.739670310440332e-06, 3e-15 relative).
#: They are compared to 1e-12 relative; every other number stays exact.
_LAPACK = ("V_peak_slope",)


def _rows(name: str) -> pd.DataFrame:
    df = pd.read_parquet(FIXTURES / name)
    for old, new in _RENAMED.items():
        df["cell"] = df["cell"].str.replace(old, new, regex=False)
        df["param"] = df["param"].replace(old, new)
    return df


def _check(rows: pd.DataFrame, comm_only: bool, extra=None, rel: float = 0.0) -> None:
    exps = paper_experiments()
    plants = Plants()
    metrics = [c for c in rows.columns if c not in _ID]
    for _, row in rows.iterrows():
        cell = exps[row["experiment"]].cell(row["cell"])
        cfg = cell.config(int(row["seed"]), extra)
        summary = run_config(cfg, comm_only=comm_only, plants=plants).summary
        air = summary.pop("airtime_s")
        summary.update({f"airtime_s_r{i}": a for i, a in enumerate(air)})
        for m in metrics:
            want, got = row[m], summary.get(m, math.nan)
            if isinstance(want, float) and math.isnan(want):
                assert got is None or math.isnan(got), (row["cell"], row["seed"], m)
            elif isinstance(want, (list, np.ndarray)):
                assert list(got) == list(want), (row["cell"], row["seed"], m)
            elif rel or m.startswith(_LAPACK):
                tol = rel or 1e-12
                assert got == pytest.approx(want, rel=tol, abs=1e-15), (row["cell"], m, got, want)
            else:
                assert got == want, (row["cell"], row["seed"], m, got, want)


def test_every_experiment_comm_only_bit_identical():
    _check(_rows("regression_all_2seeds_comm.parquet"), comm_only=True)


def test_main_with_plant_bit_identical():
    rows = _rows("regression_main_2seeds_plant.parquet")
    _check(rows, comm_only=False, extra={"plant.coupling": "actuators"})


def test_main_with_the_default_callback_plant_agrees_to_rounding():
    # measured: worst relative difference 6.5e-10 (V_ss_max); the network numbers are exact
    _check(_rows("regression_main_2seeds_plant.parquet"), comm_only=False, rel=1e-8)


@pytest.mark.parametrize("name", ["regression_all_2seeds_comm.parquet"])
def test_fixture_covers_the_study(name):
    rows = _rows(name)
    assert set(rows["experiment"]) == set(paper_experiments())
    assert sorted(rows["seed"].unique()) == [0, 1]
