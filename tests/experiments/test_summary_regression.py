"""``summary.parquet`` of the whole study (comm-only, 2 seeds, full mission) is bit-identical
to the one recorded before the result store was refactored
(``tests/fixtures/regression_all_2seeds_comm_summary.parquet``, from 9ab1919). Only the
wall-clock metric ``wall_s`` may differ, and the labels of the cells that name a setting whose
key changed (``sampling.kp`` became ``sampling.params.kp``). Metrics added after the fixture
(``NEW``: the leadership stints, the flag ``every_packet_late`` and the metrics of the
alternative readings, docs/model.md §5, "Readings") are left out; the rest stays bit-identical."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from carrynet.experiments.study import reproduce

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
#: comm-only metrics of the readings, added after the fixture was recorded
READING_METRICS = {
    "mean_delay_time_avg_s", "C_delay_time_avg", "C_comm_time_avg", "J_combined_time_avg",
}  # fmt: skip
STATS = ["mean", "std", "ci95_lo", "ci95_hi", "diff_mean", "diff_ci95_lo", "diff_ci95_hi"]
#: metrics the recorded summary predates (``every_packet_late``: docs/experiments.md, "Large N")
NEW = {"leader_stints", "every_packet_late"} | READING_METRICS


def test_summary_identical_to_the_recorded_one(tmp_path):
    res = reproduce(tmp_path, seeds=2, comm_only=True, jobs=2, with_readings=False)
    full = pd.read_parquet(tmp_path / "summary.parquet")
    want = pd.read_parquet(FIXTURES / "regression_all_2seeds_comm_summary.parquet")
    assert set(full["metric"]) - set(want["metric"]) == NEW
    keep = ~full["metric"].isin(NEW).to_numpy()
    got = full[keep].reset_index(drop=True)
    for col in ("cell", "param", "ref_cell"):
        want[col] = want[col].str.replace("sampling.kp", "sampling.params.kp", regex=False)
    assert list(got.columns) == list(want.columns)
    wall = (got["metric"] == "wall_s").to_numpy()
    assert (wall == (want["metric"] == "wall_s").to_numpy()).all()
    got.loc[wall, STATS] = want.loc[wall, STATS] = 0.0
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    ours = res.summary[keep].reset_index(drop=True)
    pd.testing.assert_frame_equal(ours.loc[~wall], got.loc[~wall], check_exact=True)
