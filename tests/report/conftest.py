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


@pytest.fixture(scope="session")
def optimize_store_dir(tmp_path_factory):
    """``carrynet optimize`` (3 trials of one parameter, 2 seeds, 10 s, comm-only, verified
    on 2 held-out seeds) without its report; returns the store directory."""
    from carrynet.cli import main

    out = tmp_path_factory.mktemp("optimize") / "opt"
    rc = main(["optimize", "--scenario", "S0", "--param", "sampling.t_fixed_s=0.04:0.12",
               "--objective", "loss_rate:min", "--objective", "mean_ts_s:max", "--trials", "3",
               "--seeds", "2", "--verify-seeds", "2", "--sampler", "random", "--sampler-seed",
               "1", "--comm-only", "--horizon-s", "10", "--jobs", "1", "--no-report",
               "--out", str(out)])  # fmt: skip
    assert rc == 0
    return out
