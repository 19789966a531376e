"""Shared synthetic stores (made once per test session with the real simulator)."""

from __future__ import annotations

import pytest
from tests.report.synth import write_store


@pytest.fixture(scope="session")
def store_dir(tmp_path_factory):
    """Two seeds; the plant runs for the nominal main cells, the rest is comm-only."""
    return write_store(tmp_path_factory.mktemp("store"), seeds=(0, 1), plant={"main/nominal"})


@pytest.fixture(scope="session")
def comm_store_dir(tmp_path_factory):
    """A communication-only store (no plant columns at all), two seeds, paper scenarios."""
    return write_store(
        tmp_path_factory.mktemp("comm"), seeds=(0, 1), main_scenarios=("S0", "S1", "S2", "Baseline")
    )
