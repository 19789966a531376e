"""Hand-derived values of the sampling policies (``net/sampling.py``) at their edges: the tests
that kill the mutants ``tests/test_sampling.py`` lets survive (``python -m tests.mutation
--module src/carrynet/net/sampling.py``). Every expected value has its arithmetic in a comment;
the FF+PI numbers are chosen as binary fractions (0.5, 0.25, 0.0625, ...), so that each update
is exact in float64 and a boundary (``|e| = deadband``, a clamped integral) is hit exactly."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from numba import njit

from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.net.sampling import (
    DelayAwareFFPI,
    FfpiConsts,
    FixedPeriod,
    SamplingBase,
    align_period_s,
    ewma,
    feedforward_period_s,
    ffpi_tick,
    ffpi_update,
    register_sampling,
)
from carrynet.parts import registry


def test_ewma_first_sample_initialises_then_weights():
    # no estimate yet (nan): the first delay is the estimate
    assert ewma(math.nan, 0.05, 0.7) == 0.05
    # 0.5 x 0.25 + 0.5 x 0.75 = 0.5; 0.75 x 1.0 + 0.25 x 0.5 = 0.875
    assert ewma(0.25, 0.75, 0.5) == 0.5
    assert ewma(1.0, 0.5, 0.75) == 0.875
    assert ewma(0.25, 0.75, 0.0) == 0.75 and ewma(0.25, 0.75, 1.0) == 0.25


def test_feedforward_without_a_queue_term_keeps_the_paper_law():
    # queue model "none" (2): the controller inverts the paper's law, rho* = W / (T_f + W):
    # W = 0.048, rho* = 0.048 / 0.065, T_ff = 0.017 x 0.065 / 0.048 = 0.0230208 (as code 0)
    paper = feedforward_period_s(0.017, 0.06, 0.012, 1e-3, 0)
    assert feedforward_period_s(0.017, 0.06, 0.012, 1e-3, 2) == paper
    assert paper == pytest.approx(0.017 * 0.065 / 0.048, rel=1e-12)


def test_alignment_never_below_one_slot():
    # 1 ms with 4 ms slots: ceil(0.25) = 1 slot = 4 ms
    assert align_period_s(0.001, 0.004, 0.001, 0.12) == pytest.approx(0.004)
    # T_max = 3 ms holds no slot: k = 1 -> 4 ms > T_max -> k = 0 -> at least 1: 4 ms
    assert align_period_s(0.001, 0.004, 0.001, 0.003) == pytest.approx(0.004)
    # 0.25 s with 0.125 s slots: exactly 2 slots (the 1e-9 tolerance keeps 2.0 from becoming 3)
    assert align_period_s(0.25, 0.125, 0.125, 1.0) == 0.25


#: t_ff 0.5, dt_u 0.25, L* 0.5, deadband 0.25, K_p 1, K_i 0.5, gamma 0.5, beta_up 0.25,
#: beta_down 0.75, T in [0.125, 2], slot 0.0625. gain = (1 - gamma) K_i = 0.25; the
#: anti-windup bounds of I: lo = (0.125 - 0.5) / 0.25 = -1.5, hi = (2 - 0.5) / 0.25 = 6.
EXACT = FfpiConsts(0.5, 0.25, 0.5, 0.25, 1.0, 0.5, 0.5, 0.25, 0.75, 0.125, 2.0, 0.0625)


def test_ffpi_error_at_the_deadband_edge_is_not_zeroed():
    # D_hat = 0.75: e = 0.25 = deadband, not inside it (|e| < deadband zeroes): e = 0.25
    # I = 0 + 0.25 x 0.25 = 0.0625; T_c = 0.5 + 0.5 (1 x 0.25 + 0.5 x 0.0625) = 0.640625
    # T_c > T_prev = 0.5: beta_up: 0.25 x 0.5 + 0.75 x 0.640625 = 0.60546875
    assert ffpi_update(0.5, 0.0, 0.75, EXACT) == (0.60546875, 0.0625)
    # just inside (e = 0.1875 < 0.25): e = 0, I stays 0, T_c = T_ff = 0.5 = T_prev -> 0.5
    assert ffpi_update(0.5, 0.0, 0.6875, EXACT) == (0.5, 0.0)


def test_ffpi_integral_clamped_at_both_bounds():
    # D_hat = 2.5: e = 2; I = 5.75 + 2 x 0.25 = 6.25 -> clamped to hi = 6
    # T_c = 0.5 + 0.5 (1 x 2 + 0.5 x 6) = 3; > 0.5: beta_up: 0.125 + 0.75 x 3 = 2.375
    assert ffpi_update(0.5, 5.75, 2.5, EXACT) == (2.375, 6.0)
    # D_hat = 0: e = -0.5; I = -1.5 - 0.5 x 0.25 = -1.625 -> clamped to lo = -1.5
    # T_c = 0.5 + 0.5 (-0.5 + 0.5 x -1.5) = -0.125; < 0.5: beta_down: 0.375 - 0.03125
    assert ffpi_update(0.5, -1.5, 0.0, EXACT) == (0.34375, -1.5)
    # gamma = 0.75: gain = 0.25 x 0.5 = 0.125, hi = 1.5 / 0.125 = 12: I = 6.25 is not clamped
    # T_c = 0.5 + 0.25 (2 + 0.5 x 6.25) = 1.78125; beta_up: 0.125 + 0.75 x 1.78125
    c = EXACT._replace(gamma=0.75)
    assert ffpi_update(0.5, 5.75, 2.5, c) == (1.4609375, 6.25)


def test_ffpi_without_integral_gain_is_not_clamped():
    # K_i = 0: gain 0, no anti-windup bounds (no division by 0): I = 100 + 2 x 0.25 = 100.5
    # T_c = 0.5 + 0.5 (1 x 2 + 0) = 1.5; beta_up: 0.125 + 0.75 x 1.5 = 1.25
    assert ffpi_update(0.5, 100.0, 2.5, EXACT._replace(ki=0.0)) == (1.25, 100.5)
    # gamma = 1 (feed-forward only): gain 0 as well; T_c = T_ff = 0.5 = T_prev
    assert ffpi_update(0.5, 100.0, 2.5, EXACT._replace(gamma=1.0)) == (0.5, 100.5)


def test_ffpi_tick_applies_the_rounded_period_and_keeps_it():
    # the first update of the deadband test: filter 0.60546875 = 9.6875 slots of 0.0625 ->
    # 10 slots = 0.625, stored as state[2] and returned
    state = np.array([0.5, 0.0, 0.5])
    assert ffpi_tick.py_func(0.0, 0.75, state, EXACT) == 0.625
    assert state.tolist() == [0.60546875, 0.0625, 0.625]
    # no delay sample yet (nan): the applied period state[2] unchanged, no update
    assert ffpi_tick.py_func(1.0, math.nan, state, EXACT) == 0.625
    assert state.tolist() == [0.60546875, 0.0625, 0.625]


def test_fixed_tick_keeps_the_period_in_its_state():
    # S0 / Baseline: the period is state[0], whatever the time and the delay estimate
    assert FixedPeriod().tick(5.0, 0.3, np.array([0.06]), ()) == 0.06
    assert FixedPeriod().tick(0.0, math.nan, np.array([0.1, 0.5]), ()) == 0.1


FFPI = RunConfig().with_overrides({"sampling.policy": "delay_aware"})


def test_policy_periods_and_state_at_the_defaults():
    cfg, p = FFPI, FFPI.sampling.params
    ffpi, fixed, base = DelayAwareFFPI(), FixedPeriod(), SamplingBase()
    # T_fixed = 0.06; FF+PI's shortest: T_min = 0.022 rounded up to 6 x 4 ms = 0.024
    assert ffpi.min_period_s(p, cfg) == pytest.approx(0.024)
    assert fixed.min_period_s(p, cfg) == 0.06
    assert base.min_period_s(p, cfg) == 0.022  # min(T_fixed, T_min), not slot-rounded
    short = cfg.with_overrides({"sampling.t_fixed_s": 0.022})  # T_fixed below 0.024
    assert ffpi.min_period_s(p, short) == 0.022
    assert base.min_period_s(p, short) == 0.022
    assert base.initial_period_s(p, cfg) == 0.06
    assert base.initial_state(p, cfg).tolist() == [0.06]
    assert ffpi.initial_state(p, cfg).tolist() == [0.06, 0.0, 0.06]
    assert base.tick_s(p, cfg) is None and fixed.tick_s(p, cfg) is None
    assert ffpi.tick_s(p, cfg) == pytest.approx(6 * 0.017)  # K T_f, T_f = 4 x 4 + 1 ms
    assert base.send_now(1.0, 0.5, np.zeros(1), ()) is False


def test_ffpi_constants_follow_the_queue_model():
    p = FFPI.sampling.params
    c = DelayAwareFFPI().constants(p, FFPI)
    # paper law: T_ff = 0.0230208 (test_sampling.py); dt_u = 6 x 0.017 = 0.102
    assert c == FfpiConsts(
        feedforward_period_s(0.017, 0.06, 0.012, 0.001, 0), pytest.approx(0.102), 0.06, 0.005,
        1.2, 0.18, 0.25, 0.30, 0.85, 0.022, 0.12, 0.004,
    )  # fmt: skip
    md1 = FFPI.with_overrides({"channel.queue_model": "md1"})
    # M/D/1: rho* = 2 x 0.048 / (0.017 + 0.096), T_ff = 0.017 x 0.113 / 0.096 = 0.0200104
    assert DelayAwareFFPI().constants(p, md1).t_ff_s == pytest.approx(0.017 * 0.113 / 0.096)


def _ffpi(**sampling):
    return RunConfig().with_overrides(
        {"sampling.policy": "delay_aware", **{f"sampling.{k}": v for k, v in sampling.items()}}
    )


def test_ffpi_bounds_that_hold_a_slot_are_accepted():
    # [0.048, 0.048]: 0.048 / 0.004 = 12 slots exactly, inside (the tolerances keep 12.0 at 12)
    assert _ffpi(t_min_s=0.048, t_max_s=0.048, t_fixed_s=0.048).sampling.t_min_s == 0.048
    # [0.002, 0.004]: one slot, 0.004 = T_max
    assert _ffpi(t_min_s=0.002, t_max_s=0.004, t_fixed_s=0.004).sampling.t_max_s == 0.004
    # the first period T_fixed may sit on either bound
    assert _ffpi(t_fixed_s=0.022).sampling.t_fixed_s == 0.022
    assert _ffpi(t_fixed_s=0.12).sampling.t_fixed_s == 0.12


def test_ffpi_bounds_without_a_slot_are_refused_in_one_line():
    # [0.05, 0.05]: k = ceil(12.5) = 13 slots = 0.052 > 0.05; the neighbours 0.052 and 0.048
    msg = ("sampling.t_min_s=0.05 .. sampling.t_max_s=0.05 holds no multiple of "
           "frame.slot_s=0.004 (sampling policy 'delay_aware' applies whole slots): widen the "
           "bounds to include one, e.g. 0.052 or 0.048")  # fmt: skip
    with pytest.raises(ConfigError) as e:
        _ffpi(t_min_s=0.05, t_max_s=0.05, t_fixed_s=0.05)
    assert str(e.value) == msg
    # [0.002, 0.003]: k = 1 slot = 0.004 > 0.003; 0 slots is no period (t_min_s > 0), so
    # only "e.g. 0.004"
    with pytest.raises(ConfigError, match=r"e\.g\. 0\.004$"):
        _ffpi(t_min_s=0.002, t_max_s=0.003, t_fixed_s=0.003)
    with pytest.raises(ConfigError) as e:
        _ffpi(t_fixed_s=0.13)
    assert str(e.value) == ("sampling.t_fixed_s=0.13, the first period of sampling policy "
                            "'delay_aware', is outside sampling.t_min_s=0.022 .. "
                            "sampling.t_max_s=0.12")  # fmt: skip


@njit(cache=True)
def _ramp_tick(t_s, dhat_s, state, c):
    """A period that reads the time: ``state[0] + t_s``."""
    return state[0] + t_s


class _Ramp(SamplingBase):
    compiled = _ramp_tick


class _NoTick(SamplingBase):
    pass


def test_base_tick_runs_the_python_form_of_compiled():
    # 0.06 + 1.5 = 1.56: the time reaches the compiled function
    assert _Ramp().tick(1.5, math.nan, np.array([0.06]), ()) == pytest.approx(1.56)
    with pytest.raises(NotImplementedError, match="^_NoTick must implement tick$"):
        _NoTick().tick(0.0, 0.0, np.zeros(1), ())


class _Start(SamplingBase):
    """A policy whose first period comes from its parameters."""

    def initial_period_s(self, params, cfg):
        return params.start_s


class _EveryKp(DelayAwareFFPI):
    """An FF+PI whose update interval comes from its parameters: K_p x 0.1 s."""

    def tick_s(self, params, cfg):
        return params.kp * 0.1


def test_state_and_constants_ask_the_policy_with_its_parameters():
    p = FFPI.sampling.params
    # the base state is [initial_period_s(params)]: 0.25 from these parameters
    assert _Start().initial_state(SimpleNamespace(start_s=0.25), FFPI).tolist() == [0.25]
    # dt_u is the tick interval of these parameters: K_p 1.2 x 0.1 = 0.12 s
    assert _EveryKp().constants(p, FFPI).dt_u_s == pytest.approx(0.12)


def test_register_sampling_names_and_replaces(monkeypatch):
    reg = registry("sampling")
    part = register_sampling("test_kills_ramp", _Ramp())
    assert (part.kind, part.name, part.replaced) == ("sampling", "test_kills_ramp", None)
    assert reg.get("test_kills_ramp") is part and isinstance(part.impl, _Ramp)
    with pytest.raises(ConfigError, match="already registered"):
        register_sampling("fixed", _Ramp())
    monkeypatch.setitem(reg._parts, "fixed", reg.get("fixed"))  # restored after the test
    assert register_sampling("fixed", _Ramp(), replace=True).replaced == "built-in"
