"""The delay-aware FF+PI controller ([A8]): hand values and its step response."""

import numpy as np
import pytest

from carrynet.config import RunConfig
from carrynet.sampling import DelayAwareFFPI, align_period_s, feedforward_period_s, make_policy


def test_feedforward_for_the_defaults():
    # W_q* = max(eps, 0.06 - 0.012) = 0.048; paper law: rho* = 0.048 / (0.017 + 0.048)
    # = 0.738462; T_ff = 0.017 / 0.738462 = 0.0230208 s
    assert feedforward_period_s(0.017, 0.06, 0.012, 1e-3, 0) == pytest.approx(0.02302083, 1e-6)
    # textbook: rho* = 2 * 0.048 / (0.017 + 0.096) = 0.849558; T_ff = 0.0200104 s
    assert feedforward_period_s(0.017, 0.06, 0.012, 1e-3, 1) == pytest.approx(0.02001042, 1e-6)
    # W_q* floored at eps when B_floor exceeds the budget: rho* = 0.001/0.018, T_ff = 0.306
    assert feedforward_period_s(0.017, 0.06, 0.07, 1e-3, 0) == pytest.approx(0.306)


def test_slot_alignment_inside_bounds():
    # 0.022 is not a whole number of 4 ms slots: rounds up to 0.024
    assert align_period_s(0.010, 0.004, 0.022, 0.12) == pytest.approx(0.024)
    assert align_period_s(0.0301, 0.004, 0.022, 0.12) == pytest.approx(0.032)
    assert align_period_s(0.032, 0.004, 0.022, 0.12) == pytest.approx(0.032)
    assert align_period_s(5.0, 0.004, 0.022, 0.12) == pytest.approx(0.12)
    # a T_max that is not a slot multiple: the largest multiple inside, 0.116
    assert align_period_s(5.0, 0.004, 0.022, 0.118) == pytest.approx(0.116)


def _drive(ctrl, delays_s, t_end_s, dt_s=0.01):
    """Feed one delay sample every dt; return tick times and periods."""
    times, periods = [], []
    next_tick = ctrl.tick_s
    t = 0.0
    while t < t_end_s:
        ctrl.on_delay(t, delays_s(t))
        t += dt_s
        while next_tick <= t:
            times.append(next_tick)
            periods.append(ctrl.on_tick(next_tick))
            next_tick += ctrl.tick_s
    return np.array(times), np.array(periods)


def test_step_response_rises_fast_falls_slow_slot_aligned_bounded():
    cfg = RunConfig().with_overrides({"sampling.policy": "delay_aware"})
    ctrl = make_policy(cfg)
    assert isinstance(ctrl, DelayAwareFFPI)
    assert ctrl.tick_s == pytest.approx(6 * 0.017)  # K T_f = 0.102 s

    def delay(t):  # 30 ms, a congestion step to 150 ms at 10 s, back to 30 ms at 20 s
        return 0.15 if 10.0 <= t < 20.0 else 0.03

    t, ts = _drive(ctrl, delay, 40.0)
    slots = ts / 0.004
    assert np.allclose(slots, np.round(slots), atol=1e-9)  # whole slots
    assert ts.min() >= 0.022 and ts.max() <= 0.12  # bounds
    # before the step the delay is below target: the controller runs fast (T_s near T_min)
    assert ts[(t > 8) & (t < 10)].max() <= 0.028
    # rise: within 0.5 s of the step T_s is above 0.1 s (beta_up = 0.3: 70 % of the jump per
    # update) and within 1.5 s at T_max (the integral term completes it)
    up = t[(t >= 10.0) & (ts >= 0.1)]
    assert up.size and up[0] - 10.0 < 0.5
    assert t[(t >= 10.0) & (ts >= 0.12 - 1e-12)][0] - 10.0 < 1.5
    # fall: back below 0.1 s only slowly (beta_down = 0.85, and the integral unwinds)
    down = t[(t >= 20.0) & (ts < 0.1)]
    assert down.size and down[0] - 20.0 > 2 * (up[0] - 10.0)
    assert ts[-1] <= 0.028  # and it does come back


def test_no_update_before_first_delay():
    ctrl = make_policy(RunConfig().with_overrides({"sampling.policy": "delay_aware"}))
    assert ctrl.on_tick(0.102) == 0.060  # starts at T_fixed until D_hat exists
