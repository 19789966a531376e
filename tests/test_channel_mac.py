"""Hand-derived values of the delay model, the slot schedule and CSMA backoff."""

import math

import numpy as np
import pytest

from carrynet.net.channel import base_delay_s, phase_index, queue_delay_s, utilisation
from carrynet.net.mac.csma import access
from carrynet.net.mac.tdma import next_slot_ns, to_ns

MS = 1_000_000  # ns per ms


def test_queue_delay_paper_and_textbook():
    # T_f = 0.017, T_s = 0.060: rho = 0.017/0.060 = 0.283333
    assert utilisation(0.017, 0.060) == pytest.approx(0.2833333333)
    # paper: rho T_f / (1 - rho) = 0.283333 * 0.017 / 0.716667 = 0.00672093
    assert queue_delay_s(0.017, 0.060, 0) == pytest.approx(0.006720930233, rel=1e-9)
    # textbook M/D/1: half of it = 0.00336047
    assert queue_delay_s(0.017, 0.060, 1) == pytest.approx(0.003360465116, rel=1e-9)
    # T_s <= T_f: rho capped at 0.95 -> 0.95 * 0.017 / 0.05 = 0.323
    assert queue_delay_s(0.017, 0.010, 0) == pytest.approx(0.323, rel=1e-12)


def test_slot_wait_is_the_real_schedule():
    frame, slot = 17 * MS, 4 * MS
    # slot 0 of frame 0 starts at 0: a packet at t=0 leaves at once
    assert next_slot_ns(0, 0, slot, frame) == 0
    # one ns later it waits for frame 1: 17 ms
    assert next_slot_ns(1, 0, slot, frame) == 17 * MS
    # robot 2 (slot offset 8 ms), packet at 5 ms -> 8 ms (frame 0)
    assert next_slot_ns(5 * MS, 2, slot, frame) == 8 * MS
    # robot 1 (offset 4 ms), packet at 10 ms: k = ceil((10-4)/17) = 1 -> 17 + 4 = 21 ms
    assert next_slot_ns(10 * MS, 1, slot, frame) == 21 * MS
    # robot 3 (offset 12 ms), packet at 12 ms exactly: leaves at 12 ms ("at or after")
    assert next_slot_ns(12 * MS, 3, slot, frame) == 12 * MS
    # 60 ms, robot 0: k = ceil(60/17) = 4 -> 68 ms, a wait of 8 ms
    assert next_slot_ns(60 * MS, 0, slot, frame) == 68 * MS
    assert to_ns(0.017) == 17 * MS


def test_base_delay_and_phase():
    # theta E + j0 + (j1 - j0) U = 0.015 * 2 + 0.04 + 0.06 * 0.5 = 0.1
    assert base_delay_s(2.0, 0.5, 0.015, 0.04, 0.10) == pytest.approx(0.1)
    starts = np.array([0.0, 60.0, 120.0])
    assert [phase_index(t, starts) for t in (0.0, 59.999, 60.0, 119.9, 120.0, 500.0)] == [
        0,
        0,
        1,
        1,
        2,
        2,
    ]


def test_csma_backoff_exact():
    # p_busy 0.3, W0 = 2, n_bo = 2, tau = 2 ms
    # idle at stage 0: no wait
    assert access(np.array([0.5, 0, 0]), np.zeros(3), 0.3, 2, 2, 0.002) == (0.0, False)
    # busy at 0 (wait floor(0.7*2) = 1 slot), idle at 1: 2 ms
    d, drop = access(np.array([0.1, 0.5, 0.0]), np.array([0.7, 0, 0]), 0.3, 2, 2, 0.002)
    assert (d, drop) == (pytest.approx(0.002), False)
    # busy, busy (floor(0.99*2)=1, floor(0.5*4)=2), idle: 3 slots = 6 ms
    d, drop = access(np.array([0.1, 0.2, 0.9]), np.array([0.99, 0.5, 0.0]), 0.3, 2, 2, 0.002)
    assert (d, drop) == (pytest.approx(0.006), False)
    # busy at every stage 0..n_bo: dropped
    d, drop = access(np.array([0.1, 0.2, 0.1]), np.array([0.5, 0.5, 0.5]), 0.3, 2, 2, 0.002)
    assert drop and math.isnan(d)
