"""The readings of the paper: an override reading reruns the cells it changes into its
sub-store (the others are taken from the main store) and the report lists the claims whose
verdict moves; a column reading evaluates the claims on the substituted metrics."""

from __future__ import annotations

import pandas as pd
import pytest

import carrynet
from carrynet.errors import ConfigError
from carrynet.report.readings import evaluate_reading
from carrynet.store.reader import StoreReader
from carrynet.store.readings import (
    RECEIVED_STATE_V,
    TIME_AVG_DELAY,
    Reading,
    reading_dir,
    readings,
)

#: an override that exists today: S2's random rotation replaced by round-robin
RR = Reading(
    name="rr_test",
    summary="S2 with round-robin rotation",
    sentence="(test only)",
    where="-",
    overrides=(("leadership.policy", "round_robin"),),
    experiments=("main",),
    scenarios=("S2",),
)


@pytest.fixture(scope="module")
def rr_store(tmp_path_factory):
    root = tmp_path_factory.mktemp("rr")
    res = carrynet.reproduce(
        root, seeds=2, only=["main"], horizon_s=20, comm_only=True, jobs=1, reading_list=(RR,)
    )
    assert res.n_failed == 0 and res.readings["rr_test"].n_failed == 0
    return res


def test_override_reading_reruns_only_the_cells_it_changes(rr_store):
    sub = rr_store.readings["rr_test"]
    assert sub.out_dir == reading_dir(rr_store.out_dir, "rr_test")
    # main: 4 scenarios x 2 profiles x 2 seeds = 16 runs; S2's 2 profiles x 2 seeds = 4 are
    # new, the other 12 are the main store's (taken, not run again)
    assert sub.manifest["n_unique_runs"] == 16
    assert (sub.manifest["n_executed"], sub.manifest["n_resumed"]) == (4, 12)
    runs = sub.runs.set_index(["cell", "seed"])
    main = rr_store.runs.set_index(["cell", "seed"])
    s2 = runs.index.get_level_values("cell").str.startswith("S2/")
    assert (runs.loc[s2, "cfg.leadership.policy"] == "round_robin").all()
    assert (runs.loc[~s2, "run_id"] == main.loc[runs.index[~s2], "run_id"]).all()
    assert (main.loc[runs.index[s2], "cfg.leadership.policy"] == "random").all()
    assert sub.manifest["reading"] == {
        "name": "rr_test", "overrides": {"leadership.policy": "round_robin"}, "scenarios": ["S2"],
    }  # fmt: skip


def test_override_reading_lists_the_claims_whose_verdict_moves(rr_store):
    res = evaluate_reading(RR, StoreReader(rr_store.out_dir))
    assert res.status == ""
    aff = res.affected.set_index("id")
    # every claim of experiment main that the store holds is affected; the scalability and
    # sensitivity ones are not (the reading did not rerun them)
    assert "jain_S2" in aff.index and "scal_jain_N8" not in aff.index
    # cells the reading leaves unchanged give the same value
    assert aff.loc["loss_S0", "carrynet"] == aff.loc["loss_S0", "reading value"]
    assert aff.loc["jain_S0", "reading verdict"] == aff.loc["jain_S0", "verdict"]
    # the S2 value under the reading is the sub-store's own
    sub = StoreReader(reading_dir(rr_store.out_dir, "rr_test")).summary
    jain = sub[(sub["cell"] == "S2/nominal") & (sub["metric"] == "jain")].iloc[0]
    assert aff.loc["jain_S2", "reading value"].startswith(f"{jain['mean']:.3g}")
    moved = res.moved.set_index("id")
    want = aff[aff["verdict"] != aff["reading verdict"]]
    pd.testing.assert_frame_equal(moved, want)


def test_override_reading_not_run_says_so(comm_store_dir):
    res = evaluate_reading(RR, StoreReader(comm_store_dir))
    assert res.status.startswith("not run") and res.moved.empty


def test_column_reading_substitutes_the_metrics(comm_store_dir):
    res = evaluate_reading(TIME_AVG_DELAY, StoreReader(comm_store_dir))
    assert res.status == ""
    aff = res.affected.set_index("id")
    assert {"ccomm_S0", "ccomm_S2", "jcomb_S0", "sens_kp_0.6"} <= set(aff.index)
    assert "loss_S0" not in aff.index
    # S0 samples at a fixed period: the time average of D(t) is the per-packet mean up to the
    # window's edges (one packet in about 3300), so C_comm barely moves
    st = StoreReader(comm_store_dir).summary
    sel = (st["cell"] == "S0/nominal") & (st["experiment"] == "main")
    c = st[sel & (st["metric"] == "C_comm")].iloc[0]["mean"]
    c_t = st[sel & (st["metric"] == "C_comm_time_avg")].iloc[0]["mean"]
    assert c_t == pytest.approx(c, rel=1e-3)


def test_column_reading_without_its_metrics_is_not_available(comm_store_dir):
    res = evaluate_reading(RECEIVED_STATE_V, StoreReader(comm_store_dir))
    assert res.status.startswith("not available") and "comm-only" in res.status


def test_a_reading_is_columns_or_overrides():
    with pytest.raises(ConfigError):
        Reading("x", "x", "x", "x")
    with pytest.raises(ConfigError):
        Reading("x", "x", "x", "x", columns=(("a", "b"),), overrides=(("k", 1),))
    with pytest.raises(ConfigError):
        Reading("x", "x", "x", "x", overrides=(("k", 1),))  # names no experiment
    assert [r.name for r in readings()][:2] == ["time_avg_delay", "received_state_v"]


def test_report_opens_with_the_headline_and_shows_the_readings(reproduced):
    # the store of carrynet.reproduce (every experiment, comm-only, 20 s) with its report
    md = (reproduced / "report.md").read_text()
    heads = [line for line in md.splitlines() if line.startswith("## ")]
    # the readings come after the claims they move
    order = ["## What the study shows", "## Claims of the paper", "## Readings of the paper",
             "## Figures", "## Tables"]  # fmt: skip
    assert [h for h in heads if h in order] == order
    head = md[: md.index("## Claims of the paper")]
    assert "### Main results, nominal channel" in head and "**J_combined and loss rate**" in head
    # reproduce ran the registered override reading into its sub-store; the report shows it
    assert (reading_dir(reproduced, "handover_per_robot") / "summary.parquet").is_file()
    readings = md[md.index("## Readings of the paper") : md.index("## Figures")]
    sec = readings[readings.index("Reading handover_per_robot:") :]
    assert "not run" not in sec and "claims; as implemented:" in sec
    # a plain title, not the reading's id
    assert "### S2's sampling controller state" in readings
    # V needs the plant: the received-state reading says why it is not available
    v = readings[readings.index("Reading received_state_v:") : readings.index(
        "Reading handover_per_robot:")]  # fmt: skip
    assert "not available" in v and "comm-only" in v
