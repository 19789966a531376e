"""Validation that completes before any work (docs/reliability.md, "Inputs"): the evaluation
window inside the mission, the sampling bounds holding a slot multiple, the size of a run
bounded, the Python API's own arguments; names that become paths; report.md's escaping."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import carrynet
from carrynet import limits
from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.experiments.definitions import Experiment
from carrynet.experiments.studies import Study
from carrynet.names import check_name
from carrynet.net.sampling import align_period_s, register_sampling
from carrynet.profiles import Phase, register_profile
from carrynet.report.tables import md_code, md_text, to_markdown
from carrynet.scenarios import scenario_config
from carrynet.store.readings import Reading, reading_dir

sys.path.insert(0, str(Path(__file__).parent))
from test_reliability_inputs import assert_refused, cli  # noqa: E402


@pytest.fixture(autouse=True)
def _log_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("CARRYNET_LOG_DIR", str(tmp_path / "logs"))


# ---- the evaluation window -----------------------------------------------------------------
@pytest.mark.parametrize(
    "ov, says",
    [
        ({"metrics.window_end_s": 250}, "metrics.window_end_s=250 is past the end of the mission"),
        # 20 s mission (--horizon-s 20) with the window of a 200 s one
        ({"mission.n_segments": 2, "metrics.window_end_s": 120}, "past the end of the mission"),
        ({"metrics.window_start_s": 200}, "metrics.window_start_s=200 must be below"),
        ({"metrics.window_start_s": 50, "metrics.window_end_s": 40}, "must be below"),
        ({"metrics.window_end_s": -0.5}, "or -1 \\(the end of the mission\\)"),
    ],
)
def test_a_window_outside_the_mission_is_refused_before_any_work(ov, says):
    with pytest.raises(ConfigError, match=says):
        scenario_config("S0", overrides=ov)
    sets = [a for k, v in ov.items() for a in ("--set", f"{k}={v}")]
    assert_refused(cli(["run", "S0", "--comm-only", *sets]), "metrics.")
    assert_refused(cli(["sweep", "--comm-only", "--grid", "channel.p_loss=0.1", *sets]))


def test_the_window_at_the_mission_end_is_accepted():
    cfg = scenario_config("S0", overrides={"metrics.window_end_s": 200.0})
    assert cfg.window_s == (0.0, 200.0)


# ---- sampling bounds and the slot grid -----------------------------------------------------
def test_bounds_that_hold_no_slot_multiple_are_refused():
    # [0.05, 0.05] with 4 ms slots: 0.048 (12 slots) < 0.05 < 0.052 (13 slots); T_s was
    # rounded to 0.048, outside the bounds; now refused, naming both neighbours
    ov = {"sampling.t_min_s": 0.05, "sampling.t_max_s": 0.05}
    with pytest.raises(ConfigError, match=r"holds no multiple of frame\.slot_s=0\.004.*0\.052 "
                       r"or 0\.048"):  # fmt: skip
        scenario_config("S2", overrides=ov)
    assert_refused(cli(["run", "S2", "--comm-only", *(f"--set={k}={v}" for k, v in ov.items())]))
    # the fixed policy applies no slot rounding: the same bounds do not concern it
    scenario_config("S0", overrides=ov)


def test_the_first_period_must_lie_inside_the_bounds():
    ov = {"sampling.t_min_s": 0.048, "sampling.t_max_s": 0.048}
    with pytest.raises(ConfigError, match=r"sampling\.t_fixed_s=0\.06, the first period"):
        scenario_config("S1", overrides=ov)


def test_bounds_with_one_slot_multiple_keep_every_period_inside():
    ov = {"sampling.t_min_s": 0.048, "sampling.t_max_s": 0.048, "sampling.t_fixed_s": 0.048,
          "mission.n_segments": 1}  # fmt: skip
    res = carrynet.run("S1", overrides=ov, comm_only=True, seed=3)
    ts = res.trace["ts_s"].to_numpy()
    assert np.all(ts == 0.048), np.unique(ts)  # 12 slots of 4 ms, all the run long


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(
    slot=st.sampled_from([0.001, 0.004, 0.005, 0.0125]),
    lo=st.floats(0.001, 0.2),
    width=st.floats(0.0, 0.1),
    p=st.floats(0.0, 1.0),
)
def test_aligned_periods_stay_inside_every_accepted_bound(slot, lo, width, p):
    """Whenever the bounds are accepted (they hold a slot multiple), every aligned period lies
    inside them; when refused, no multiple fits."""
    hi = lo + width
    k = max(1, math.ceil(lo / slot - 1e-9))
    fits = k * slot <= hi + 1e-12
    ov = {"sampling.t_min_s": lo, "sampling.t_max_s": hi, "frame.slot_s": slot,
          "sampling.t_fixed_s": lo}  # fmt: skip
    try:
        scenario_config("S1", overrides=ov)
    except ConfigError as exc:
        assert not fits and "holds no multiple" in str(exc)
        return
    assert fits
    t = align_period_s(p, slot, lo, hi)
    assert lo - 1e-12 <= t <= hi + 1e-12


def test_the_default_configurations_are_accepted_unchanged():
    for sc in ("Baseline", "S0", "S1", "S2", "S2-RR"):
        cfg = scenario_config(sc)
        assert cfg.sampling.t_fixed_s == 0.06 and cfg.window_s == (0.0, 200.0)


# ---- the size of a run ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "ov, bound",
    [
        # 100,000 segments x 10 s = 1e6 s: 4 robots x 1e6 s / 1 ms = 4e9 robot-steps
        ({"mission.n_segments": 100000}, "robot-steps"),
        ({"mission.segment_s": 1e9}, "robot-steps"),
        # 200 s / 1 us = 2e8 trace rows
        ({"sim.trace_dt_s": 1e-6}, "trace rows"),
        # 200 s / 1e-7 s = 2e9 packets
        ({"sampling.t_min_s": 1e-7}, "packets"),
    ],
)
def test_a_run_too_large_for_memory_is_refused_with_the_bound(ov, bound):
    names = {"robot-steps": "n_robots x mission length / plant.timestep_s = ",
             "trace rows": "mission length / sim.trace_dt_s = ",
             "packets": "mission length / min(sampling.t_fixed_s, sampling.t_min_s)"}  # fmt: skip
    with pytest.raises(ConfigError, match=r"the run is too large: " + names[bound].replace(
            "(", r"\(").replace(")", r"\)").replace(".", r"\.")):  # fmt: skip
        scenario_config("S0", overrides=ov)
    sets = [a for k, v in ov.items() for a in ("--set", f"{k}={v}")]
    assert_refused(cli(["run", "S0", "--comm-only", *sets]), "the run is too large")


def test_the_largest_run_allowed_is_accepted():
    # 4 robots x T / 1 ms = 5e7 robot-steps at T = 12,500 s: 1,250 segments of 10 s
    RunConfig().with_overrides({"mission.n_segments": 1250})
    with pytest.raises(ConfigError, match="too large"):
        RunConfig().with_overrides({"mission.n_segments": 1251})
    assert limits.MAX_ROBOT_STEPS == 5 * 10**7


# ---- the Python API's own arguments --------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, says",
    [
        ({"overrides": [("seed", 1)]}, "overrides must be a mapping"),
        ({"overrides": "seed=1"}, "overrides must be a mapping"),
        ({"overrides": {1: 2}}, "keys of overrides must be strings"),
        ({"comm_only": "no"}, "comm_only must be True or False, got 'no'"),
        ({"comm_only": 1}, "comm_only must be True or False"),
    ],
)
def test_the_api_refuses_wrong_argument_types(kwargs, says, monkeypatch):
    monkeypatch.setattr("carrynet.api.cosimulate", _no_work)
    with pytest.raises(ConfigError, match=says):
        carrynet.run("S0", **kwargs)


def _no_work(*a, **k):  # pragma: no cover - must not be reached
    raise AssertionError("work started")


# ---- names that become paths ---------------------------------------------------------------
@pytest.mark.parametrize(
    "name, rule",
    [
        ("../../../X", "path separator"),
        ("/abs/name", "path separator"),
        ("a\\b", "path separator"),
        ("..", "'..'"),
        ("x..y", "'..'"),
        ("~root", "'~'"),
        ("", "empty"),
        ("a\nb", "control characters"),
        (3, "must be a string"),
    ],
)
def test_names_that_could_leave_their_directory_are_refused(name, rule, tmp_path):
    with pytest.raises(ConfigError, match=rule):
        check_name(name, "reading")
    with pytest.raises(ConfigError, match=rf"reading name .* {rule}"):
        Reading(name, "s", "w", "x", overrides=(("seed", 1),), experiments=("main",))
    with pytest.raises(ConfigError, match=rule):
        reading_dir(tmp_path, name)
    with pytest.raises(ConfigError, match=rf"experiment name .*{rule}"):
        Experiment(name, "d")
    with pytest.raises(ConfigError, match=rf"study name .*{rule}"):
        Study(name, "d", list, False)
    with pytest.raises(ConfigError, match=rf"sampling policy name .*{rule}"):
        register_sampling(name, object())
    with pytest.raises(ConfigError, match=rf"channel profile name .*{rule}"):
        register_profile(name, [Phase(0.0, 0.0, 0.0, 0.0, 0.0)])
    assert not any(tmp_path.iterdir())


def test_a_phase_name_with_a_separator_is_refused(tmp_path):
    toml = "[[channel.phases]]\nstart_s=0.0\njitter_lo_s=0.0\njitter_hi_s=0.0\n"
    toml += "exp_mean_s=0.0\nextra_loss=0.0\nname='../x'\n"
    assert_refused(cli(["run", "S0", "--comm-only", "--config", "p.toml"], {"p.toml": toml}),
                   "channel.phases[0].name='../x' must not hold a path separator")  # fmt: skip
    assert Phase(0.0, 0.0, 0.0, 0.0, 0.0, "<script>").name == "<script>"  # text, not a path


# ---- report.md escapes what report.html escapes --------------------------------------------
def test_markdown_escapes_html_and_holds_any_code_span():
    assert md_text("<script>alert(1)</script> & co") == (
        "&lt;script&gt;alert(1)&lt;/script&gt; &amp; co"
    )
    assert md_code("results") == "`results`"
    assert md_code("res`ults") == "``res`ults``"  # one backtick inside: a fence of two
    assert md_code("a``b`") == "``` a``b` ```"  # ends with one: padded
    import pandas as pd

    table = to_markdown(pd.DataFrame({"phase": ["<script>x</script>", "a|b"]}))
    assert "<script>" not in table and "&lt;script&gt;x&lt;/script&gt;" in table
    assert "a\\|b" in table
