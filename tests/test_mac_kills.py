"""Hand-derived event logs of the MACs (``net/mac/*``): a TDMA slot schedule, a CSMA backoff
log and a negotiated handover, packet by packet through each MAC's ``transmit``, plus the
defaults of :class:`~carrynet.net.mac.base.MacBase`: the tests that kill the mutants the other
MAC tests let survive (``python -m tests.mutation --module 'src/carrynet/net/mac/*.py'``).
Every expected value has its arithmetic in a comment. N = 4 robots, 4 ms slots, 1 ms guard:
``T_f = 17 ms``; robot ``i``'s slot ``k`` starts at ``17 k + 4 i`` ms."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.net.mac import MacBase, negotiated, register_mac
from carrynet.net.mac.base import packet_airtime_s
from carrynet.net.mac.csma import Csma, CsmaConsts, access, csma_transmit
from carrynet.net.mac.negotiated import (
    NegotiatedConsts,
    NegotiatedParams,
    NegotiatedTdma,
    failed_announcements,
    handovers,
    negotiated_transmit,
)
from carrynet.net.mac.tdma import (
    NS_PER_S,
    Tdma,
    TdmaConsts,
    TdmaParams,
    clock_draws,
    clock_slot,
    has_clock,
    slot_send,
    slot_start_ns,
    tdma_consts,
    tdma_transmit,
    to_ns,
)
from carrynet.net.packets import DELIVERED, DROPPED, ERASED, PacketLog, TxContext
from carrynet.parts import registry
from carrynet.rng import stream

MS = 1_000_000  # ns
SLOT, FRAME = 4 * MS, 17 * MS


def ctx(t_ns: int, sender: int, period_s: float = 0.060) -> TxContext:
    return TxContext(t_ns, sender, 0, period_s, 4, SLOT, FRAME, 0.017)


def py(fn):
    return getattr(fn, "py_func", fn)


# ---- TDMA ----------------------------------------------------------------------------------
#: D_q at T_s = 60 ms: rho = 17 / 60; paper rho T_f / (1 - rho) = 0.00672093; M/D/1 half
DQ_PAPER = (17 / 60) * 0.017 / (1 - 17 / 60)


@pytest.mark.parametrize("fn", [tdma_transmit, py(tdma_transmit)])
def test_tdma_slot_schedule_event_log(fn):
    c = TdmaConsts(queue_model=0, clock=0, guard_ns=MS)
    # (t ms, sender) -> slot start ms: at 0 robot 0's slot starts at once; 1 ns later the next
    # is frame 1 (17); robot 2 at 5 -> 8; robot 1 at 10: k = ceil(6/17) = 1 -> 21; robot 3 at
    # 12 -> 12 ("at or after"); robot 0 at 60: k = ceil(60/17) = 4 -> 68
    log = [(0, 0, 0), (1, 0, 17 * MS), (5 * MS, 2, 8 * MS), (10 * MS, 1, 21 * MS),
           (12 * MS, 3, 12 * MS), (60 * MS, 0, 68 * MS)]  # fmt: skip
    for t, sender, tx in log:
        tx_s, access_s, post_s, status = fn(ctx(t, sender), c, np.zeros(0))
        assert tx_s == tx * 1e-9 and access_s == (tx - t) * 1e-9
        assert post_s == pytest.approx(DQ_PAPER, rel=1e-12) and status == DELIVERED
    # the queueing term follows the model: M/D/1 half of the paper's, "none" 0
    assert fn(ctx(0, 0), c._replace(queue_model=1), np.zeros(0))[2] == pytest.approx(DQ_PAPER / 2)
    assert fn(ctx(0, 0), c._replace(queue_model=2), np.zeros(0))[2] == 0.0


def test_tdma_slot_send_with_clock_offsets():
    # row = [o_0..o_3 (ns), d_0..d_3]; robot 1: o = +0.3 ms: nominal slot 4 ms starts at 4.3
    row = np.array([0.0, 0.3 * MS, -0.3 * MS, 0.6 * MS, 0.0, 0.0, 0.0, 0.0])
    tx_s, acc, status = slot_send(4 * MS, 4 * MS, 1, 4, SLOT, FRAME, 1, MS, row, 0)
    assert (tx_s, acc, status) == (pytest.approx(0.0043), pytest.approx(0.0003), DELIVERED)
    # robot 2: o = -0.3 ms: slot 8 ms starts at 7.7; a packet at 7.8 ms misses it and takes
    # frame 1's: 25 - 0.3 = 24.7 ms (access 16.9 ms); |o| = 0.3 < T_g / 2 = 0.5: delivered
    tx_s, acc, status = slot_send(7_800_000, 7_800_000, 2, 4, SLOT, FRAME, 1, MS, row, 0)
    assert (tx_s, acc, status) == (pytest.approx(0.0247), pytest.approx(0.0169), DELIVERED)
    # robot 3: o = 0.6 ms > 0.5 ms: its slot 12 ms starts at 12.6 and is erased
    tx_s, acc, status = slot_send(12 * MS, 12 * MS, 3, 4, SLOT, FRAME, 1, MS, row, 0)
    assert (tx_s, acc, status) == (pytest.approx(0.0126), pytest.approx(0.0006), ERASED)
    # clock 0: the row is ignored, the exact grid: 12 ms, no access
    assert slot_send(12 * MS, 12 * MS, 3, 4, SLOT, FRAME, 0, MS, row, 0) == (0.012, 0.0, DELIVERED)
    # t_from later than t (a deferred packet): robot 3 from 13 ms -> frame 1: 29 ms, access
    # counted from the generation time 12 ms: 17 ms
    assert slot_send(12 * MS, 13 * MS, 3, 4, SLOT, FRAME, 0, MS, row, 0) == (
        pytest.approx(0.029), pytest.approx(0.017), DELIVERED)  # fmt: skip
    # the clock columns start at base: with base 2 robot 1 reads o = row[3] = 0.6 ms, d = 0
    tx_s, _, status = slot_send(4 * MS, 4 * MS, 1, 4, SLOT, FRAME, 1, MS, np.r_[0.0, 0.0, row], 2)
    assert tx_s == pytest.approx(0.0043) and status == DELIVERED


@pytest.mark.parametrize("fn", [clock_slot, py(clock_slot)])
def test_clock_slot_at_its_edges(fn):
    # o = +0.3 ms, d = 0 (robot 1): a packet at 4.3 ms exactly, the actual start of its slot,
    # leaves in it ("at or after"): 4.3 ms
    row = np.array([0.0, 0.3 * MS, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert fn(4_300_000, 1, 4, SLOT, FRAME, MS, row, 0) == (4_300_000.0, False)
    # |delta| = T_g / 2 = 0.5 ms exactly is still inside the guard (erased iff |delta| > T_g/2)
    row = np.array([0.0, 0.5 * MS, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert fn(4 * MS, 1, 4, SLOT, FRAME, MS, row, 0) == (4_500_000.0, False)
    row[1] = 0.5 * MS + 1.0  # 1 ns more: erased
    assert fn(4 * MS, 1, 4, SLOT, FRAME, MS, row, 0) == (4_500_001.0, True)
    # d = 0.01 (robot 0, its columns at base 2): slot 17 ms starts at 17 x 1.01 = 17.17 ms; a
    # packet at 17.1 ms takes it (17.1 / 1.01 = 16.93 <= 17); 2 x 0.17 ms < T_g: delivered
    row = np.array([7.0, 7.0, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0])
    tx, erased = fn(17_100_000, 0, 4, SLOT, FRAME, MS, row, 2)
    assert tx == pytest.approx(17_170_000.0) and not erased
    # rounding: o = 0.2637 ns, d = 6.985e-5, packet at t = 106546441458 ns; (t - o) / (1 + d)
    # rounds onto the slot s = 106539 ms (frame 6267 of robot 0), whose actual start
    # s + (o + d s) comes out below t: the packet never leaves before it exists and takes the
    # next frame's slot s + 17 ms, at (s + 17 ms) + o + d (s + 17 ms); |delta| = 7.4 ms: erased
    o, d, s = 0.26367977819734284, 6.98472647228869e-05, 106_539_000_000
    row = np.array([o, 0.0, 0.0, 0.0, d, 0.0, 0.0, 0.0])
    assert s + (o + d * s) < 106546441458
    nxt = s + FRAME
    assert fn(106546441458, 0, 4, SLOT, FRAME, MS, row, 0) == (nxt + (o + d * nxt), True)


def test_tdma_small_helpers():
    assert to_ns(0.017) == 17 * MS and to_ns(1.5e-9) == 2 and to_ns(0.4e-9) == 0
    # frame 2, slot 3: 2 x 17 + 3 x 4 = 46 ms
    assert slot_start_ns(2, 3, SLOT, FRAME) == 46 * MS
    assert not has_clock(TdmaParams())
    assert has_clock(TdmaParams(clock_sigma_s=1e-4)) and has_clock(
        TdmaParams(clock_drift_ppm_sigma=1.0)
    )


def test_tdma_clock_draws_scale_one_normal_draw():
    cfg = RunConfig().with_overrides({"seed": 5})
    assert clock_draws(TdmaParams(), cfg).shape == (0,)
    z = stream(5, "mac.clock").standard_normal((2, 4))
    got = clock_draws(TdmaParams(clock_sigma_s=2e-4, clock_drift_ppm_sigma=3.0), cfg)
    # offsets 2e-4 s x z_0 in ns, drifts 3 ppm x z_1 = 3e-6 z_1
    np.testing.assert_allclose(got, np.r_[z[0] * 2e-4 * NS_PER_S, z[1] * 3e-6], rtol=1e-15)
    tdma = Tdma()
    p = TdmaParams(clock_sigma_s=2e-4, clock_drift_ppm_sigma=3.0)
    rows = tdma.draws(p, cfg, 3)
    assert rows.shape == (3, 8) and (rows == got).all()
    assert tdma.draws(TdmaParams(), cfg, 3).shape == (3, 0)
    assert tdma.constants(p, cfg) == TdmaConsts(0, 1, MS)
    md1 = cfg.with_overrides({"channel.queue_model": "md1", "frame.guard_s": 0.002})
    assert tdma_consts(TdmaParams(), md1) == TdmaConsts(1, 0, 2 * MS)


def test_tdma_ns3_release_is_the_slot_start():
    c = TdmaConsts(0, 0, MS)
    # robot 1 at 10 ms -> 21 ms (as in the event log), handed to ns-3 as delivered
    assert Tdma().ns3_release(ctx(10 * MS, 1), c, np.zeros(0)) == (pytest.approx(0.021), DELIVERED)
    # with the clock error: robot 1 (o = +0.3 ms) at 4 ms -> 4.3 ms; robot 3 (o = 0.6 ms > T_g
    # / 2) at 12 ms -> 12.6 ms, erased (the offsets at column 0 of the row, drifts after N)
    row = np.array([0.0, 0.3 * MS, -0.3 * MS, 0.6 * MS, 0.0, 0.0, 0.0, 0.0])
    clock = TdmaConsts(0, 1, MS)
    assert Tdma().ns3_release(ctx(4 * MS, 1), clock, row) == (pytest.approx(0.0043), DELIVERED)
    assert Tdma().ns3_release(ctx(12 * MS, 3), clock, row) == (pytest.approx(0.0126), ERASED)


# ---- CSMA ----------------------------------------------------------------------------------
def test_csma_backoff_event_log():
    # p_busy 0.3, W0 = 2, n_bo = 2, tau = 2 ms; draws = [busy_u (3), backoff_u (3)]
    c = CsmaConsts(0.3, 2, 2, 0.002)
    fn = py(csma_transmit)
    rows = [
        # idle at stage 0: sent at once
        (10 * MS, [0.5, 0.0, 0.0, 0.0, 0.0, 0.0], 0.0),
        # busy_u = p_busy is not busy (busy iff u < p_busy): idle at stage 0
        (15 * MS, [0.3, 0.0, 0.0, 0.9, 0.9, 0.9], 0.0),
        # busy at 0 (floor(0.7 x 2) = 1 slot), idle at 1: 2 ms
        (20 * MS, [0.1, 0.5, 0.0, 0.7, 0.0, 0.0], 0.002),
        # busy, busy (floor(0.99 x 2) = 1, floor(0.5 x 4) = 2), idle: 3 slots = 6 ms
        (30 * MS, [0.1, 0.2, 0.9, 0.99, 0.5, 0.0], 0.006),
    ]
    for t, draws, acc in rows:
        tx_s, acc_s, post_s, status = fn(ctx(t, 0), c, np.array(draws))
        assert (acc_s, post_s, status) == (pytest.approx(acc), 0.0, DELIVERED)
        assert tx_s == pytest.approx(t * 1e-9 + acc, abs=1e-15)
    # busy at every stage 0..2: dropped, never transmitted
    tx_s, acc_s, post_s, status = fn(ctx(40 * MS, 0), c, np.array([0.1, 0.2, 0.1, 0.5, 0.5, 0.5]))
    assert math.isnan(tx_s) and math.isnan(acc_s) and (post_s, status) == (0.0, DROPPED)


def test_csma_windows_double_per_stage():
    # n_bo = 3, W0 = 2: windows 2, 4, 8; busy at 0, 1, 2, idle at 3;
    # waits floor(0.5 x 2) + floor(0.5 x 4) + floor(0.99 x 8) = 1 + 2 + 7 = 10 slots = 20 ms
    d, drop = access(np.array([0.1, 0.1, 0.1, 0.9]), np.array([0.5, 0.5, 0.99, 0.0]), 0.3, 2, 3,
                     0.002)  # fmt: skip
    assert (d, drop) == (pytest.approx(0.020), False)
    # W0 = 3: windows 3, 6: floor(0.9 x 3) + floor(0.5 x 6) = 2 + 3 = 5 slots of 1 ms
    d, drop = access(np.array([0.0, 0.0, 0.5]), np.array([0.9, 0.5, 0.0]), 0.3, 3, 2, 0.001)
    assert (d, drop) == (pytest.approx(0.005), False)
    # n_bo = 0: one stage only; busy there -> dropped
    d, drop = access(np.array([0.1]), np.array([0.5]), 0.3, 2, 0, 0.002)
    assert drop and math.isnan(d)


def test_csma_parts_from_the_parameters():
    cfg = RunConfig().with_overrides({"mac.name": "csma", "seed": 3})
    p, csma = cfg.mac.params, Csma()
    assert csma.constants(p, cfg) == CsmaConsts(0.30, 2, 5, 0.002)
    rows = csma.draws(p, cfg, 7)  # (7, 2 x 6): streams csma.busy then csma.backoff
    assert rows.shape == (7, 12)
    assert (rows[:, :6] == stream(3, "csma.busy").random((7, 6))).all()
    assert (rows[:, 6:] == stream(3, "csma.backoff").random((7, 6))).all()
    assert csma.independent_loss(p, cfg) == 0.03
    assert Csma().ns3_release(ctx(10 * MS, 1), csma.constants(p, cfg), rows[0]) == (
        0.01, DELIVERED)  # fmt: skip
    log = _log(sender=[0, 1, 1, 2], status=[DELIVERED, DROPPED, ERASED, DELIVERED])
    # airtime 4 ms per transmitted packet (the dropped one is not): robot 1 has one
    sel = np.array([True, True, True, False])
    np.testing.assert_allclose(csma.airtime_s(p, cfg, log, sel), [0.004, 0.004, 0.0, 0.0])


# ---- the base class -------------------------------------------------------------------------
def _log(sender, status):
    n = len(sender)
    z = np.zeros(n)
    return PacketLog(z, np.array(sender), z, z, np.array(status), z[:1], z[:1], z[:1], z[:1],
                     np.zeros(1, dtype=np.int64), 1.0, 1.0)  # fmt: skip


def test_packet_airtime_counts_transmitted_selected_packets():
    log = _log(sender=[0, 1, 1, 3, 3, 3], status=[0, 3, 1, 0, 2, 3])
    sel = np.array([True, True, True, True, True, False])
    # robot 0: 1 packet; robot 1: the dropped one (3) not charged, the erased one is: 1;
    # robot 2: none (minlength keeps it); robot 3: 2 selected, transmitted
    np.testing.assert_allclose(packet_airtime_s(log, 5, sel, 0.5), [0.5, 0.5, 0.0, 1.0, 0.0])


class _Bare(MacBase):
    pass


def test_macbase_defaults():
    cfg, m = RunConfig(), _Bare()
    assert m.constants(None, cfg) == () and m.independent_loss(None, cfg) == 0.0
    assert m.draws(None, cfg, 3).shape == (3, 0)
    with pytest.raises(NotImplementedError, match="^_Bare must implement transmit$"):
        m.transmit(ctx(0, 0), (), np.zeros(0))
    log = _log(sender=[0, 2, 2], status=[0, 0, 3])
    # one frame slot (4 ms) per transmitted packet
    np.testing.assert_allclose(m.airtime_s(None, cfg, log, np.ones(3, bool)),
                               [0.004, 0.0, 0.004, 0.0])  # fmt: skip
    # the compiled function's Python form: TDMA's through the base transmit
    assert Tdma().transmit(ctx(5 * MS, 2), TdmaConsts(2, 0, MS), np.zeros(0)) == (
        0.008, pytest.approx(0.003), 0.0, DELIVERED)  # fmt: skip


class _MyTdma(Tdma):
    pass


class _NoDraws:
    def constants(self, params, cfg):
        return ()

    def transmit(self, ctx, consts, draws):
        return 0.0, 0.0, 0.0, DELIVERED


def test_register_mac_names_the_missing_methods():
    with pytest.raises(ConfigError) as e:
        register_mac("test_kills_nodraws", _NoDraws())
    assert str(e.value) == ("MAC 'test_kills_nodraws' lacks draws, independent_loss, airtime_s "
                            "(derive from MacBase)")  # fmt: skip
    # a MAC of this module under a built-in's name: refused without replace=True
    with pytest.raises(ConfigError, match="already registered"):
        register_mac("tdma", _MyTdma())
    assert registry("mac").get("tdma").origin is None  # the built-in stays
    mine = _MyTdma()
    part = register_mac("test_kills_tdma", mine)
    assert (part.kind, part.name, part.impl) == ("mac", "test_kills_tdma", mine)
    assert registry("mac").get("test_kills_tdma") is part


def test_register_mac_replaces_a_builtin_when_asked(monkeypatch):
    reg = registry("mac")
    monkeypatch.setitem(reg._parts, "tdma", reg.get("tdma"))  # restored after the test
    assert register_mac("tdma", _MyTdma(), replace=True).replaced == "built-in"


# ---- negotiated handover --------------------------------------------------------------------
@pytest.mark.parametrize("fn", [negotiated_transmit, py(negotiated_transmit)])
def test_negotiated_handover_event_log(fn):
    # t_rot = 1 s, 3 epochs; t_acq per epoch (ns): 0, 1.05 s, never
    draws = np.array([0.0, 1.05e9, np.inf])
    c = NegotiatedConsts(queue_model=2, clock=0, guard_ns=MS, trot_ns=NS_PER_S, n_epochs=3, drop=0)
    # epoch 1, robot 1 at 1.01 s < t_acq: deferred to its first slot at or after 1.05 s:
    # k = ceil((1050 - 4) / 17) = 62 -> 62 x 17 + 4 = 1058 ms, access 48 ms
    assert fn(ctx(1010 * MS, 1), c, draws) == (
        pytest.approx(1.058), pytest.approx(0.048), 0.0, DELIVERED)  # fmt: skip
    # at t_acq exactly it is not waiting: robot 1 from 1050 ms -> 1058 ms, access 8 ms
    assert fn(ctx(1050 * MS, 1), c, draws)[:2] == (pytest.approx(1.058), pytest.approx(0.008))
    # after it: robot 1 at 1.06 s -> k = ceil(1056 / 17) = 63 -> 1075 ms
    assert fn(ctx(1060 * MS, 1), c, draws)[0] == pytest.approx(1.075)
    # epoch 0 (acquired at 0): TDMA: robot 2 at 5 ms -> 8 ms
    assert fn(ctx(5 * MS, 2), c, draws)[:2] == (pytest.approx(0.008), pytest.approx(0.003))
    # epoch 2 never acquires: dropped; beyond the last epoch (3.5 s) the last epoch's t_acq
    for t in (2100 * MS, 3500 * MS):
        tx, acc, post, status = fn(ctx(t, 1), c, draws)
        assert math.isnan(tx) and math.isnan(acc) and (post, status) == (0.0, DROPPED)
    # "drop": the packet before t_acq is dropped, the one after it sent
    drop = c._replace(drop=1)
    assert fn(ctx(1010 * MS, 1), drop, draws)[3] == DROPPED
    assert fn(ctx(1060 * MS, 1), drop, draws)[3] == DELIVERED
    # with the clock error (clock draws after the 3 epochs: o_0..o_3 ns, d_0..d_3): robot 3,
    # o = 0.6 ms > T_g / 2, deferred: its first actual slot start at or after 1050 ms is
    # slot 1066 ms (k = ceil((1049.4 - 12) / 17) = 62 -> 62 x 17 + 12) + 0.6: erased; robot 1
    # (o = 0.3 ms): k = ceil((1049.7 - 4) / 17) = 62 -> 1058 ms + 0.3
    clock = np.r_[draws, 0.0, 0.3 * MS, 0.0, 0.6 * MS, 0.0, 0.0, 0.0, 0.0]
    cc = c._replace(clock=1)
    assert fn(ctx(1010 * MS, 3), cc, clock) == (
        pytest.approx(1.0666), pytest.approx(0.0566), 0.0, ERASED)  # fmt: skip
    assert fn(ctx(1010 * MS, 1), cc, clock) == (
        pytest.approx(1.0583), pytest.approx(0.0483), 0.0, DELIVERED)  # fmt: skip
    # D_q with the paper's model at T_s = 60 ms
    assert fn(ctx(5 * MS, 2), c._replace(queue_model=0), draws)[2] == pytest.approx(DQ_PAPER)


def test_failed_announcements_edges():
    no_cost = (NegotiatedParams(handover_frames=0, p_collide=0.5),
               NegotiatedParams(handover_frames=2, p_collide=0.0))  # fmt: skip
    for p in no_cost:  # no frame needed, or none collides: no failure
        assert failed_announcements(p, 1, 4).tolist() == [0.0] * 4
    assert np.isinf(failed_announcements(NegotiatedParams(p_collide=1.0), 1, 3)).all()
    # otherwise: negative binomial(h, 1 - p) of stream mac.negotiation
    p = NegotiatedParams(handover_frames=3, p_collide=0.4)
    want = stream(9, "mac.negotiation").negative_binomial(3, 0.6, 5).astype(float)
    assert failed_announcements(p, 9, 5).tolist() == want.tolist()


def _rr(**over):
    """Round robin over 5 epochs of 1 s (leaders 0 1 2 3 0), 2 announcement frames that never
    collide: every handover at e = 1..4 takes F = 0 failures."""
    ov = {"mac.name": "tdma_negotiated", "mac.params.handover_frames": 2,
          "mac.params.p_collide": 0.0, "mission.n_segments": 1, "mission.segment_s": 5.0,
          "leadership.t_rot_s": 1.0, "leadership.policy": "round_robin"}  # fmt: skip
    return RunConfig().with_overrides({**ov, **over})


def test_negotiated_constants_and_draws_by_hand():
    cfg = _rr()
    m = NegotiatedTdma()
    assert m.constants(cfg.mac.params, cfg) == NegotiatedConsts(0, 0, MS, NS_PER_S, 5, 0)
    # epoch e: k0 = ceil(1000 e / 17) = 59, 118, 177, 236; t_acq = (k0 + 2) x 17 ms
    acq = [0.0, 1037e6, 2040e6, 3043e6, 4046e6]
    rows = m.draws(cfg.mac.params, cfg, 3)
    assert rows.tolist() == [acq] * 3
    clock = _rr(**{"mac.params.clock_sigma_s": 1e-4, "mac.params.while_acquiring": "drop",
                   "channel.queue_model": "none"})  # fmt: skip
    assert m.constants(clock.mac.params, clock) == NegotiatedConsts(2, 1, MS, NS_PER_S, 5, 1)
    rows = m.draws(clock.mac.params, clock, 2)
    want = np.r_[acq, clock_draws(clock.mac.params, clock)]  # then the (2N,) clock draws
    assert rows.shape == (2, 13) and (rows == want).all()


def test_negotiated_announcement_airtime_in_the_window():
    log = _log(sender=[0, 0, 1], status=[DELIVERED, DELIVERED, DROPPED])
    log = dataclasses.replace(log, leaders=np.array([0, 1, 2, 3, 0]))
    sel = np.ones(3, bool)
    m = NegotiatedTdma()
    # packets: 2 slots to robot 0 (the dropped one is free); announcements: frames k0, k0 + 1
    # of each handover, to its new leader (1, 2, 3, then 0): 2 slots each over [0, 5 s)
    cfg = _rr()
    np.testing.assert_allclose(m.airtime_s(cfg.mac.params, cfg, log, sel),
                               [0.016, 0.008, 0.008, 0.008])  # fmt: skip
    # window [1.02, 4.02) s: frames ceil(1020 / 17) = 60 .. ceil(4020 / 17) = 237 (excl.):
    # robot 1 keeps frame 60 of 59-60, robots 2 and 3 both, robot 0 frame 236 of 236-237
    win = _rr(**{"metrics.window_start_s": 1.02, "metrics.window_end_s": 4.02})
    np.testing.assert_allclose(m.airtime_s(win.mac.params, win, log, sel),
                               [0.012, 0.004, 0.008, 0.008])  # fmt: skip
    # window [0, 2) s: frames 0 .. ceil(2000 / 17) = 118 (excl.): robot 1's 59-60 only;
    # the handovers at 2, 3 and 4 s announce after it (none charged)
    early = _rr(**{"metrics.window_end_s": 2.0})
    np.testing.assert_allclose(m.airtime_s(early.mac.params, early, log, sel),
                               [0.008, 0.008, 0.0, 0.0])  # fmt: skip
    # one announcement frame each (h = 1): frames 59, 118, 177, 236 all inside [0, 5 s)
    one = _rr(**{"mac.params.handover_frames": 1})
    np.testing.assert_allclose(m.airtime_s(one.mac.params, one, log, sel),
                               [0.012, 0.004, 0.004, 0.004])  # fmt: skip
    # a schedule in which robot 3 never leads (0 1 1 2 2): still one entry per robot, robot
    # 1's announcements at 59-60, robot 2's at 177-178
    log3 = dataclasses.replace(log, leaders=np.array([0, 1, 1, 2, 2]))
    np.testing.assert_allclose(m.airtime_s(cfg.mac.params, cfg, log3, sel),
                               [0.008, 0.008, 0.008, 0.0])  # fmt: skip
    free = _rr(**{"mac.params.charge_announcements": False})
    np.testing.assert_allclose(m.airtime_s(free.mac.params, free, log, sel), [0.008, 0, 0, 0])


def _handovers(monkeypatch, t_rot_s, horizon_s, leaders, fails, h=2):
    cfg = RunConfig().with_overrides({"mission.n_segments": 1, "mission.segment_s": horizon_s,
                                      "leadership.t_rot_s": t_rot_s})  # fmt: skip
    monkeypatch.setattr(negotiated, "failed_announcements", lambda p, s, n: np.array(fails))
    return handovers(NegotiatedParams(handover_frames=h), cfg, np.array(leaders))


def test_handovers_at_the_ends_of_a_tenure(monkeypatch):
    # t_rot = 1.7 s = 100 frames of 17 ms; leaders 0 1 2: epoch 1's tenure ends at 3.4 s.
    # 98 failures: t_acq = (100 + 2 + 98) x 17 ms = 3.4 s, at the end: never acquired; it
    # announced in frames 100 .. 199 (those starting before 3.4 s)
    ho = _handovers(monkeypatch, 1.7, 5.1, [0, 1, 2], [0.0, 98.0, 0.0])
    assert np.isinf(ho.acq_ns[1]) and ho.n_announce[1] == 100
    assert ho.acq_ns[2] == 202 * 17 * MS  # epoch 2: k0 = 200, t_acq = 202 frames
    assert ho.k0.dtype == np.int64 and ho.n_announce.dtype == np.int64  # frame counts
    # the last tenure ends at the horizon, 5 s, not at the end of its epoch (t_rot = 2 s:
    # epochs end at 2, 4, 6 s): epoch 2, k0 = ceil(4000 / 17) = 236, 57 failures: t_acq =
    # (236 + 2 + 57) x 17 ms = 5.015 s >= 5 s: never; frames 236 .. 294 start before 5 s
    ho = _handovers(monkeypatch, 2.0, 5.0, [0, 0, 1], [0.0, 0.0, 57.0])
    assert np.isinf(ho.acq_ns[2]) and ho.n_announce[2] == 295 - 236
    # a tenure inside one frame (t_rot = 5 ms, epoch 1 from 5 to 10 ms): k0 = ceil(5 / 17) =
    # 1, and no frame starts in [5, 10) ms: no announcement, never acquired
    ho = _handovers(monkeypatch, 0.005, 0.015, [0, 1, 2], [0.0, 0.0, 0.0])
    assert ho.k0[1] == 1 and ho.n_announce[1] == 0 and np.isinf(ho.acq_ns[1])
