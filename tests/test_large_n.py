"""Large N (docs/experiments.md, "Large N"): a team whose TDMA frame and queueing wait exceed
the deadline is a valid configuration, but the summary flags it (``every_packet_late``),
``carrynet run`` warns in one line on stderr and the report says so."""

import pandas as pd
import pytest

from carrynet.api import late_warning, run
from carrynet.cli import main
from carrynet.metrics import every_packet_late
from carrynet.report.findings import _deadline

SHORT = {"mission.n_segments": 1}  # 10 s


def test_the_flag_from_the_counts():
    assert every_packet_late({"packets_delivered": 0, "packets_late": 3}) == 1
    assert every_packet_late({"packets_delivered": 1, "packets_late": 300}) == 0
    # no packet reached anyone (all erased): not "late"
    assert every_packet_late({"packets_delivered": 0, "packets_late": 0}) == 0


@pytest.mark.parametrize(("scenario", "n", "late"), [("S1", 16, 0), ("S1", 20, 1), ("S0", 8, 0),
                                                      ("S0", 12, 1)])  # fmt: skip
def test_the_threshold_of_the_paper_scheme(scenario, n, late):
    # every packet is late once D_q at the longest period exceeds D_max = 0.15 s:
    # T_f^2 / (T_s,max - T_f) > 0.15, T_f = N * 4 ms + 1 ms; FF+PI (T_max = 0.12 s):
    # N = 20, T_f = 0.081: 0.081^2 / 0.039 = 0.168 > 0.15 (N = 16, T_f = 0.065: 0.077, no);
    # fixed 0.06 s: N = 12, T_f = 0.049: 0.049^2 / 0.011 = 0.218 > 0.15 (N = 8: 0.041, no)
    res = run(scenario, n_robots=n, overrides=SHORT, comm_only=True)
    assert res.summary["every_packet_late"] == late
    assert (res.summary["loss_rate"] == 1.0) == bool(late)
    assert (late_warning(res.config, res.summary) is not None) == bool(late)


def test_run_warns_in_one_line_and_succeeds(capsys):
    args = ["run", "S2", "--comm-only", "--robots", "24", "--set", "mission.n_segments=1"]
    assert main(args) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "carrynet: warning: every packet missed the deadline (channel.d_max_s = 0.15 s; N = 24, "
        'TDMA frame 97 ms): the loss is 100 % (docs/experiments.md, "Large N")'
    ]
    assert main(["run", "S2", "--comm-only", "--set", "mission.n_segments=1"]) == 0
    assert "warning" not in capsys.readouterr().err


def test_the_report_names_the_cells():
    s = pd.DataFrame({
        "experiment": ["scale", "scale", "scale"], "cell": ["N=16", "N=24", "N=24"],
        "n_robots": [16, 24, 24], "metric": ["every_packet_late", "every_packet_late", "loss_rate"],
        "mean": [0.0, 1.0, 1.0]})  # fmt: skip
    text = _deadline(s)
    assert text.startswith("Every packet missed the deadline in 1 cell(s): scale/N=24 (N = 24, "
                           "100% of its runs); their loss is 100 %")  # fmt: skip
    assert _deadline(s[s["cell"] == "N=16"]) is None
