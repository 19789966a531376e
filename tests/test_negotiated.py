"""The negotiated slot handover (``mac.name = "tdma_negotiated"``): no cost is exactly TDMA;
acquisition times by hand; deferred and dropped packets against the schedule; announcement
airtime; the failure law; compiled against the plain reference loop; bad values."""

import numpy as np
import pytest

from carrynet.cli import main
from carrynet.config import RunConfig
from carrynet.metrics import comm_metrics
from carrynet.net.episode import prepare
from carrynet.net.mac import negotiated
from carrynet.net.mac.negotiated import NegotiatedParams, failed_announcements, handovers
from carrynet.net.mac.tdma import next_slot_ns, to_ns
from carrynet.net.network import simulate_network
from carrynet.net.packets import DROPPED
from carrynet.scenarios import scenario_config

FIELDS = ("gen_time_s", "sender", "tx_time_s", "delay_s", "status", "ts_time_s", "ts_s",
          "dhat_time_s", "dhat_s")  # fmt: skip
MS = 1_000_000


def _neg(name="S2", seed=0, **params):
    ov = {"mac.name": "tdma_negotiated"}
    ov.update({f"mac.params.{k}": v for k, v in params.items() if "." not in k})
    ov.update({k: v for k, v in params.items() if "." in k})
    return scenario_config(name, seed=seed, overrides=ov)


def _same(a, b):
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


@pytest.mark.parametrize("mode, p", [("defer", 0.1), ("drop", 0.9)])
def test_no_handover_cost_is_exactly_tdma(mode, p):
    for seed in range(4):
        tdma = simulate_network(scenario_config("S2", seed=seed))
        cfg = _neg(seed=seed, handover_frames=0, p_collide=p, while_acquiring=mode)
        _same(simulate_network(cfg), tdma)
        assert comm_metrics(tdma, cfg) == comm_metrics(tdma, scenario_config("S2", seed=seed))


def test_acquisition_times_by_hand(monkeypatch):
    # N = 4: T_f = 17 ms; t_rot = 1 s, horizon 5 s; leaders 0 0 1 1 2; two frames needed
    cfg = RunConfig().with_overrides({"mission.n_segments": 1, "mission.segment_s": 5.0,
                                      "leadership.t_rot_s": 1.0})  # fmt: skip
    params = NegotiatedParams(handover_frames=2)
    leaders = np.array([0, 0, 1, 1, 2])
    fails = np.array([7.0, 7.0, 0.0, 3.0, 1.0])  # only epochs 2 and 4 start a handover
    monkeypatch.setattr(negotiated, "failed_announcements", lambda p, s, n: fails)
    ho = handovers(params, cfg, leaders)
    # epoch 2: t_h = 2 s, k0 = ceil(2000 / 17) = 118, 2 + 0 frames: t_acq = 120 * 17 ms
    # epoch 4: t_h = 4 s, k0 = ceil(4000 / 17) = 236, 2 + 1 frames: t_acq = 239 * 17 ms
    np.testing.assert_array_equal(ho.acq_ns, [0, 0, 2040 * MS, 2040 * MS, 4063 * MS])
    assert ho.k0.tolist() == [0, 0, 118, 0, 236]
    assert ho.n_announce.tolist() == [0, 0, 2, 0, 3]
    # 120 failures: (118 + 122) * 17 ms = 4.08 s >= the tenure's end (4 s): never acquired;
    # it announced in the frames starting before 4 s: 118 .. 235
    fails[2] = 120.0
    ho = handovers(params, cfg, leaders)
    assert np.isinf(ho.acq_ns[2:4]).all() and ho.n_announce[2] == 236 - 118


def _acquiring(log, ho, trot_ns):
    """Per packet: the acquisition time of its epoch and whether it came before it."""
    gen_ns = np.rint(log.gen_time_s * 1e9).astype(np.int64)
    acq = ho.acq_ns[np.minimum(gen_ns // trot_ns, ho.acq_ns.size - 1)]
    return gen_ns, acq, gen_ns < acq


@pytest.mark.parametrize("mode", ["defer", "drop"])
def test_packets_before_acquisition_deferred_or_dropped(mode):
    # fixed sampling: the packet times do not depend on the MAC, so every other packet is
    # exactly TDMA's
    ov = {"sampling.policy": "fixed", "leadership.t_rot_s": 2.5}
    for seed in (0, 1):
        cfg = _neg(seed=seed, handover_frames=3, p_collide=0.4, while_acquiring=mode, **ov)
        log = simulate_network(cfg)
        tdma = simulate_network(scenario_config("S2", seed=seed, overrides=ov))
        ho = handovers(cfg.mac.params, cfg, log.leaders)
        gen_ns, acq, waiting = _acquiring(log, ho, to_ns(2.5))
        assert waiting.sum() > 20  # about 2 packets at each of ~30 handovers
        for f in ("tx_time_s", "delay_s", "status"):
            np.testing.assert_array_equal(getattr(log, f)[~waiting], getattr(tdma, f)[~waiting])
        if mode == "drop":
            assert (log.status == DROPPED).tolist() == waiting.tolist()
            continue
        assert not (log.status == DROPPED).any()
        slot, frame = to_ns(cfg.frame.slot_s), to_ns(cfg.frame_s)
        for j in np.flatnonzero(waiting):  # the sender's first slot at or after t_acq
            tx = next_slot_ns(int(acq[j]), int(log.sender[j]), slot, frame)
            assert log.tx_time_s[j] == tx * 1e-9
            assert log.delay_s[j] - tdma.delay_s[j] == pytest.approx(
                log.tx_time_s[j] - tdma.tx_time_s[j], abs=1e-12
            )


def test_never_acquired_drops_every_later_tenure():
    cfg = _neg(seed=2, handover_frames=1, p_collide=1.0)
    log = simulate_network(cfg)
    changes = np.flatnonzero(log.leaders[1:] != log.leaders[:-1])
    t_first = (changes[0] + 1) * cfg.leadership.t_rot_s  # the first change of leader
    assert ((log.status == DROPPED) == (log.gen_time_s >= t_first)).all()


def test_announcements_cost_one_slot_each_to_the_new_leader():
    cfg = _neg(seed=4, handover_frames=2, p_collide=0.3, **{"sampling.policy": "fixed"})
    log = simulate_network(cfg)
    ho = handovers(cfg.mac.params, cfg, log.leaders)
    packets = np.bincount(log.sender[log.status != DROPPED], minlength=4) * 0.004
    ann = np.bincount(log.leaders, weights=ho.n_announce, minlength=4) * 0.004
    assert ho.n_announce.sum() >= 2 * np.count_nonzero(np.diff(log.leaders))
    np.testing.assert_allclose(comm_metrics(log, cfg)["airtime_s"], packets + ann)
    free = cfg.with_overrides({"mac.params.charge_announcements": False})
    np.testing.assert_allclose(comm_metrics(log, free)["airtime_s"], packets)


@pytest.mark.parametrize("h, p", [(1, 0.1), (3, 0.5)])
def test_failures_are_negative_binomial(h, p):
    f = failed_announcements(NegotiatedParams(handover_frames=h, p_collide=p), 7, 20_000)
    mean, var = h * p / (1 - p), h * p / (1 - p) ** 2  # failures before h successes
    assert abs(f.mean() - mean) < 4 * np.sqrt(var / f.size)
    assert abs(f.var() - var) < 0.05 * var


@pytest.mark.parametrize(
    "params",
    [
        {"handover_frames": 2, "p_collide": 0.3, "leadership.t_rot_s": 2.5},
        {"handover_frames": 1, "p_collide": 0.5, "while_acquiring": "drop"},
        {"handover_frames": 5, "clock_sigma_s": 3e-4, "clock_drift_ppm_sigma": 2.0},
    ],
)
def test_compiled_equals_reference(params):
    for seed in (0, 5):
        cfg = _neg(seed=seed, **params)
        assert prepare(cfg).compiled
        _same(simulate_network(cfg), simulate_network(cfg, force_reference=True))


@pytest.mark.parametrize(
    "bad, says",
    [
        ("handover_frames=-1", "mac.params.handover_frames=-1 is out of range"),
        ("p_collide=1.5", "mac.params.p_collide=1.5 is out of range"),
        ("while_acquiring=wait", "mac.params.while_acquiring='wait' is not one of defer, drop"),
        ("clock_sigma_s=-1", "mac.params.clock_sigma_s=-1.0 is out of range"),
    ],
)
def test_bad_values_are_one_line_errors(capsys, bad, says):
    argv = ["run", "S2", "--comm-only", "--set", "mac.name=tdma_negotiated",
            "--set", f"mac.params.{bad}"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and says in err and "(MAC 'tdma_negotiated')" in err
