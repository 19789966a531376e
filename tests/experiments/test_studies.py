"""The studies beyond the paper (``carrynet study NAME``): their cells, a reduced run end to
end with its report section, and the findings read from a summary with known numbers."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from carrynet.cli import main
from carrynet.experiments.studies import STUDIES, get_study
from carrynet.report.findings import _burst, _fairness, _handover_state, _oracle, _t_rot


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
    assert (
        "unknown study 'nosuch'; choose one of burst, handover, clock, oracle, fairness, t_rot"
        in (capsys.readouterr().err)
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


def test_rotation_studies_cells():
    fair = STUDIES["fairness"].experiments()[0]
    assert len(fair.cells) == 2 * 3 * 7  # profiles x policies x N = 4, 6, ..., 16
    cfg = fair.cell("airtime_deficit/harsh/N=16").config(0)
    assert (cfg.leadership.policy, cfg.n_robots, cfg.channel.profile) == (
        "airtime_deficit", 16, "harsh",
    )  # fmt: skip
    t_rot = STUDIES["t_rot"].experiments()[0]
    assert [c.config(0).leadership.t_rot_s for c in t_rot.cells] == [2.5, 5.0, 10.0, 20.0, 40.0]
    assert not STUDIES["fairness"].plant and not STUDIES["t_rot"].plant


def test_a_reduced_t_rot_study_and_its_figure(tmp_path, capsys):
    out = tmp_path / "t_rot"
    rc = main(["study", "t_rot", "--seeds", "3", "--horizon-s", "40", "-j", "1",
               "--out", str(out)])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    assert (out / "report" / "figures" / "study_t_rot.png").is_file()
    s = pd.read_parquet(out / "summary.parquet")
    stints = s[(s["metric"] == "leader_stints") & (s["cell"] == "leadership.t_rot_s=40")]
    assert float(stints["mean"].iloc[0]) == 1.0  # one epoch covers the 40 s mission


def test_a_reduced_fairness_study_and_its_figures(tmp_path, capsys):
    out = tmp_path / "fairness"
    rc = main(["study", "fairness", "--seeds", "1", "--horizon-s", "20", "-j", "1",
               "--out", str(out)])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    for name in ("study_fairness", "study_fairness_stints"):
        assert (out / "report" / "figures" / f"{name}.png").is_file()
    runs = pd.read_parquet(out / "runs.parquet")
    rr = runs[runs["cell"].str.startswith("round_robin/")]
    assert (rr["leader_stints"] == 2).all()  # 20 s of T_rot = 10 s: two epochs, two leaders


def test_fairness_and_t_rot_findings_by_hand():
    nan = math.nan
    s = _summary([
        ("fairness", "random/nominal/N=16", "jain", 0.6, 0.55, 0.65, nan, nan, nan),
        ("fairness", "random/nominal/N=16", "leader_stints", 19.2, 19, 19.4, nan, nan, nan),
        ("fairness", "airtime_deficit/nominal/N=16", "jain", 0.999, 0.998, 1.0, nan, nan, nan),
        ("fairness", "airtime_deficit/nominal/N=16", "leader_stints", 31, 31, 31, nan, nan, nan),
    ])  # fmt: skip
    s["param_value"] = 16.0
    assert _fairness(s) == (
        "Jain index (leadership stints) at the largest team, nominal N=16: random 0.6 [0.55, "
        "0.65] (19.2 stints), airtime_deficit 0.999 [0.998, 1] (31 stints)."
    )
    t = _summary([
        ("t_rot", "leadership.t_rot_s=2.5", "jain", 0.97, 0.96, 0.98, nan, nan, nan),
        ("t_rot", "leadership.t_rot_s=40", "jain", 0.58, 0.52, 0.64, nan, nan, nan),
    ])  # fmt: skip
    t["param_value"], t["n"] = [2.5, 40.0], 20
    assert _t_rot(t).startswith(
        "S2's Jain index goes from 0.97 [0.96, 0.98] at T_rot = 2.5 s to 0.58 [0.52, 0.64] at "
        "40 s (20 seeds)"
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
