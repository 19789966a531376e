"""The ns-3 study's findings and figures, read from a store with the study's layout written by
the real code. The ns-3 cells are stood in for by the parametric model under the harsh profile
with per-receiver loss (so that the report code is tested without ns-3; its numbers are then
known: harsh against nominal)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from carrynet.experiments.definitions import Cell, Experiment
from carrynet.experiments.executors import execute_run
from carrynet.experiments.study import plan
from carrynet.report.figures.ns3 import (
    comparisons,
    fig_ns3_cdf,
    fig_ns3_phases,
    fig_ns3_ts,
    received_delays_s,
)
from carrynet.report.ns3 import (
    comparison,
    joint_loss_share,
    joint_losses,
    ns3_findings,
    queue_delay_s,
)
from carrynet.store.reader import StoreReader
from carrynet.store.tables import build_runs_table, build_summary_table
from carrynet.store.writer import StoreWriter


def _store(root, edge: bool = False) -> StoreReader:
    per_phase = (("metrics.per_phase", True),)
    cells = (
        Cell("nominal/parametric", "S0", "nominal", overrides=per_phase,
             ref_cell="nominal/parametric"),
        Cell("nominal/ns3", "S0", "harsh", overrides=per_phase, ref_cell="nominal/parametric"),
    )  # fmt: skip
    if edge:  # the study's extra ns-3 cell, compared with nominal's parametric cell
        cells += (Cell("edge/ns3", "S0", "harsh", overrides=per_phase,
                       ref_cell="nominal/parametric"),)  # fmt: skip
    exps = [Experiment("ns3_S0", "stand-in", cells)]
    rows = plan(exps, 2, comm_only=True)
    store = StoreWriter(root)
    store.create()
    for r in rows:
        assert execute_run(r.config, True, str(store.root))["status"] == "ok"
    runs = build_runs_table(store, rows)
    store.write_tables(runs, build_summary_table(runs, exps))
    store.write_manifest({"seeds": [0, 1], "synthetic": True})
    return StoreReader(store.root)


def test_the_finding_states_each_phase_against_the_summary(tmp_path):
    store = _store(tmp_path / "s")
    s = store.summary
    text = comparison(store, "S0", "nominal")

    def mean(cell, metric):
        r = s[(s["cell"] == cell) & (s["metric"] == metric)]
        return float(r["mean"].iloc[0])

    loss = "/".join(f"{mean('nominal/ns3', f'loss_rate@{p}'):.3g}"
                    for p in ("good", "congested", "recovery"))  # fmt: skip
    assert text.startswith("S0, nominal, ns-3 against the parametric model "
                           "(good/congested/recovery): loss " + loss)  # fmt: skip
    # harsh against nominal: the congested phase's extra loss is 0.35 against 0.20 (+0.15 >
    # 0.02) and its mean delay much longer (theta 80 ms against 40 ms): it breaks there
    assert "breaks in" in text and "congested (loss +0." in text
    # S0 at T_s = 60 ms, N = 4: D_q = (17/60) 17 ms / (43/60) = 6.72 ms in every phase
    assert "D_q alone is 6.72/6.72/6.72 ms" in text
    assert math.isclose(queue_delay_s(0.017, 0.06, "paper"), 0.017 * 17 / 43, rel_tol=1e-12)
    # harsh has no cells here: one comparison, then the receivers' finding (the stand-in's
    # followers share one fate: phi = 1, tests/test_ns3_validation_report.py)
    found = ns3_findings(store)
    assert found[0] == ("ns3", text) and len(found) == 2
    assert found[1][1].startswith("Independence of receivers under nominal-ns3 (S0): good phi 1")
    # the stand-in's logs have one fate per packet and no per-robot columns: nothing to count
    share, n = joint_loss_share(store, "ns3_S0", "nominal/ns3")
    assert n == 0 and math.isnan(share) and "every follower" not in text


def test_joint_losses_by_hand():
    # robot 0 sends; packet 0 lost at both followers (2 joint pairs), packet 1 lost at robot 2
    # only (1 pair, not joint), packet 2 received late and in time (0): 3 lost, 2 joint
    pk = pd.DataFrame({
        "r0_status": ["sender"] * 3,
        "r1_status": ["erased", "delivered", "late"],
        "r2_status": ["erased", "erased", "delivered"],
    })  # fmt: skip
    assert joint_losses(pk) == (2, 3)
    assert joint_losses(pk[["r0_status"]].rename(columns={"r0_status": "status"})) == (0, 0)


def test_received_delays_per_receiver_and_shared():
    # two packets, robots 0 (sender) and 1, 2: packet 0 received by both (5, 7 ms), packet 1
    # lost at robot 2 only: 3 received pairs
    pk = pd.DataFrame({
        "gen_time_s": [0.0, 1.0], "status": ["delivered", "erased"], "delay_s": [0.007, 0.004],
        "r0_status": ["sender", "sender"], "r0_delay_s": [np.nan, np.nan],
        "r1_status": ["delivered", "late"], "r1_delay_s": [0.005, 0.2],
        "r2_status": ["delivered", "erased"], "r2_delay_s": [0.007, np.nan],
    })  # fmt: skip
    assert sorted(received_delays_s(pk, 0.0, 2.0)) == [0.005, 0.007, 0.2]
    assert list(received_delays_s(pk, 0.5, 2.0)) == [0.2]
    shared = pk[["gen_time_s", "status", "delay_s"]]
    assert list(received_delays_s(shared, 0.0, 2.0)) == [0.007]


def test_the_figures_render(tmp_path):
    store = _store(tmp_path / "s")
    for fig in (fig_ns3_cdf(store), fig_ns3_phases(store), fig_ns3_ts(store)):
        assert fig.axes and any(ax.lines or ax.patches for ax in fig.axes)


def test_the_figures_show_edge_against_nominal_when_the_store_has_it(tmp_path):
    """Without an ``edge/ns3`` cell the figures have the paper's two profiles as rows; with
    it a third row compares edge-ns3 (here its stand-in) with the parametric nominal cell."""
    plain, edge = _store(tmp_path / "a"), _store(tmp_path / "b", edge=True)
    assert comparisons(plain) == [("nominal", "nominal"), ("harsh", "harsh")]
    assert comparisons(edge) == [("nominal", "nominal"), ("harsh", "harsh"), ("edge", "nominal")]
    cdf = fig_ns3_cdf(edge)
    assert len(cdf.axes) == 3  # 3 comparisons x 1 scenario
    last = cdf.axes[2]
    assert last.get_title() == "S0, edge-ns3 vs nominal"
    styles = {ln.get_linestyle() for ln in last.lines}
    assert styles == {"-", "--"}  # the parametric nominal cell and the edge ns-3 cell
    ts = fig_ns3_ts(edge)
    assert len(ts.axes) == 3
    assert {ln.get_label() for ln in ts.axes[2].lines} >= {"parametric", "ns3"}
    phases = fig_ns3_phases(edge)
    ticks = [t.get_text() for t in phases.axes[0].get_xticklabels()]
    assert sum(t.startswith("edg") for t in ticks) == len(ticks) // 3 > 0
