"""Metrics against hand-derived values (docs/model.md §5, the paper's §III-F).

Every expected number is written out, with its arithmetic in a comment; nothing is computed by
the functions under test or re-derived in numpy.
"""

import math

import numpy as np
import pytest

from carrynet.config import RunConfig
from carrynet.metrics import (
    airtime_s,
    comm_metrics,
    control_metrics,
    cov,
    force_imbalance,
    gini,
    jain,
    lyapunov,
    segment_peaks,
    step_mean,
)
from carrynet.net.packets import DELIVERED, DROPPED, ERASED, LATE, PacketLog

REL = 1e-12
NAN = float("nan")


def _log(gen, sender, delay, status, ts_time, ts, dhat_time, dhat) -> PacketLog:
    gen = np.asarray(gen, dtype=np.float64)
    delay = np.asarray(delay, dtype=np.float64)
    return PacketLog(
        gen_time_s=gen,
        sender=np.asarray(sender, dtype=np.int64),
        tx_time_s=gen + 0.0 * delay,  # not read by the metrics; nan where dropped
        delay_s=delay,
        status=np.asarray(status, dtype=np.int8),
        ts_time_s=np.asarray(ts_time, dtype=np.float64),
        ts_s=np.asarray(ts, dtype=np.float64),
        dhat_time_s=np.asarray(dhat_time, dtype=np.float64),
        dhat_s=np.asarray(dhat, dtype=np.float64),
        leaders=np.zeros(1, dtype=np.int64),
        t_rot_s=10.0,
        horizon_s=1.0,
    )


# ---- step_mean --------------------------------------------------------------------------------
def test_step_mean_before_first_point():
    # [0, .25): before=1, [.25, .5): 2, [.5, 1): 4 -> (.25*1 + .25*2 + .5*4) / 1 = 2.75
    got = step_mean(np.array([0.25, 0.5]), np.array([2.0, 4.0]), 0.0, 1.0, before=1.0)
    assert got == pytest.approx(2.75, rel=REL)


def test_step_mean_default_before_is_zero():
    # [0, .5): 0, [.5, 1): 4 -> .5*4 / 1 = 2.0
    assert step_mean(np.array([0.5]), np.array([4.0]), 0.0, 1.0) == pytest.approx(2.0, rel=REL)


def test_step_mean_change_exactly_at_t0():
    # the first point is at t0, so `before` (100) has zero width:
    # [0, .5): 3, [.5, 1): 5 -> .5*3 + .5*5 = 4.0
    got = step_mean(np.array([0.0, 0.5]), np.array([3.0, 5.0]), 0.0, 1.0, before=100.0)
    assert got == pytest.approx(4.0, rel=REL)


def test_step_mean_ignores_points_at_and_after_t1():
    # the changes at t1 = 1.0 (50) and at 1.5 (1000) fall outside [0, 1):
    # [0, .5): 1, [.5, 1): 3 -> .5*1 + .5*3 = 2.0
    got = step_mean(
        np.array([0.0, 0.5, 1.0, 1.5]), np.array([1.0, 3.0, 50.0, 1000.0]), 0.0, 1.0, before=9.0
    )
    assert got == pytest.approx(2.0, rel=REL)


def test_step_mean_clips_points_before_t0():
    # window [2, 4): the value in force at t0 is the last one set before it (2, from t=1);
    # [2, 2.5): 2, [2.5, 4): 6 -> (.5*2 + 1.5*6) / 2 = (1 + 9) / 2 = 5.0
    got = step_mean(np.array([0.0, 1.0, 2.5]), np.array([7.0, 2.0, 6.0]), 2.0, 4.0, before=99.0)
    assert got == pytest.approx(5.0, rel=REL)


@pytest.mark.parametrize("t1", [1.0, 0.5])
def test_step_mean_rejects_empty_window(t1):
    with pytest.raises(ValueError, match="empty evaluation window"):
        step_mean(np.array([0.0]), np.array([1.0]), 1.0, t1)


# ---- fairness -------------------------------------------------------------------------------
def test_fairness_hand_case():
    x = np.array([2.0, 1.0, 1.0, 0.0])
    # Jain: (2+1+1+0)^2 / (4 * (4+1+1+0)) = 16 / 24
    assert jain(x) == pytest.approx(2.0 / 3.0, rel=REL)
    # Gini: sum over ordered pairs |x_i - x_j| = 2 * (1+1+2+0+1+1) = 12; 12 / (2 * 16 * 1) = 0.375
    assert gini(x) == pytest.approx(0.375, rel=REL)
    # CoV: mean 1, population variance (1 + 0 + 0 + 1) / 4 = 0.5 -> sqrt(0.5) / 1
    assert cov(x) == pytest.approx(0.7071067811865476, rel=REL)


def test_fairness_one_sender():
    x = np.array([3.0, 0.0, 0.0, 0.0])
    # Jain 9 / (4*9) = 1/4; Gini (2 * 3 * 3) / (2 * 16 * 0.75) = 18/24 = 3/4 = (N-1)/N;
    # CoV: mean .75, variance (2.25^2 + 3 * .75^2)/4 = (5.0625 + 1.6875)/4 = 1.6875,
    # std 1.299038105676658 / .75 = sqrt(3) = 1.7320508075688772
    assert jain(x) == pytest.approx(0.25, rel=REL)
    assert gini(x) == pytest.approx(0.75, rel=REL)
    assert cov(x) == pytest.approx(1.7320508075688772, rel=REL)


def test_fairness_all_zero_conventions():
    z = np.zeros(4)
    assert (jain(z), gini(z), cov(z)) == (1.0, 0.0, 0.0)


# ---- communication metrics -----------------------------------------------------------------
def _one_second_cfg() -> RunConfig:
    return RunConfig().with_overrides({"mission.n_segments": 1, "mission.segment_s": 1.0})


def _hand_log() -> PacketLog:
    # packet: gen   sender delay  status      (window [0, 1) by generation time)
    #   p0    0.0   0      0.05   delivered   arrives 0.05
    #   p1    0.2   1      0.20   late        arrives 0.40 (fed back)
    #   p2    0.4   0      0.08   erased      no delay sample
    #   p3    0.6   3      nan    dropped     never transmitted
    #   p4    0.8   2      0.07   delivered   arrives 0.87
    #   p5    1.0   3      0.03   delivered   outside the window (gen = t1)
    # D_hat (alpha_L = .7): .05; .7*.05 + .3*.20 = .095; .7*.095 + .3*.07 = .0875;
    #   .7*.0875 + .3*.03 = .07025 at 1.03 (after t1)
    # T_s: .068 from 0, .034 from .5, .017 from 1.1 (after t1)
    return _log(
        gen=[0.0, 0.2, 0.4, 0.6, 0.8, 1.0],
        sender=[0, 1, 0, 3, 2, 3],
        delay=[0.05, 0.20, 0.08, NAN, 0.07, 0.03],
        status=[DELIVERED, LATE, ERASED, DROPPED, DELIVERED, DELIVERED],
        ts_time=[0.0, 0.5, 1.1],
        ts=[0.068, 0.034, 0.017],
        dhat_time=[0.05, 0.40, 0.87, 1.03],
        dhat=[0.05, 0.095, 0.0875, 0.07025],
    )


def test_config_for_the_hand_cases():
    cfg = _one_second_cfg()
    assert cfg.window_s == (0.0, 1.0)
    # T_f = 4 * 0.004 + 0.001 = 0.017 s
    assert cfg.frame_s == pytest.approx(0.017, rel=REL)
    m = cfg.metrics
    assert (m.w_d, m.w_rate, m.alpha, m.beta, m.d_star_s) == (1.2, 0.08, 0.15, 0.15, 0.06)


def test_comm_counts():
    out = comm_metrics(_hand_log(), _one_second_cfg())
    # p0..p4 in [0, 1); p5 at t1 is not
    assert out["packets_attempted"] == 5
    assert out["packets_delivered"] == 2  # p0, p4
    assert out["packets_erased"] == 1  # p2
    assert out["packets_late"] == 1  # p1
    assert out["packets_dropped"] == 1  # p3


def test_comm_loss_and_delay():
    out = comm_metrics(_hand_log(), _one_second_cfg())
    # N_lost = erased + late + dropped = 1 + 1 + 1 = 3; 3 / 5
    assert out["loss_rate"] == pytest.approx(0.6, rel=REL)
    # mean D over p0, p1, p2 (erased included), not p3 (dropped): (.05+.20+.08+.07)/4 = .40/4
    assert out["mean_delay_s"] == pytest.approx(0.1, rel=REL)
    # C_loss = .15 * .6; C_delay = .15 * .1; C_comm = .09 + .015
    assert out["C_loss"] == pytest.approx(0.09, rel=REL)
    assert out["C_delay"] == pytest.approx(0.015, rel=REL)
    assert out["C_comm"] == pytest.approx(0.105, rel=REL)


def test_comm_j_d():
    out = comm_metrics(_hand_log(), _one_second_cfg())
    # max(0, D_hat - .06)^2: [0, .05) undefined -> 0; [.05, .4): .05 -> 0;
    # [.4, .87): (.095-.06)^2 = .035^2 = .001225; [.87, 1): (.0875-.06)^2 = .0275^2 = .00075625
    # mean = (.47 * .001225 + .13 * .00075625) / 1 = .00057575 + .0000983125 = .0006740625
    # J_D = 1.2 * .0006740625
    assert out["J_D"] == pytest.approx(0.000808875, rel=REL)


def test_comm_j_rate_and_mean_ts():
    out = comm_metrics(_hand_log(), _one_second_cfg())
    # T_f / T_s: .017/.068 = .25 on [0, .5), .017/.034 = .5 on [.5, 1) -> mean .375
    # J_rate = .08 * .375
    assert out["J_rate"] == pytest.approx(0.03, rel=REL)
    # mean T_s = .5 * .068 + .5 * .034
    assert out["mean_ts_s"] == pytest.approx(0.051, rel=REL)


def test_comm_j_combined():
    out = comm_metrics(_hand_log(), _one_second_cfg())
    # J_D + J_rate + C_comm = .000808875 + .03 + .105
    assert out["J_combined"] == pytest.approx(0.135808875, rel=REL)


def test_comm_airtime_and_fairness():
    out = comm_metrics(_hand_log(), _one_second_cfg())
    # transmitted in the window: robot 0 p0, p2; robot 1 p1; robot 2 p4; robot 3 only the
    # dropped p3 (and p5, outside) -> [2, 1, 1, 0] slots of 4 ms
    assert out["airtime_s"] == pytest.approx([0.008, 0.004, 0.004, 0.0], rel=REL)
    assert out["jain"] == pytest.approx(2.0 / 3.0, rel=REL)  # 16 / (4 * 6)
    assert out["gini"] == pytest.approx(0.375, rel=REL)  # 12 / (2 * 16 * 1), scale-free
    assert out["cov"] == pytest.approx(0.7071067811865476, rel=REL)  # sqrt(.5) / 1


def test_airtime_direct():
    got = airtime_s(_hand_log(), 4, 0.004, 0.0, 1.0)
    # as above: [2, 1, 1, 0] * 0.004 s
    assert got.tolist() == pytest.approx([0.008, 0.004, 0.004, 0.0], rel=REL)
    # window [0.5, 1.5): p3 (dropped), p4 (robot 2), p5 (robot 3) -> [0, 0, 1, 1] slots
    got = airtime_s(_hand_log(), 4, 0.004, 0.5, 1.5)
    assert got.tolist() == pytest.approx([0.0, 0.0, 0.004, 0.004], rel=REL)


def test_comm_no_violation_before_first_arrival():
    # one late packet: gen .34, delay .16, arrives .5; D_hat = .16 from .5
    log = _log(
        gen=[0.34],
        sender=[0],
        delay=[0.16],
        status=[LATE],
        ts_time=[0.0],
        ts=[0.034],
        dhat_time=[0.5],
        dhat=[0.16],
    )
    out = comm_metrics(log, _one_second_cfg())
    # [0, .5): no D_hat -> 0; [.5, 1): (.16 - .06)^2 = .01 -> mean .005; J_D = 1.2 * .005
    assert out["J_D"] == pytest.approx(0.006, rel=REL)
    # T_f / T_s = .017 / .034 = .5 all window; J_rate = .08 * .5
    assert out["J_rate"] == pytest.approx(0.04, rel=REL)
    # 1 lost of 1: C_loss = .15 * 1; C_delay = .15 * .16 = .024; C_comm = .174
    assert out["loss_rate"] == pytest.approx(1.0, rel=REL)
    assert out["C_comm"] == pytest.approx(0.174, rel=REL)
    # J_combined = .006 + .04 + .174
    assert out["J_combined"] == pytest.approx(0.22, rel=REL)
    # one sender: Jain 1/N, Gini (N-1)/N, CoV sqrt(N-1) at N = 4
    assert out["airtime_s"] == pytest.approx([0.004, 0.0, 0.0, 0.0], rel=REL)
    assert out["jain"] == pytest.approx(0.25, rel=REL)
    assert out["gini"] == pytest.approx(0.75, rel=REL)
    assert out["cov"] == pytest.approx(1.7320508075688772, rel=REL)


# ---- control metrics ------------------------------------------------------------------------
def test_force_imbalance_three_robots():
    f = np.array(
        [
            [[3.0, 0.0], [0.0, 0.0], [0.0, 3.0]],
            [[5.0, 5.0], [5.0, 5.0], [5.0, 5.0]],
            [[0.0, 0.0], [0.0, 0.0], [6.0, 0.0]],
        ]
    )
    got = force_imbalance(f)
    assert got.shape == (3,)
    # t0: mean (1, 1); deviations (2,-1), (-1,-1), (-1,2) -> 5 + 2 + 5 = 12
    # t1: all equal -> 0
    # t2: mean (2, 0); deviations (-2,0), (-2,0), (4,0) -> 4 + 4 + 16 = 24
    assert got.tolist() == pytest.approx([12.0, 0.0, 24.0], rel=REL)


def test_lyapunov_sums_position_and_velocity():
    pos = np.array([[[1.0, 2.0], [0.0, -1.0]], [[0.0, 0.0], [0.0, 0.0]]])
    vel = np.array([[[0.5, 0.0], [0.0, 0.0]], [[3.0, 4.0], [0.0, 1.0]]])
    got = lyapunov(pos, vel)
    assert got.shape == (2,)
    # t0: 1 + 4 + 0 + 1 + .25 = 6.25; t1: 0 + 9 + 16 + 1 = 26
    assert got.tolist() == pytest.approx([6.25, 26.0], rel=REL)


def test_segment_peaks_boundaries_and_empty_segment():
    # 0.3 / 0.1 = 2.9999999999999996 in floating point: t = 0.3 still starts segment 3;
    # segment 4 has no sample -> nan
    got = segment_peaks(np.array([0.0, 0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0, 4.0]), 0.1, 5)
    assert got[:4].tolist() == [1.0, 2.0, 3.0, 4.0]
    assert math.isnan(got[4])


def test_segment_peaks_negative_values():
    # segment 0: max(3, -1) = 3; segment 1: max(-2, -5) = -2 (not 0)
    got = segment_peaks(np.array([0.0, 0.5, 1.0, 1.5]), np.array([3.0, -1.0, -2.0, -5.0]), 1.0, 2)
    assert got.tolist() == [3.0, -2.0]


def _control_trace():
    """Two robots, samples every 0.5 s on [0, 4]; the sample at 4.0 is outside a [.., 4)
    window. Per sample (V from pos/vel errors, J_imb = ((a-c)^2 + (b-d)^2) / 2 for
    F_0 = (a, b), F_1 = (c, d)):

    k  t    errors                         V      forces               J_imb
    0  0.0  x0=(1,0)                       1      (1,1) (0,0)          2/2 = 1
    1  0.5  x0=(.5,0)                      .25    (3,2) (2,2)          1/2 = .5
    2  1.0  x0=(1,1) v1=(2,0)              6      (2,2) (0,0)          8/2 = 4
    3  1.5  x0=(1,0) x1=(0,-1)             2      (0,1) (0,-1)         4/2 = 2
    4  2.0  v0=(1,1)                       2      (3,1) (0,0)          10/2 = 5
    5  2.5  v1=(0,-1)                      1      (7,-3) (7,-3)        0
    6  3.0  x0=(1,2)                       5      (4,2) (0,0)          20/2 = 10
    7  3.5  x0=(1,1) v0=(1,0)              3      (3,5) (-1,5)         16/2 = 8
    8  4.0  x0=(10,0)                      100    (100,0) (0,0)        10000/2 = 5000
    """
    t = np.arange(9) * 0.5
    pos = np.zeros((9, 2, 2))
    vel = np.zeros((9, 2, 2))
    pos[0, 0] = (1, 0)
    pos[1, 0] = (0.5, 0)
    pos[2, 0] = (1, 1)
    vel[2, 1] = (2, 0)
    pos[3, 0] = (1, 0)
    pos[3, 1] = (0, -1)
    vel[4, 0] = (1, 1)
    vel[5, 1] = (0, -1)
    pos[6, 0] = (1, 2)
    pos[7, 0] = (1, 1)
    vel[7, 0] = (1, 0)
    pos[8, 0] = (10, 0)
    f = np.zeros((9, 2, 2))
    f[0] = [(1, 1), (0, 0)]
    f[1] = [(3, 2), (2, 2)]
    f[2] = [(2, 2), (0, 0)]
    f[3] = [(0, 1), (0, -1)]
    f[4] = [(3, 1), (0, 0)]
    f[5] = [(7, -3), (7, -3)]
    f[6] = [(4, 2), (0, 0)]
    f[7] = [(3, 5), (-1, 5)]
    f[8] = [(100, 0), (0, 0)]
    return t, f, pos, vel


def _four_segment_cfg(**extra) -> RunConfig:
    return RunConfig().with_overrides({"mission.n_segments": 4, "mission.segment_s": 1.0, **extra})


def test_control_trace_building_blocks():
    t, f, pos, vel = _control_trace()
    assert lyapunov(pos, vel).tolist() == pytest.approx(
        [1.0, 0.25, 6.0, 2.0, 2.0, 1.0, 5.0, 3.0, 100.0], rel=REL
    )
    assert force_imbalance(f).tolist() == pytest.approx(
        [1.0, 0.5, 4.0, 2.0, 5.0, 0.0, 10.0, 8.0, 5000.0], rel=REL
    )


def test_control_metrics_whole_mission():
    t, f, pos, vel = _control_trace()
    cfg = _four_segment_cfg()
    assert cfg.window_s == (0.0, 4.0)
    out = control_metrics(t, f, pos, vel, cfg)
    # window [0, 4): k = 0..7. J_imb mean = (1 + .5 + 4 + 2 + 5 + 0 + 10 + 8) / 8 = 30.5 / 8
    assert out["J_imb_mean"] == pytest.approx(3.8125, rel=REL)
    # J_imb peaks per 1 s segment: max(1, .5), max(4, 2), max(5, 0), max(10, 8)
    assert out["J_imb_peaks"] == pytest.approx([1.0, 4.0, 5.0, 10.0], rel=REL)
    # their mean (1 + 4 + 5 + 10) / 4 = 5; normalised 1/5, 4/5, 5/5, 10/5
    assert out["J_imb_peak_mean"] == pytest.approx(5.0, rel=REL)
    assert out["J_imb_peaks_norm"] == pytest.approx([0.2, 0.8, 1.0, 2.0], rel=REL)
    # V_ss: t >= 0 + .3 * 4 = 1.2 -> k = 3..7: V = 2, 2, 1, 5, 3 (k = 2, V = 6, is before)
    # mean 13 / 5, max 5
    assert out["V_ss_mean"] == pytest.approx(2.6, rel=REL)
    assert out["V_ss_max"] == pytest.approx(5.0, rel=REL)
    # V peaks per segment: max(1, .25) = 1, max(6, 2) = 6, max(2, 1) = 2, max(5, 3) = 5
    # least squares on index 0..3: xbar 1.5, ybar 3.5;
    # Sxy = (-1.5)(-2.5) + (-.5)(2.5) + (.5)(-1.5) + (1.5)(1.5) = 3.75 - 1.25 - .75 + 2.25 = 4
    # Sxx = 2.25 + .25 + .25 + 2.25 = 5 -> slope 4 / 5
    assert out["V_peak_slope"] == pytest.approx(0.8, rel=REL)


def test_control_metrics_collinear_peaks_slope():
    # three 1 s segments, one sample each at 0, 1, 2 with V = 1, 3, 5 (x0 = (1,0), (1,1)+v0=(1,0),
    # (2,1)) -> peaks 1, 3, 5 -> slope 2
    t = np.array([0.0, 1.0, 2.0])
    pos = np.zeros((3, 2, 2))
    vel = np.zeros((3, 2, 2))
    pos[0, 0] = (1, 0)
    pos[1, 0] = (1, 1)
    vel[1, 0] = (1, 0)
    pos[2, 0] = (2, 1)
    f = np.zeros((3, 2, 2))
    cfg = RunConfig().with_overrides({"mission.n_segments": 3, "mission.segment_s": 1.0})
    out = control_metrics(t, f, pos, vel, cfg)
    assert out["V_peak_slope"] == pytest.approx(2.0, rel=REL)
    # V_ss: t >= .3 * 3 = .9 -> V = 3, 5: mean 4, max 5
    assert out["V_ss_mean"] == pytest.approx(4.0, rel=REL)
    assert out["V_ss_max"] == pytest.approx(5.0, rel=REL)
    # all forces equal -> J_imb = 0 everywhere; peaks 0, not normalised (mean 0)
    assert out["J_imb_mean"] == 0.0
    assert out["J_imb_peaks_norm"] == [0.0, 0.0, 0.0]


def test_control_metrics_window_starting_late():
    t, f, pos, vel = _control_trace()
    cfg = _four_segment_cfg(**{"metrics.window_start_s": 1.0})
    assert cfg.window_s == (1.0, 4.0)
    out = control_metrics(t, f, pos, vel, cfg)
    # window [1, 4): k = 2..7. J_imb mean = (4 + 2 + 5 + 0 + 10 + 8) / 6 = 29 / 6
    assert out["J_imb_mean"] == pytest.approx(29.0 / 6.0, rel=REL)
    # segment 0 has no sample in the window -> nan; peaks 4, 5, 10, mean 19 / 3
    peaks = out["J_imb_peaks"]
    assert math.isnan(peaks[0])
    assert peaks[1:] == pytest.approx([4.0, 5.0, 10.0], rel=REL)
    assert out["J_imb_peak_mean"] == pytest.approx(19.0 / 3.0, rel=REL)
    # normalised: 4 / (19/3) = 12/19, 15/19, 30/19
    norm = out["J_imb_peaks_norm"]
    assert math.isnan(norm[0])
    assert norm[1:] == pytest.approx([12.0 / 19.0, 15.0 / 19.0, 30.0 / 19.0], rel=REL)
    # V_ss: t >= 1 + .3 * (4 - 1) = 1.9 -> k = 4..7: V = 2, 1, 5, 3 -> mean 11 / 4, max 5
    assert out["V_ss_mean"] == pytest.approx(2.75, rel=REL)
    assert out["V_ss_max"] == pytest.approx(5.0, rel=REL)
    # V peaks at segment indices 1, 2, 3: 6, 2, 5; xbar 2, ybar 13/3;
    # Sxy = (-1)(6) + 0 + (1)(5) = -1, Sxx = 2 -> slope -1/2
    assert out["V_peak_slope"] == pytest.approx(-0.5, rel=REL)


def test_control_metrics_slope_over_a_gap():
    # four 1 s segments, segment 1 empty: samples at t = 0, 2, 3 with V = 1 (x0 = (1,0)),
    # 5 (x0 = (1,2)), 7 (x0 = (2,1), v0 = (1,1)) -> peaks [1, nan, 5, 7]
    # least squares against the segment index 0, 2, 3: xbar 5/3, ybar 13/3;
    # Sxy = (-5/3)(-10/3) + (1/3)(2/3) + (4/3)(8/3) = (50 + 2 + 32)/9 = 84/9
    # Sxx = (25 + 1 + 16)/9 = 42/9 -> slope 2 (against 0, 1, 2 it would be 3)
    t = np.array([0.0, 2.0, 3.0])
    pos = np.zeros((3, 2, 2))
    vel = np.zeros((3, 2, 2))
    pos[0, 0] = (1, 0)
    pos[1, 0] = (1, 2)
    pos[2, 0] = (2, 1)
    vel[2, 0] = (1, 1)
    out = control_metrics(t, np.zeros((3, 2, 2)), pos, vel, _four_segment_cfg())
    assert out["V_peak_slope"] == pytest.approx(2.0, rel=REL)
