"""ns-3 as the network (docs/ns3.md): the 802.11 frame timing checked by hand, deterministic
packet logs, interferers that raise loss and delay, a follower out of range losing what the
others receive, and the configuration's refusals.

ns-3 is loaded once for this module (the ``ns3`` fixture): cling compiles its headers once per
process (~15 s on a quiet machine). The episodes are a few seconds of simulated time each.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pytest

from carrynet.cli import main
from carrynet.config import RunConfig
from carrynet.cosim import robot_commands
from carrynet.errors import ConfigError
from carrynet.net.episode import check_comm_only
from carrynet.net.ns3 import runtime, simulate_ns3
from carrynet.net.packets import DELIVERED, ERASED, SENDER
from carrynet.scenarios import scenario_config

needs_ns3 = pytest.mark.skipif(not runtime.installed(), reason='needs pip install -e ".[ns3]"')
C_M_S = 299_792_458.0
QUIET = [{"start_s": 0.0, "interferers": 0, "load_mbps": 0.0, "name": "quiet"}]


@pytest.fixture(scope="module")
def ns3_stderr():
    """Load ns-3 once with file descriptor 2 captured: what reached the terminal's stderr."""
    with tempfile.TemporaryFile() as cap:
        saved = os.dup(2)
        os.dup2(cap.fileno(), 2)
        try:
            runtime.load()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        cap.seek(0)
        return cap.read().decode(errors="replace")


def _cfg(scenario: str = "S0", n: int = 2, seconds: float = 5.0, **over) -> RunConfig:
    over = {"network.simulator": "ns3", "mission.n_segments": 1, "mission.segment_s": seconds,
            **over}  # fmt: skip
    if "channel.profile" not in over:
        over.setdefault("network.ns3.phases", QUIET)
    return scenario_config(scenario, n_robots=n, overrides=over)


@needs_ns3
def test_import_messages_never_reach_the_terminal(ns3_stderr):
    assert "materialize" not in ns3_stderr
    assert ns3_stderr == ""


@needs_ns3
def test_two_nodes_idle_medium_delay_by_hand(ns3_stderr):
    """Two robots 1 m apart, no interferers, S0 (T_s = 60 ms, TDMA, robot 0 leads), 802.11a
    at 6 Mbit/s, 64-byte payload. Each packet waits for robot 0's slot (frame T_f = 2 * 4 ms
    + 1 ms = 9 ms, slot 0 at k * 9 ms), then 802.11 on an idle medium:

    - DCF, medium idle and backoff counter at 0 when the packet is queued (its post-
      transmission backoff ran out during the 60 ms of silence): ns-3 transmits after
      DIFS = SIFS + 2 slots = 16 + 2 * 9 = 34 us, with no further backoff;
    - PPDU: preamble 16 us + SIGNAL 4 us; PSDU = MAC header 24 + LLC/SNAP 8 + IPv4 20 +
      UDP 8 + payload 64 + FCS 4 = 128 bytes; DATA = SERVICE 16 + 8 * 128 + tail 6 = 1046
      bits at 24 data bits per 4 us OFDM symbol: ceil(1046 / 24) = 44 symbols = 176 us;
      frame = 16 + 4 + 176 = 196 us;
    - propagation 1 m / c = 3.34 ns (ns-3 keeps integer ns: within 1 ns).

    delay = slot wait + 34 us + 196 us + 3.34 ns. The first frame of a device also counts
    down the backoff ns-3 draws at start-up (0-15 slots of 9 us), so packet 0 is checked to
    lie within that range.
    """
    cfg = _cfg("S0", n=2)
    log = simulate_ns3(cfg, np.array([[0.0, 0.0], [1.0, 0.0]]))
    assert np.all(log.rx_status[:, 0] == SENDER)
    assert np.all(log.rx_status[:, 1] == DELIVERED)
    gen_ns = np.rint(log.gen_time_s * 1e9).astype(np.int64)
    frame_ns = 9_000_000
    slot_wait_ns = -(-gen_ns // frame_ns) * frame_ns - gen_ns
    want_ns = slot_wait_ns + 34_000 + 196_000 + 1.0 / C_M_S * 1e9
    got_ns = log.rx_delay_s[:, 1] * 1e9
    assert log.n_packets == 84  # 5 s / 60 ms, rounded up
    np.testing.assert_allclose(got_ns[1:], want_ns[1:], rtol=0, atol=1.0)
    assert want_ns[0] - 1 <= got_ns[0] <= want_ns[0] + 15 * 9_000 + 1
    # the PHY starts each frame DIFS after the slot start
    tx_ns = log.tx_time_s * 1e9
    np.testing.assert_allclose(tx_ns[1:] - gen_ns[1:] - slot_wait_ns[1:], 34_000, atol=1.0)
    assert np.all(log.status == DELIVERED)


def _congested(n_interferers: int, load_mbps: float, seed: int = 0) -> RunConfig:
    """Low-power robots (-20 dBm, 0.8 m apart) beside interferers 2 m away."""
    phases = [{"start_s": 0.0, "interferers": n_interferers, "load_mbps": load_mbps}]
    return _cfg("S0", n=4, seconds=6.0, seed=seed, **{
        "network.ns3.phases": phases, "network.ns3.tx_power_dbm": -20.0,
        "network.ns3.interferer_tx_power_dbm": 0.0, "network.ns3.interferer_radius_m": 2.0,
    })  # fmt: skip


def _team() -> np.ndarray:
    a = 0.4
    return np.array([[a, a], [-a, a], [-a, -a], [a, -a]])


@needs_ns3
def test_interferers_raise_loss_and_delay(ns3_stderr):
    quiet = simulate_ns3(_congested(0, 0.0), _team())
    busy = simulate_ns3(_congested(4, 4.5), _team())

    def loss_delay(log):
        recv = log.rx_status != SENDER
        return np.mean(log.rx_status[recv] != DELIVERED), np.nanmean(log.rx_delay_s[recv])

    l0, d0 = loss_delay(quiet)
    l1, d1 = loss_delay(busy)
    assert l0 == 0.0
    assert l1 > 0.0
    assert d1 > d0 + 2e-4  # at least ~one interferer frame's wait on average


@needs_ns3
def test_same_seed_same_packet_log_whatever_ran_before(ns3_stderr):
    a = simulate_ns3(_congested(4, 4.5, seed=3), _team()).to_frame()
    other = simulate_ns3(_congested(4, 4.5, seed=4), _team()).to_frame()
    b = simulate_ns3(_congested(4, 4.5, seed=3), _team()).to_frame()
    assert a.equals(b)
    assert not a.equals(other)


@needs_ns3
def test_a_follower_out_of_range_loses_what_the_others_receive(ns3_stderr):
    cfg = _cfg("S0", n=4)
    pos = _team()
    pos[3] = (1000.0, 0.0)
    log = simulate_ns3(cfg, pos)
    assert np.all(log.rx_status[:, 3] == ERASED)
    assert np.all(log.rx_status[:, 1:3] == DELIVERED)
    assert np.all(log.status == ERASED)  # some receiver missed every packet
    # each follower applies the commands it received itself: robot 3 never gets one
    t = np.array([1.0, 4.0])
    u, age = robot_commands(log, cfg, t)
    assert np.all(np.isinf(age[:, 3])) and np.all(u[:, 3] == 0)
    assert np.all(np.isfinite(age[:, 1:3])) and np.all(np.abs(u[:, 1:3]).sum(-1) == 1)


@needs_ns3
def test_dhat_is_updated_at_each_reception(ns3_stderr):
    """FF+PI's D_hat takes one EWMA step per (packet, receiver) arrival, in time order."""
    cfg = _cfg("S1", n=4, seconds=3.0, **{"channel.profile": "nominal-ns3"})
    log = simulate_ns3(cfg, _team())
    arrivals = (log.gen_time_s[:, None] + log.rx_delay_s)[log.rx_status != SENDER]
    arrivals = np.sort(arrivals[arrivals <= cfg.horizon_s])
    assert log.dhat_s.size == arrivals.size >= 3 * log.n_packets - 3  # N-1 = 3 receivers each
    np.testing.assert_allclose(log.dhat_time_s, arrivals, rtol=0, atol=1e-9)
    alpha, d = cfg.sampling.alpha_l, np.sort(log.rx_delay_s[log.rx_status != SENDER])
    assert log.dhat_s[0] == pytest.approx(log.rx_delay_s[0, 1])  # the first estimate
    assert 0 < alpha < 1 and np.all((log.dhat_s >= d.min()) & (log.dhat_s <= d.max()))


@pytest.mark.parametrize(
    ("scenario", "over"),
    [("S1", {"sampling.policy": "event_triggered"}), ("S2", {"leadership.policy":
                                                              "airtime_deficit"})],
)  # fmt: skip
@needs_ns3
def test_closed_loop_policies_run_on_ns3_arrivals_with_the_plant(ns3_stderr, scenario, over):
    import carrynet

    res = carrynet.run(
        scenario,
        profile="nominal-ns3",
        overrides={
            "network.simulator": "ns3",
            "mission.n_segments": 1,
            "mission.segment_s": 2.0,
            **over,
        },
    )
    log = res.log
    assert log.per_receiver and res.summary["receptions_delivered"] > 0
    assert res.summary["loss_rate"] == 0.0  # a quiet medium, robots within 1.2 m
    # the plant moved the team: robot 0 has left its start by ~0.5 m/s * 2 s
    assert res.trace["r0_x_m"].iloc[-1] - res.trace["r0_x_m"].iloc[0] > 0.3


@needs_ns3
def test_cli_comm_only_writes_per_receiver_outcomes(ns3_stderr, tmp_path):
    import pandas as pd

    out = tmp_path / "p.parquet"
    status = main(["run", "S1", "--set", "network.simulator=ns3", "--profile", "nominal-ns3",
                   "--comm-only", "--set", "mission.n_segments=1", "--set", "mission.segment_s=3",
                   "--packets", str(out), "--json", str(tmp_path / "s.json")])  # fmt: skip
    assert status == 0
    df = pd.read_parquet(out)
    assert {f"r{i}_status" for i in range(4)} <= set(df.columns)
    assert (df["r0_status"] == "sender").all()  # robot 0 leads S1 and sends every packet
    assert (df["r1_status"] == "delivered").all()


@needs_ns3
def test_corridor_congestion_comes_from_where_the_team_is(ns3_stderr):
    """The corridor's interferers stand beside the route's second leg (x = 6.5 m): a team
    beside them waits longer and loses more than the same team at the start (6.5 m away)."""
    cfg = scenario_config("corridor", overrides={"mission.n_segments": 1,
                                                 "mission.segment_s": 6.0})  # fmt: skip
    near = simulate_ns3(cfg, _team() + np.array([5.0, 2.5]))
    far = simulate_ns3(cfg, _team())

    def loss_delay(log):
        recv = log.rx_status != SENDER
        return np.mean(log.rx_status[recv] != DELIVERED), np.nanmean(log.rx_delay_s[recv])

    (l_near, d_near), (l_far, d_far) = loss_delay(near), loss_delay(far)
    assert l_near > l_far
    assert d_near > d_far


@needs_ns3
def test_ns3_failure_mid_run_is_one_line_exit_1_with_the_log(
    ns3_stderr, monkeypatch, capsys, tmp_path
):
    from carrynet.net.ns3 import topology

    monkeypatch.setenv("CARRYNET_LOG_DIR", str(tmp_path))
    real = topology.build

    class Failing:
        """The built episode, whose simulation fails once it passes 1 s."""

        def __init__(self, ep):
            self.ep = ep

        def __getattr__(self, name):
            return getattr(self.ep, name)

        def SendAndRun(self, n_sends, t_ns):  # noqa: N802 - the C++ name
            if t_ns > 1_000_000_000:
                raise RuntimeError("simulated failure inside ns-3")
            return self.ep.SendAndRun(n_sends, t_ns)

    monkeypatch.setattr(topology, "build", lambda *a: Failing(real(*a)))
    status = main(
        [
            "run",
            "S0",
            "--set",
            "network.simulator=ns3",
            "--profile",
            "nominal-ns3",
            "--comm-only",
            "--set",
            "mission.n_segments=1",
            "--set",
            "mission.segment_s=3",
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 1
    assert len(err) == 1, err
    assert err[0].startswith("carrynet: run failed: ns-3 failed at t=0.9"), err
    assert err[0].endswith(f"its log: {tmp_path / f'ns3-{os.getpid()}.log'}"), err
    # the process can run the next episode (the failed one was destroyed)
    monkeypatch.undo()
    log = simulate_ns3(_cfg("S0", n=2, seconds=1.0), np.array([[0.0, 0.0], [1.0, 0.0]]))
    assert np.all(log.rx_status[:, 1] == DELIVERED)


# ---- configuration (no ns-3 needed) -------------------------------------------------------
def test_parametric_log_shares_one_fate_per_packet():
    import carrynet

    res = carrynet.run("S0", overrides={"mission.n_segments": 1}, comm_only=True)
    log = res.log
    assert log.rx_status is None and not log.per_receiver
    st = log.receiver_status(4)
    assert np.all(st[np.arange(log.n_packets), log.sender] == SENDER)
    others = st[log.sender != 1][:, 1]
    np.testing.assert_array_equal(others, log.status[log.sender != 1])
    assert {"r3_status", "r3_delay_s"} <= set(log.to_frame(4).columns)  # what --packets writes
    assert "r3_status" not in res.packets.columns


@pytest.mark.parametrize(
    ("over", "needle"),
    [
        ({"network.ns3.data_rate_mbps": 7.0}, "network.ns3.data_rate_mbps"),
        ({"network.ns3.standard": "802.11z"}, "network.ns3.standard"),
        ({"network.ns3.tx_power_dbm": 99.0}, "network.ns3.tx_power_dbm"),
        ({"network.ns3.fading": "rician"}, "network.ns3.fading"),
        ({"network.ns3.phases": [{"start_s": 0.0, "interferers": -1}]},
         "network.ns3.phases[0].interferers"),
        ({"network.ns3.phases": [{"start_s": 5.0}]}, "network.ns3.phases[0].start_s"),
        ({"network.ns3.interferer_positions_m": [[1.0]]}, "network.ns3.interferer_positions_m"),
        ({"network.ns3.typo": 1}, "network.ns3.typo"),
        ({"network.simulator": "omnet"}, "network.simulator"),
        ({"mac.name": "tdma_negotiated"}, "no ns-3 form"),
        ({"channel.profile": "harsh"}, "no ns-3 load phases"),
    ],
)  # fmt: skip
def test_invalid_ns3_options_name_the_field(over, needle):
    with pytest.raises(ConfigError, match=needle.replace(".", r"\.").replace("[", r"\[")):
        cfg = scenario_config("S1", profile="nominal-ns3",
                              overrides={"network.simulator": "ns3", **over})  # fmt: skip
        check_comm_only(cfg, True)


def test_an_ns3_profile_needs_ns3():
    with pytest.raises(ConfigError, match="set network.simulator=ns3"):
        check_comm_only(scenario_config("S1", profile="nominal-ns3"), True)


def test_ns3_missing_is_one_line_exit_2_before_work(monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "ns3" else real(name, *a))  # fmt: skip
    status = main(["run", "S1", "--set", "network.simulator=ns3", "--profile", "nominal-ns3",
                   "--comm-only"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1 and 'pip install -e ".[ns3]"' in err[0]


def test_default_network_leaves_the_run_key_alone():
    """The ``network`` section is left out of ``to_dict`` at its default, so the run keys
    (and stores) of every parametric run stay as they were."""
    assert "network" not in RunConfig().to_dict()
    cfg = scenario_config("S1", profile="nominal-ns3", overrides={"network.simulator": "ns3"})
    assert cfg.to_dict()["network"]["simulator"] == "ns3"
