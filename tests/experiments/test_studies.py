"""The studies beyond the paper (``carrynet study NAME``): their cells, a reduced run end to
end with its report section, and the findings read from a summary with known numbers."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from carrynet.cli import main
from carrynet.experiments.studies import STUDIES, get_study
from carrynet.report.findings import _burst, _handover_state, _oracle


def test_every_study_resolves_its_cells():
    for name, st in STUDIES.items():
        for exp in st.experiments():
            for cell in exp.cells:
                cfg = cell.config(0)  # every part named is registered, every value valid
                assert cfg.seed == 0, (name, cell.name)
                assert cell.ref_cell in {c.name for c in exp.cells}
    burst = {c.name for c in STUDIES["burst"].experiments()[0].cells}
    assert burst == {"bernoulli", "burst=1", "burst=2", "burst=5", "burst=10"}
    handover = STUDIES["handover"].experiments()[0]
    assert len(handover.cells) == 4 * 5  # 4 handover costs x 5 rotation periods
    assert handover.cells[0].config(0).mac.name == "tdma_negotiated"
    clock = STUDIES["clock"].experiments()[0]
    assert [c.config(0).mac.params.clock_sigma_s for c in clock.cells][-1] == 0.002  # 2 guards


def test_a_reduced_study_and_its_report(tmp_path, capsys):
    out = tmp_path / "clock"
    rc = main(["study", "clock", "--seeds", "2", "--horizon-s", "10", "-j", "1",
               "--out", str(out)])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    md = (out / "report.md").read_text()
    assert "## Studies beyond the paper" in md and "**clock.** S0's loss goes from" in md
    assert (out / "report" / "figures" / "study_clock.png").is_file()
    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == 7 * 2 and (runs["status"] == "ok").all()


def test_unknown_study_is_refused_before_anything_is_written(tmp_path, capsys):
    assert main(["study", "nosuch", "--out", str(tmp_path / "x")]) == 2
    assert "unknown study 'nosuch'; choose one of burst, handover, clock, oracle" in (
        capsys.readouterr().err
    )
    assert not (tmp_path / "x").exists()
    with pytest.raises(Exception, match="unknown study"):
        get_study("nosuch")


def _summary(rows):
    cols = ["experiment", "cell", "metric", "mean", "ci95_lo", "ci95_hi", "diff_mean",
            "diff_ci95_lo", "diff_ci95_hi"]  # fmt: skip
    return pd.DataFrame(rows, columns=cols)


def test_oracle_finding_by_hand():
    # S0 0.06, FF+PI 0.05, oracle 0.04: FF+PI achieves (0.06 - 0.05) / (0.06 - 0.04) = 50 %
    nan = math.nan
    s = _summary([
        ("oracle", "S0/nominal", "J_combined", 0.06, 0.059, 0.061, 0, 0, 0),
        ("oracle", "S1/nominal", "J_combined", 0.05, 0.049, 0.051, nan, nan, nan),
        ("oracle", "oracle/nominal", "J_combined", 0.04, 0.039, 0.041, nan, nan, nan),
    ])  # fmt: skip
    text = _oracle(s)
    assert "FF+PI achieves 50% of the oracle's improvement" in text
    assert "oracle 0.04 [0.039, 0.041]" in text and "harsh" not in text


def test_burst_finding_reports_the_paired_difference():
    s = _summary([
        ("burst_S1", "burst=10", "loss_rate", 0.12, 0.11, 0.13, 0.02, 0.01, 0.03),
        ("burst_S1", "burst=10", "mean_dhat_s", 0.05, 0.04, 0.06, 0.001, 0.0, 0.002),
    ])  # fmt: skip
    assert _burst(s) == (
        "Bursts of 10 packets against independent loss at the same mean loss change (paired "
        "difference, 95 % interval) S1: loss 0.02 [0.01, 0.03], mean D̂ 1 [0, 2] ms."
    )


def test_the_handover_state_and_event_studies():
    (exp,) = STUDIES["handover_state"].experiments()
    modes = {c.name: c.config(0).leadership.handover for c in exp.cells}
    assert modes == {"S1": "shared", "S2/shared": "shared", "S2/per_robot": "per_robot",
                     "S2/reset": "reset"}  # fmt: skip
    assert not STUDIES["handover_state"].plant and STUDIES["event"].plant
    (ev,) = STUDIES["event"].experiments()
    assert [c.config(0).sampling.policy for c in ev.cells] == [
        "fixed",
        "delay_aware",
        "event_triggered",
    ]


def test_handover_state_finding_by_hand():
    nan = math.nan
    s = _summary([
        ("handover_state", "S1", "packets_attempted", 4000, 3990, 4010, 0, 0, 0),
        ("handover_state", "S2/per_robot", "loss_rate", 0.11, 0.1, 0.12, 0.007, 0.005, 0.009),
        ("handover_state", "S2/per_robot", "packets_attempted", 3520, 3500, 3540,
         -480, -600, -400),
        ("handover_state", "S2/reset", "loss_rate", 0.1, 0.09, 0.11, nan, nan, nan),
    ])  # fmt: skip
    text = _handover_state(s)
    # loss: 0.007 * 100 = 0.7 points; packets: -480 / 4000 = -12 %, -600 / 4000 = -15 %,
    # -400 / 4000 = -10 %; reset has no packet row and is left out
    assert "per_robot: loss 0.7 [0.5, 0.9] points, packets -12 [-15, -10] %." in text
    assert "reset" not in text and "shared:" not in text
