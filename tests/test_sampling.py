"""The delay-aware FF+PI controller ([A8]): hand values and its step response."""

import numpy as np
import pytest

from carrynet.config import RunConfig
from carrynet.net.sampling import (
    DelayAwareFFPI,
    FfpiConsts,
    align_period_s,
    ewma,
    feedforward_period_s,
    ffpi_tick,
    ffpi_update,
)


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


class _Ctrl:
    """The registered FF+PI policy driven by hand: the network's D_hat (EWMA, alpha_L) fed one
    delay sample at a time, ``tick`` every ``tick_s``."""

    def __init__(self, cfg):
        self.cfg, self.policy, self.params = cfg, cfg.sampling.part.impl, cfg.sampling.params
        self.tick_s = self.policy.tick_s(self.params, cfg)
        self.consts = self.policy.constants(self.params, cfg)
        self.state = self.policy.initial_state(self.params, cfg)
        self.dhat = float("nan")

    def on_delay(self, t_s, delay_s):
        self.dhat = ewma(self.dhat, delay_s, self.cfg.sampling.alpha_l)

    def on_tick(self, t_s):
        return self.policy.tick(t_s, self.dhat, self.state, self.consts)


def make_policy(cfg):
    return _Ctrl(cfg)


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
    assert isinstance(ctrl.policy, DelayAwareFFPI)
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


def test_one_update_by_hand():
    # T_ff = 0.0230208 (defaults), dt_u = 0.102, L* = 0.06, deadband 0.005, K_p 1.2, K_i 0.18,
    # gamma 0.25; D_hat = 0.10: e = 0.04; I = 0.04 * 0.102 = 0.00408 (inside the anti-windup
    # bounds (0.022 - T_ff)/(0.75*0.18) < 0 < I < (0.12 - T_ff)/0.135 = 0.718);
    # T_c = T_ff + 0.75 (1.2 * 0.04 + 0.18 * 0.00408) = 0.0230208 + 0.75 * 0.0487344 = 0.0595716
    # T_c > T_prev = 0.06? no (0.0595716 < 0.06): beta_down 0.85:
    # T = 0.85 * 0.06 + 0.15 * 0.0595716 = 0.0599357
    t_ff = feedforward_period_s(0.017, 0.06, 0.012, 1e-3, 0)
    c = FfpiConsts(t_ff, 0.102, 0.06, 0.005, 1.2, 0.18, 0.25, 0.30, 0.85, 0.022, 0.12, 0.004)
    filt, integ = ffpi_update(0.06, 0.0, 0.10, c)
    assert integ == pytest.approx(0.00408, rel=1e-12)
    assert filt == pytest.approx(0.85 * 0.06 + 0.15 * (t_ff + 0.75 * (0.048 + 0.18 * 0.00408)))
    assert filt == pytest.approx(0.0599357, abs=1e-7)
    # the tick applies it, rounded up to whole 4 ms slots: 0.0599357 -> 15 slots = 0.060
    state = np.array([0.06, 0.0, 0.06])
    assert ffpi_tick.py_func(1.0, 0.10, state, c) == pytest.approx(0.060)
    assert state[0] == filt and state[1] == integ
    # inside the deadband (|e| = 0.004 < 0.005) nothing is integrated
    assert ffpi_update(0.06, 0.0, 0.064, c)[1] == 0.0
