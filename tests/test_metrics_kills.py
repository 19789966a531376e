"""Hand-derived values of the metrics that ``tests/test_mutation_kills.py`` and the metrics
tests of ``MODULES`` do not reach: the phase windows, the "every packet late" flag and the
per-receiver counts (``python -m tests.mutation --module src/carrynet/metrics.py``)."""

from __future__ import annotations

import numpy as np
import pytest

from carrynet import metrics
from carrynet.config import RunConfig
from carrynet.net.packets import DELIVERED, ERASED, LATE, SENDER, PacketLog
from carrynet.profiles import Phase


def _cfg(window_start_s=0.0, window_end_s=-1.0):
    # horizon 30 s; phases from 0 ("a"), 10 (unnamed) and 20 s ("c")
    phases = [Phase(0.0, 0.0, 0.02, 0.015, 0.0, "a"), Phase(10.0, 0.0, 0.02, 0.015, 0.0),
              Phase(20.0, 0.0, 0.02, 0.015, 0.0, "c")]  # fmt: skip
    cfg = RunConfig().with_overrides({"mission.n_segments": 1, "mission.segment_s": 30.0,
                                      "metrics.window_start_s": window_start_s,
                                      "metrics.window_end_s": window_end_s})  # fmt: skip
    return cfg.with_phases(phases)


def test_phase_windows_clip_to_the_evaluation_window():
    # whole mission: [0, 10) a, [10, 20) phase1 (no name: its index), [20, 30) c (to horizon)
    assert metrics.phase_windows_s(_cfg()) == [("a", 0.0, 10.0), ("phase1", 10.0, 20.0),
                                               ("c", 20.0, 30.0)]  # fmt: skip
    # window [5, 20): a from 5, phase1 whole, c empty (20 .. 20) and left out
    assert metrics.phase_windows_s(_cfg(5.0, 20.0)) == [("a", 5.0, 10.0), ("phase1", 10.0, 20.0)]
    # window [12, 25): phase1 from 12, c up to 25; a outside
    assert metrics.phase_windows_s(_cfg(12.0, 25.0)) == [("phase1", 12.0, 20.0), ("c", 20.0, 25.0)]


def test_every_packet_late_flag():
    assert metrics.every_packet_late({"packets_delivered": 0, "packets_late": 3}) == 1
    assert metrics.every_packet_late({"packets_delivered": 1, "packets_late": 3}) == 0
    assert metrics.every_packet_late({"packets_delivered": 0, "packets_late": 0}) == 0


def _rx_log():
    # 3 packets from robots 0, 1, 0 at 1, 2, 3 s, N = 3; per receiver (the sender marked)
    rx = np.array([[SENDER, DELIVERED, LATE], [ERASED, SENDER, DELIVERED],
                   [SENDER, DELIVERED, DELIVERED]])  # fmt: skip
    rx_d = np.array([[np.nan, 0.05, 0.4], [np.nan, np.nan, 0.07], [np.nan, 0.03, 0.09]])
    z = np.zeros(3)
    return PacketLog(np.array([1.0, 2.0, 3.0]), np.array([0, 1, 0]), z, z,
                     np.array([LATE, ERASED, DELIVERED]), z[:1], np.full(1, 0.06), z[:1], z[:1],
                     np.zeros(1, dtype=np.int64), 10.0, 4.0, rx, rx_d)  # fmt: skip


def test_receiver_outcomes_leave_out_the_sender():
    log = _rx_log()
    st, d = metrics.receiver_outcomes(log, np.array([True, True, False]))
    # packets 0 and 1, the sender's entry of each left out, row by row
    assert st.tolist() == [DELIVERED, LATE, ERASED, DELIVERED]
    np.testing.assert_array_equal(d, [0.05, 0.4, np.nan, 0.07])


def test_per_receiver_counts_and_loss():
    log = _rx_log()
    cfg = RunConfig(n_robots=3).with_overrides({"mission.n_segments": 1,
                                                "mission.segment_s": 4.0})  # fmt: skip
    m = metrics.comm_metrics(log, cfg)
    # per packet: 1 late, 1 erased, 1 delivered; per pair (6): 4 delivered, 1 erased, 1 late
    assert (m["packets_attempted"], m["packets_delivered"], m["packets_erased"],
            m["packets_late"], m["packets_dropped"]) == (3, 1, 1, 1, 0)  # fmt: skip
    assert (m["receptions_expected"], m["receptions_delivered"], m["receptions_erased"],
            m["receptions_late"]) == (6, 4, 1, 1)  # fmt: skip
    assert m["loss_rate"] == pytest.approx(2 / 6)  # the erased and the late pair
    # the delay over the 5 pairs that arrived (late included): 0.05 0.4 0.07 0.03 0.09
    assert m["mean_delay_s"] == pytest.approx(0.64 / 5)


def test_phase_metrics_by_hand():
    # the log above over two phases: "a" [0, 2) s holds packet 0, "b" [2, 4) packets 1 and 2
    cfg = RunConfig(n_robots=3).with_overrides({"mission.n_segments": 1,
                                                "mission.segment_s": 4.0})  # fmt: skip
    cfg = cfg.with_phases([Phase(0.0, 0.0, 0.02, 0.015, 0.0, "a"),
                           Phase(2.0, 0.0, 0.02, 0.015, 0.0, "b")])  # fmt: skip
    out = metrics.phase_comm_metrics(_rx_log(), cfg)
    assert set(out) == {f"{k}@{p}" for k in metrics.PHASE_METRICS for p in ("a", "b")}
    # a: pairs delivered, late -> loss 1/2, delays 0.05, 0.4; b: erased, delivered x 3 ->
    # loss 1/4, delays 0.07, 0.03, 0.09
    assert out["loss_rate@a"] == pytest.approx(0.5)
    assert out["mean_delay_s@a"] == pytest.approx(0.225)
    assert out["loss_rate@b"] == pytest.approx(0.25)
    assert out["mean_delay_s@b"] == pytest.approx(0.19 / 3)
