"""The co-simulation coupling ([A4], [A12]) and full runs with the MuJoCo plant."""

import numpy as np
import pytest

import carrynet
import carrynet.errors
from carrynet.config import RunConfig
from carrynet.cosim import robot_commands
from carrynet.net.packets import PacketLog

D, E, L = 0, 1, 2  # delivered, erased, late


def _log(gen, delay, status, sender, leaders=(0,), t_rot=100.0):
    gen = np.array(gen, float)
    return PacketLog(
        gen_time_s=gen,
        sender=np.array(sender),
        tx_time_s=gen,
        delay_s=np.array(delay, float),
        status=np.array(status, np.int8),
        ts_time_s=np.zeros(1),
        ts_s=np.full(1, 0.06),
        dhat_time_s=np.zeros(0),
        dhat_s=np.zeros(0),
        leaders=np.array(leaders),
        t_rot_s=t_rot,
        horizon_s=20.0,
    )


def test_follower_holds_stale_command_while_packets_are_lost():
    cfg = RunConfig(n_robots=2).with_overrides({"mission.n_segments": 2})
    # leader 0; segment 0 (u=(1,0)) ends at 10 s, segment 1 commands (0,1)
    log = _log(
        gen=[9.99, 10.05, 10.08, 10.11],
        delay=[0.03, 0.02, 0.12, 0.04],
        status=[D, E, D, D],
        sender=[0, 0, 0, 0],
    )
    t = np.array([0.0, 10.0, 10.01, 10.02, 10.10, 10.149, 10.15, 10.19, 10.20, 12.0])
    u, age = robot_commands(log, cfg, t)
    # leader: always the current u_d
    np.testing.assert_array_equal(u[:, 0], [[1, 0]] + [[0, 1]] * 9)
    # follower: nothing before the first arrival (10.02); then the 9.99 packet's (1,0), stale
    # through the segment change because 10.05 is erased and 10.08 is still in flight;
    # 10.11 arrives at 10.15 -> (0,1); 10.08 arrives at 10.20 but is older: ignored
    np.testing.assert_array_equal(
        u[:, 1], [[0, 0], [0, 0], [0, 0], [1, 0], [1, 0], [1, 0], [0, 1], [0, 1], [0, 1], [0, 1]]
    )
    assert age[3, 1] == pytest.approx(10.02 - 9.99)
    assert age[8, 1] == pytest.approx(10.20 - 10.11)  # still the 10.11 packet
    assert np.all(age[:, 0] == 0)


def test_former_leader_keeps_its_own_newest_packet():
    cfg = RunConfig(n_robots=2).with_overrides({"mission.n_segments": 2})
    # robot 0 leads [0, 10), robot 1 leads [10, 20); robot 0's last own packet at 9.99,
    # all later packets from robot 1 are lost
    log = _log(
        gen=[9.99, 10.02, 10.05],
        delay=[0.2, 0.02, 0.02],
        status=[L, E, E],
        sender=[0, 1, 1],
        leaders=(0, 1),
        t_rot=10.0,
    )
    u, _ = robot_commands(log, cfg, np.array([10.5]))
    np.testing.assert_array_equal(u[0], [[1, 0], [0, 1]])  # own 9.99 packet; leader current


@pytest.fixture(scope="module")
def short_runs():
    ov = {"mission.n_segments": 4}  # 40 s: x, y, -x, -y
    return {s: carrynet.run(s, seed=2, overrides=ov) for s in ("S0", "S1", "S2", "Baseline")}


def test_formation_bounded_and_payload_follows_the_square(short_runs):
    for name, res in short_runs.items():
        tr = res.trace
        err = max(
            np.hypot(tr[f"r{i}_x_m"] - tr["payload_x_m"], tr[f"r{i}_y_m"] - tr["payload_y_m"]).max()
            for i in range(4)
        )
        # robots stay at their corners: |x_i - p_b| = 0.5657 m up to a few mm
        assert err < 0.5657 + 0.01, name
        assert res.summary["V_ss_max"] < 0.05, name
        # at the end of each segment the payload cruises at 0.5 m/s along u_d (drag [A3]:
        # 120 N / (6 N s/(m kg) * 40 kg) = 0.5 m/s)
        for k, (ux, uy) in enumerate([(1, 0), (0, 1), (-1, 0), (0, -1)]):
            row = tr[np.isclose(tr["time_s"], 10 * k + 9.5)].iloc[0]
            assert row["payload_vx_m_s"] * ux + row["payload_vy_m_s"] * uy == pytest.approx(
                0.5, abs=0.02
            ), (name, k)


def test_same_seed_identical_full_summary(short_runs):
    again = carrynet.run("S2", seed=2, overrides={"mission.n_segments": 4})
    a = {k: v for k, v in short_runs["S2"].summary.items() if k != "wall_s"}
    b = {k: v for k, v in again.summary.items() if k != "wall_s"}
    assert a == b
    assert again.trace.equals(short_runs["S2"].trace)


def test_metrics_recomputed_offline_from_the_trace(short_runs):
    # the trace holds what V and J_imb need: payload pose and velocity, robot positions,
    # velocities and forces; recompute both from it and compare with the run's summary
    from carrynet.physics.model import geometry

    res = short_runs["S1"]
    tr, cfg = res.trace, res.config
    geo = geometry(cfg.plant, cfg.n_robots)
    psi, w = tr["payload_yaw_rad"].to_numpy(), tr["payload_wz_rad_s"].to_numpy()
    v = np.zeros(len(tr))
    forces = np.zeros((len(tr), cfg.n_robots, 2))
    for i, (rx, ry) in enumerate(geo.attach_b_m):
        ax, ay = np.cos(psi) * rx - np.sin(psi) * ry, np.sin(psi) * rx + np.cos(psi) * ry
        ex = tr[f"r{i}_x_m"] - (tr["payload_x_m"] + ax)
        ey = tr[f"r{i}_y_m"] - (tr["payload_y_m"] + ay)
        evx = tr[f"r{i}_vx_m_s"] - (tr["payload_vx_m_s"] - w * ay)  # v_att = v_b + w z x R r
        evy = tr[f"r{i}_vy_m_s"] - (tr["payload_vy_m_s"] + w * ax)
        v += ex**2 + ey**2 + evx**2 + evy**2
        forces[:, i] = tr[[f"r{i}_fx_n", f"r{i}_fy_n"]].to_numpy()
    np.testing.assert_allclose(v, tr["V"], rtol=1e-9, atol=1e-15)
    ss = tr["time_s"] >= 0.3 * cfg.horizon_s  # V_ss after the first 30 % of the window
    assert v[ss].mean() == pytest.approx(res.summary["V_ss_mean"], rel=1e-9)
    dev = forces - forces.mean(axis=1, keepdims=True)
    j_imb = (dev**2).sum(axis=(1, 2))
    assert j_imb.mean() == pytest.approx(res.summary["J_imb_mean"], rel=1e-12)
    assert res.summary["sim_time_s"] == 40.0 and len(res.summary["J_imb_peaks"]) == 4


def test_run_applies_seed_profile_and_team_size_to_a_config():
    cfg = carrynet.scenario_config("S2")
    res = carrynet.run(cfg, seed=3, profile="harsh", n_robots=8, comm_only=True)
    assert (res.config.seed, res.config.channel.profile, res.config.n_robots) == (3, "harsh", 8)
    assert res.summary["n_robots"] == 8 and len(res.summary["airtime_s"]) == 8
    with pytest.raises(carrynet.errors.ConfigError, match="config_file applies to a scenario"):
        carrynet.run(cfg, config_file="x.toml")
