"""Stores for the report tests, made once per test session with the real simulator: two
synthetic ones (runs of our choosing, :mod:`tests.report.synth`) and one written by
``carrynet.reproduce`` itself, with its report built."""

from __future__ import annotations

import pytest
from tests.report.synth import write_store

import carrynet
from carrynet.experiments.definitions import EXPERIMENT_NAMES
from carrynet.report.build import build_report


@pytest.fixture(scope="session")
def store_dir(tmp_path_factory):
    """Two seeds; the plant runs for the nominal main cells, the rest is comm-only."""
    return write_store(tmp_path_factory.mktemp("store"), seeds=2, plant={"main/nominal"})


@pytest.fixture(scope="session")
def comm_store_dir(tmp_path_factory):
    """A communication-only store (no plant columns at all), two seeds, paper scenarios."""
    return write_store(
        tmp_path_factory.mktemp("comm"), seeds=2, main_scenarios=("S0", "S1", "S2", "Baseline")
    )


@pytest.fixture(scope="session")
def reproduced(tmp_path_factory):
    """``carrynet.reproduce`` of every experiment (2 seeds, 20 s, comm-only) and its report;
    returns the store directory."""
    res = carrynet.reproduce(
        tmp_path_factory.mktemp("reproduced"),
        seeds=2,
        only=list(EXPERIMENT_NAMES),
        horizon_s=20,
        comm_only=True,
        jobs=2,
    )
    assert res.n_failed == 0
    build_report(res.out_dir)
    return res.out_dir
