"""The ns-3 validation study's definition and the per-phase metrics it reads
(``metrics.per_phase``); the ns-3 runs themselves are in the study (docs/ns3-validation.md)."""

import dataclasses
import math

from carrynet.api import run
from carrynet.experiments.studies import STUDIES
from carrynet.metrics import PHASE_METRICS, comm_metrics, phase_windows_s


def test_the_ns3_study_pairs_each_scenario_and_profile_with_its_ns3_counterpart():
    exps = STUDIES["ns3"].experiments()
    assert [e.name for e in exps] == ["ns3_S0", "ns3_S1", "ns3_S2", "ns3_Baseline"]
    assert not STUDIES["ns3"].plant
    for exp in exps:
        assert [c.name for c in exp.cells] == [
            "nominal/parametric", "nominal/ns3", "harsh/parametric", "harsh/ns3", "edge/ns3",
        ]  # fmt: skip
        for cell in exp.cells[:4]:  # edge/ns3: tests/test_ns3_validation.py
            cfg = cell.config(0)
            assert cfg.metrics.per_phase
            profile = cell.name.split("/")[0]
            if cell.name.endswith("/ns3"):
                assert cfg.network.simulator == "ns3" and cfg.channel.profile == f"{profile}-ns3"
            else:
                assert cfg.network.simulator == "parametric" and cfg.channel.profile == profile
            assert cell.ref_cell == f"{profile}/parametric"
    assert exps[3].cells[1].config(0).mac.name == "csma"  # the Baseline: 802.11 DCF alone


def test_per_phase_metrics_are_the_metrics_over_each_phase_window():
    """``<metric>@<phase>`` equals :func:`comm_metrics` with the window set to the phase, and
    the default summary has none of them (the parametric path's numbers unchanged)."""
    plain = run("S1", seed=1, comm_only=True)
    assert not any("@" in k for k in plain.summary)
    res = run("S1", seed=1, comm_only=True, overrides={"metrics.per_phase": True})
    cfg = res.config
    assert {k: v for k, v in res.summary.items() if "@" not in k and k != "wall_s"} == {
        k: v for k, v in plain.summary.items() if k != "wall_s"
    }
    # nominal: good [0, 60), congested [60, 120), recovery [120, 200)
    assert phase_windows_s(cfg) == [("good", 0.0, 60.0), ("congested", 60.0, 120.0),
                                    ("recovery", 120.0, 200.0)]  # fmt: skip
    for name, a, b in phase_windows_s(cfg):
        m = dataclasses.replace(cfg.metrics, window_start_s=a, window_end_s=b)
        ref = comm_metrics(res.log, dataclasses.replace(cfg, metrics=m))
        for key in PHASE_METRICS:
            got = res.summary[f"{key}@{name}"]
            assert got == ref[key] or (math.isnan(got) and math.isnan(ref[key]))
    # the congested phase loses more than the good one (0.25 against 0.05 erasure)
    assert res.summary["loss_rate@congested"] > res.summary["loss_rate@good"]
    # a window that starts at 100 s cuts the congested phase and drops the good one
    cut = dataclasses.replace(cfg.metrics, window_start_s=100.0)
    assert [w[0] for w in phase_windows_s(dataclasses.replace(cfg, metrics=cut))] == [
        "congested", "recovery"]  # fmt: skip


def test_the_reports_queue_term_is_the_models():
    from carrynet.net.channel import QUEUE_MODELS, queue_delay_s
    from carrynet.report.ns3 import queue_delay_s as report_queue_delay_s

    for law, code in QUEUE_MODELS.items():
        for period in (0.017, 0.024, 0.06, 0.12):
            assert report_queue_delay_s(0.017, period, law) == queue_delay_s(0.017, period, code)
