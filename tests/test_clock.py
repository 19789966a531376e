"""TDMA with per-robot clock offsets (``mac.params.clock_sigma_s``, ``clock_drift_ppm_sigma``):
off by default and then exactly today's TDMA; by hand on a tiny frame; the offsets of stream
``mac.clock``; compiled against the plain reference loop; bad values on the command line."""

import dataclasses
from typing import NamedTuple

import numpy as np
import pytest
from numba import njit

import carrynet
from carrynet.cli import main
from carrynet.config import RunConfig
from carrynet.net.channel import QUEUE_MODELS, queue_delay_s_nb
from carrynet.net.episode import prepare
from carrynet.net.mac.base import MacBase
from carrynet.net.mac.tdma import NS_PER_S, next_slot_ns_nb
from carrynet.net.network import run_compiled, simulate_network
from carrynet.net.packets import DELIVERED, ChannelDraws
from carrynet.net.reference import run_reference
from carrynet.profiles import Phase
from carrynet.rng import stream
from carrynet.scenarios import scenario_config

FIELDS = ("gen_time_s", "sender", "tx_time_s", "delay_s", "status", "ts_time_s", "ts_s",
          "dhat_time_s", "dhat_s")  # fmt: skip
MS = 1_000_000


class _LegacyConsts(NamedTuple):
    queue_model: int


@njit
def _legacy_transmit(ctx, c, draws):
    """TDMA's transmit as it was before the clock option (commit 7c4c573)."""
    tx_ns = next_slot_ns_nb(ctx.t_ns, ctx.sender, ctx.slot_ns, ctx.frame_ns)
    access_s = (tx_ns - ctx.t_ns) * 1e-9
    post_s = queue_delay_s_nb(ctx.frame_s, ctx.period_s, c.queue_model)
    return tx_ns * 1e-9, access_s, post_s, DELIVERED


class _LegacyTdma(MacBase):
    compiled = _legacy_transmit

    def constants(self, params, cfg):
        return _LegacyConsts(QUEUE_MODELS[cfg.channel.queue_model])


carrynet.net.mac.register_mac("test_legacy_tdma", _LegacyTdma())


def _same(a, b):
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


@pytest.mark.parametrize("name", ["S0", "S1", "S2"])
def test_zero_clock_error_is_exactly_todays_tdma(name):
    zero = {"mac.params.clock_sigma_s": 0.0, "mac.params.clock_drift_ppm_sigma": 0.0}
    for seed in (0, 3):
        legacy = simulate_network(
            scenario_config(name, seed=seed, overrides={"mac.name": "test_legacy_tdma"})
        )
        _same(simulate_network(scenario_config(name, seed=seed)), legacy)
        cfg = scenario_config(name, seed=seed, overrides=zero)
        _same(simulate_network(cfg), legacy)
        assert prepare(cfg).mac.draws.shape[1] == 0  # stream mac.clock is not even drawn


def _tiny(o_ns, d):
    """N=2 (slot 4 ms, guard 1 ms, frame 9 ms), robot 1 leads, packets at 0, 30, 60, 90 ms,
    no channel loss, D_base = 0.01 E + 0.01 with E = 1; robot 1's clock (o_ns, d) by hand."""
    ov = {"mission.n_segments": 1, "mission.segment_s": 0.1, "sampling.t_fixed_s": 0.03,
          "channel.d_max_s": 0.1, "channel.p_loss": 0.0, "leadership.static_leader": 1,
          "mac.params.clock_sigma_s": 1e-4}  # fmt: skip
    cfg = RunConfig(n_robots=2).with_overrides(ov).with_phases([Phase(0.0, 0.01, 0.01, 0.01, 0.0)])
    ep = prepare(cfg)
    row = np.array([0.0, o_ns, 0.0, d])  # [o_0, o_1, d_0, d_1]
    ep = dataclasses.replace(
        ep,
        capacity=6,
        draws=ChannelDraws(np.ones(6), np.zeros(6), np.full(6, 0.5)),
        mac=dataclasses.replace(ep.mac, draws=np.tile(row, (6, 1))),
    )
    return run_compiled(ep), run_reference(ep)


def test_offset_by_hand():
    dq = 0.3 * 0.009 / 0.7  # rho = 9/30
    # o = +0.4 ms < T_g/2 = 0.5 ms: each nominal slot (4, 31, 67, 94 ms) starts 0.4 ms late
    for log in _tiny(0.4 * MS, 0.0):
        np.testing.assert_allclose(log.tx_time_s, [0.0044, 0.0314, 0.0674, 0.0944], rtol=1e-12)
        np.testing.assert_allclose(log.delay_s, log.tx_time_s - log.gen_time_s + 0.02 + dq)
        assert log.status.tolist() == [0, 0, 0, 0]
    # o = -0.6 ms: 0.6 > 0.5 ms eats the guard, every packet is erased; it still left early
    for log in _tiny(-0.6 * MS, 0.0):
        np.testing.assert_allclose(log.tx_time_s, [0.0034, 0.0304, 0.0664, 0.0934], rtol=1e-12)
        assert log.status.tolist() == [1, 1, 1, 1]
    # o = -1.5 ms: the 31 ms slot would start at 29.5 ms, before the 30 ms packet exists, so
    # it takes the next one (40 ms -> 38.5 ms); the 0 ms packet: slot 4 ms -> 2.5 ms
    for log in _tiny(-1.5 * MS, 0.0):
        np.testing.assert_allclose(log.tx_time_s[:2], [0.0025, 0.0385], rtol=1e-12)
        assert log.status.tolist() == [1, 1, 1, 1]


def test_drift_by_hand():
    # d = 1e-2 (10^4 ppm, by hand), o = 0: slot s starts at 1.01 s; the packet at t takes the
    # first s >= t / 1.01: 0 -> 4 ms (4.04), 30 -> 31 (31.31), 60 -> 67 (67.67),
    # 90 -> 94 (94.94); |0.01 s| > 0.5 ms from the 67 ms slot on: erased
    for log in _tiny(0.0, 1e-2):
        np.testing.assert_allclose(log.tx_time_s, [0.00404, 0.03131, 0.06767, 0.09494],
                                   rtol=1e-12)  # fmt: skip
        assert log.status.tolist() == [0, 0, 1, 1]


def test_offsets_come_from_stream_mac_clock_and_shift_the_schedule():
    sigma = 0.001  # = T_g: P(|o| > T_g / 2) = 0.62
    for seed in range(6):
        base = scenario_config("S0", seed=seed, overrides={"channel.p_loss": 0.0})
        cfg = base.with_overrides({"mac.params.clock_sigma_s": sigma})
        o_s = stream(seed, "mac.clock").standard_normal((2, 4))[0] * sigma
        assert prepare(cfg).mac.draws[7].tolist() == (o_s * NS_PER_S).tolist() + [0.0] * 4
        log, ref = simulate_network(cfg), simulate_network(base)
        # robot 0 leads: its slots move by o_0; a packet takes another frame's slot where the
        # moved slot starts after it (o_0 > 0) or before it (o_0 < 0) unlike the nominal one
        shift, o = log.tx_time_s - ref.tx_time_s, o_s[0]
        other_frame = o - np.sign(o) * cfg.frame_s
        assert np.all(np.isclose(shift, o, atol=1e-9) | np.isclose(shift, other_frame, atol=1e-9))
        assert np.all(log.tx_time_s >= log.gen_time_s)
        np.testing.assert_allclose(log.delay_s - ref.delay_s, shift, atol=1e-9)
        # no channel loss in the first 60 s: lost to the clock iff |o_0| > T_g / 2
        first = log.gen_time_s < 60
        assert np.all((log.status[first] == 1) == (abs(o_s[0]) > cfg.frame.guard_s / 2))


@pytest.mark.parametrize("name", ["S0", "S2"])
def test_compiled_equals_reference_with_clock_error(name):
    ov = {"mac.params.clock_sigma_s": 4e-4, "mac.params.clock_drift_ppm_sigma": 5.0}
    for seed in (1, 2):
        cfg = scenario_config(name, seed=seed, overrides=ov)
        assert prepare(cfg).compiled
        _same(simulate_network(cfg), simulate_network(cfg, force_reference=True))


def test_bad_clock_values_are_one_line_errors(capsys):
    for bad in ("mac.params.clock_sigma_s=-0.001", "mac.params.clock_drift_ppm_sigma=-1"):
        assert main(["run", "S0", "--comm-only", "--set", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "is out of range (MAC 'tdma')" in err
