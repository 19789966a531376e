"""``summary.parquet`` of the whole study (comm-only, 2 seeds, full mission) is bit-identical
to the one recorded before the result store was refactored
(``tests/fixtures/regression_all_2seeds_comm_summary.parquet``, from 9ab1919). Only the
wall-clock metric ``wall_s`` may differ, and the labels of the cells that name a setting whose
key changed (``sampling.kp`` became ``sampling.params.kp``). Metrics added since (``NEW``) are
left out of the comparison."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from carrynet.experiments.study import reproduce

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
STATS = ["mean", "std", "ci95_lo", "ci95_hi", "diff_mean", "diff_ci95_lo", "diff_ci95_hi"]
#: metrics the recorded summary predates
NEW = {"leader_stints"}


def test_summary_identical_to_the_recorded_one(tmp_path):
    res = reproduce(tmp_path, seeds=2, comm_only=True, jobs=2)
    got = pd.read_parquet(tmp_path / "summary.parquet")
    assert set(got["metric"]) >= NEW
    got = got[~got["metric"].isin(NEW)].reset_index(drop=True)
    summary = res.summary[~res.summary["metric"].isin(NEW)].reset_index(drop=True)
    want = pd.read_parquet(FIXTURES / "regression_all_2seeds_comm_summary.parquet")
    for col in ("cell", "param", "ref_cell"):
        want[col] = want[col].str.replace("sampling.kp", "sampling.params.kp", regex=False)
    assert list(got.columns) == list(want.columns)
    wall = (got["metric"] == "wall_s").to_numpy()
    assert (wall == (want["metric"] == "wall_s").to_numpy()).all()
    got.loc[wall, STATS] = want.loc[wall, STATS] = 0.0
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    pd.testing.assert_frame_equal(summary.loc[~wall], got.loc[~wall], check_exact=True)
