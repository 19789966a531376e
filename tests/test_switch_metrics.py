"""The metrics of a direction switch (docs/model.md §5): the J_imb area in the window after
each switch and the time until every robot applies the new command, against hand-derived
values."""

from __future__ import annotations

import numpy as np
import pytest

from carrynet.config import RunConfig
from carrynet.metrics import control_metrics, switch_areas, switch_lags_s, switch_times_s


def test_switch_area_is_the_rectangle_sum_over_the_window():
    t = np.arange(20) * 0.1  # 0.0 .. 1.9
    j = np.arange(20, dtype=float)  # J_imb(t_i) = i
    # switch 1.0, window 0.5: samples 1.0 .. 1.4 (i = 10 .. 14): (10+11+12+13+14) * 0.1 = 6.0
    # switch 0.0, window 0.25: samples 0.0, 0.1, 0.2: (0+1+2) * 0.1 = 0.3
    got = switch_areas(t, j, 0.1, np.array([1.0]), 0.5)
    assert got.tolist() == pytest.approx([6.0], rel=1e-12)
    assert switch_areas(t, j, 0.1, np.array([0.0]), 0.25).tolist() == pytest.approx([0.3])


def test_switch_lag_until_every_robot_applies_a_new_command():
    t = np.arange(10) * 0.001  # physics steps of 1 ms
    age = np.zeros((10, 2))  # robot 0 leads (age 0)
    # robot 1 applies a command generated at -0.5 before 6 ms, then one generated at 2 ms
    age[:, 1] = np.where(t < 0.006, t + 0.5, t - 0.002)
    # window 6 ms. Switch at 1 ms: the first step with min_i (t - age_i) >= 0.001 is 6 ms
    # (6 - 4 = 2 ms) -> lag 5 ms; switch at 4 ms: no command generated at or after it in
    # [4, 10) ms -> the window, 6 ms
    got = switch_lags_s(t, age, np.array([0.001, 0.004]), 0.006)
    assert got.tolist() == pytest.approx([0.005, 0.006], abs=1e-12)


def test_switch_times_inside_the_evaluation_window():
    cfg = RunConfig().with_overrides({"mission.n_segments": 4, "mission.segment_s": 1.0})
    # segment starts after the first: 1, 2, 3 s; 3 + 1 s window ends at the mission's end
    assert switch_times_s(cfg).tolist() == [1.0, 2.0, 3.0]
    short = cfg.with_overrides({"metrics.window_end_s": 3.5})
    assert switch_times_s(short).tolist() == [1.0, 2.0]  # 3 + 1 > 3.5


def test_control_metrics_carry_the_mean_switch_area():
    cfg = RunConfig().with_overrides({"mission.n_segments": 2, "mission.segment_s": 1.0,
                                      "metrics.switch_window_s": 0.5})  # fmt: skip
    t = np.arange(200) * 0.01  # the 10 ms trace over 2 s
    force = np.zeros((200, 2, 2))
    # a spike at the switch: robot 0 at (+3, 0) N, robot 1 at (-3, 0) N for the samples at
    # 1.00 and 1.01 s: J_imb = 3^2 + 3^2 = 18 N^2 each, so the area is 2 * 18 * 0.01 = 0.36
    force[100:102, 0, 0], force[100:102, 1, 0] = 3.0, -3.0
    zero = np.zeros((200, 2, 2))
    out = control_metrics(t, force, zero, zero, cfg)
    assert out["J_imb_switch_area"] == pytest.approx(0.36, rel=1e-12)
