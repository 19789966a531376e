"""The ns-3 study's independence-of-receivers table and findings (carrynet.report.ns3_receivers)
and the edge-ns3 comparison, read from a store with the study's layout written by the real code.
As in tests/report/test_ns3_report.py, the ns-3 cells are stood in for by the parametric model
(harsh), whose followers share one fate: phi = 1 exactly, which the table must find."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from carrynet.experiments.definitions import Cell, Experiment
from carrynet.experiments.executors import execute_run
from carrynet.experiments.study import plan
from carrynet.report.ns3 import comparison, ns3_findings
from carrynet.report.ns3_receivers import (
    independence_blocks,
    independence_table,
    status_matrix,
    verdict,
)
from carrynet.store.reader import StoreReader
from carrynet.store.tables import build_runs_table, build_summary_table
from carrynet.store.writer import StoreWriter


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> StoreReader:
    per_phase = (("metrics.per_phase", True),)
    cells = (
        Cell("nominal/parametric", "S0", "nominal", overrides=per_phase,
             ref_cell="nominal/parametric"),
        Cell("nominal/ns3", "S0", "harsh", overrides=per_phase, ref_cell="nominal/parametric"),
        Cell("edge/ns3", "S0", "harsh", overrides=per_phase + (("channel.p_loss", 0.1),),
             ref_cell="nominal/parametric"),
    )  # fmt: skip
    exps = [Experiment("ns3_S0", "stand-in", cells)]
    rows = plan(exps, 2, comm_only=True)
    w = StoreWriter(tmp_path_factory.mktemp("s"))
    w.create()
    for r in rows:
        assert execute_run(r.config, True, str(w.root))["status"] == "ok"
    runs = build_runs_table(w, rows)
    w.write_tables(runs, build_summary_table(runs, exps))
    w.write_manifest({"seeds": [0, 1], "synthetic": True})
    return StoreReader(w.root)


def test_status_matrix_per_receiver_columns_and_shared_fate():
    pk = pd.DataFrame({
        "gen_time_s": [0.0, 0.1], "sender": [0, 1], "status": ["erased", "late"],
        "r0_status": ["sender", "delivered"], "r1_status": ["erased", "sender"],
        "r2_status": ["delivered", "late"],
    })  # fmt: skip
    assert status_matrix(pk, 3).tolist() == [[-1, 1, 0], [0, -1, 2]]
    # without per-robot columns: the packet's fate at every robot but its sender
    shared = pk[["gen_time_s", "sender", "status"]]
    assert status_matrix(shared, 3).tolist() == [[-1, 1, 1], [2, -1, 2]]


def test_verdicts():
    assert [verdict(v) for v in (0.0, 0.1, -0.05, 0.5, 0.9, 1.0, math.nan)] == [
        "independent", "independent", "independent", "partly shared", "shared", "shared",
        "no loss",
    ]  # fmt: skip


def test_the_table_finds_the_shared_fate_of_a_parametric_stand_in(store):
    t = independence_table(store)
    # S0's followers are robots 1, 2, 3; two ns-3 stand-in cells x three phases
    assert list(t["profile"].unique()) == ["nominal-ns3", "edge-ns3"]
    assert list(t["phase"].unique()) == ["good", "congested", "recovery"]
    assert (t["seeds"] == 2).all()
    # one fate: P(both lost) = P(lost), phi = 1 in every run (so a zero-width interval)
    assert np.allclose(t["phi"], 1.0, rtol=1e-12) and np.allclose(t["model_phi"], 1.0)
    assert np.allclose(t["p_both"], t["p_lost"], rtol=1e-12)
    assert (t["verdict"] == "shared").all()
    # harsh's congested phase loses more than its good one (0.35 against 0.05 extra erasure)
    nominal = t[t["profile"] == "nominal-ns3"].set_index("phase")
    assert nominal.loc["congested", "p_lost"] > nominal.loc["good", "p_lost"]
    (block,) = independence_blocks(store)
    assert block.name == "ns3_receivers" and len(block.df) == 6


def test_the_findings_compare_edge_with_nominal_and_state_independence(store):
    text = comparison(store, "S0", "edge", "nominal")
    assert text.startswith("S0, edge, ns-3 against the parametric model (nominal) (good/")
    found = [t for _, t in ns3_findings(store)]
    assert found[0] == comparison(store, "S0", "nominal")
    assert found[1] == text
    indep = [t for t in found if t.startswith("Independence of receivers")]
    assert len(indep) == 2
    assert indep[0].startswith("Independence of receivers under nominal-ns3 (S0): good phi 1 "
                               "(shared; P(both lost)")  # fmt: skip
    assert indep[0].endswith("the parametric model's one fate per packet is phi = 1.")
