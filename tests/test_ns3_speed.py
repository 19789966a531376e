"""The ns-3 co-simulation's speed-ups change no outcome: short episodes' packet logs (and the
plant traces they drive) pinned by digests computed with the co-simulation as it was before
them (one ``RunUntil`` and one stderr redirect per 10 ms window, the packet log rebuilt from the
rows every window), on this machine's ns-3 wheel (``ns3==3.44.post0``).

Each digest is the SHA-256 of every array of the packet log (per-packet, per-receiver and the
``T_s``/``D_hat`` series, leaders) and of the trace's values, see :func:`log_digest`. The cases
cover the paths the loop takes: a schedule-led policy under load with the plant moving the
radios (mobility every 100 ms), an event-triggered policy (ns-3 stops at every tick), a
dynamic leadership policy, a larger team, and a comm-only run.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from carrynet.net.ns3 import runtime

needs_ns3 = pytest.mark.skipif(not runtime.installed(), reason='needs pip install -e ".[ns3]"')

#: Load from the first second: 4 interferers offering 4.5 Mbit/s (near saturation) so that
#: losses, lateness and queueing all appear in a few seconds.
BUSY = [{"start_s": 0.0, "interferers": 4, "load_mbps": 4.5, "name": "busy"}]

#: (name, scenario, team size, seconds, overrides, comm_only)
CASES = [
    ("s1-busy-plant", "S1", 4, 4.0, {"network.ns3.phases": BUSY, "seed": 1}, False),
    ("s1-event-plant", "S1", 4, 2.0, {"sampling.policy": "event_triggered"}, False),
    ("s2-airtime-plant", "S2", 4, 2.0, {"leadership.policy": "airtime_deficit"}, False),
    ("s1-n12-plant", "S1", 12, 1.5, {"network.ns3.phases": BUSY}, False),
    ("s1-busy-comm", "S1", 4, 3.0, {"network.ns3.phases": BUSY, "seed": 2}, True),
]

#: The digests of :data:`CASES` before the speed-ups (computed with the co-simulation of
#: commit 5f2ea42, the last before them).
BEFORE = {
    "s1-busy-plant": "a1a31de23bbd4e7ef680a0524b72e48efcf2dc1dc1fbaf9b574fd5f1917f51ad",
    "s1-event-plant": "ce4a8c8352e124295607f92262e8c0bc5c360afc4ccb90e472c7c73d5263f218",
    "s2-airtime-plant": "6819bc33715d92f2785af82ba615a9a633b414b010c73db3db49c5502ac55621",
    "s1-n12-plant": "a99752a1a505a3eb415e9d307b7938296e9d61daf639fe492bd5a60e485093fd",
    "s1-busy-comm": "ae11e3b38861e37710318b2eb493f884f573c9f80904d21b5961b364e6deaddb",
}


#: The packet log's arrays that :func:`log_digest` covers.
FIELDS = ("gen_time_s", "sender", "tx_time_s", "delay_s", "status", "ts_time_s", "ts_s",
          "dhat_time_s", "dhat_s", "leaders", "rx_status", "rx_delay_s")  # fmt: skip


def log_digest(log, trace=None) -> str:
    """SHA-256 over the packet log's arrays (name, dtype, shape and bytes of each) and, when
    given, the trace frame's columns and values."""
    h = hashlib.sha256()
    for name in FIELDS:
        a = np.ascontiguousarray(getattr(log, name))
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    h.update(repr((log.t_rot_s, log.horizon_s)).encode())
    if trace is not None:
        h.update(",".join(map(str, trace.columns)).encode())
        h.update(np.ascontiguousarray(trace.to_numpy(dtype=np.float64)).tobytes())
    return h.hexdigest()


def case_config(scenario: str, n: int, seconds: float, over: dict):
    """One case's configuration (profile ``nominal-ns3``, one segment of ``seconds``)."""
    from carrynet.scenarios import scenario_config

    over = {"network.simulator": "ns3", "mission.n_segments": 1, "mission.segment_s": seconds,
            **over}  # fmt: skip
    return scenario_config(scenario, n_robots=n, profile="nominal-ns3", overrides=over)


def run_case(scenario: str, n: int, seconds: float, over: dict, comm_only: bool) -> str:
    """The digest of one case's run through ``carrynet.run``."""
    import carrynet

    res = carrynet.run(case_config(scenario, n, seconds, over), comm_only=comm_only)
    return log_digest(res.log, None if comm_only else res.trace)


@needs_ns3
@pytest.mark.parametrize(("name", "scenario", "n", "seconds", "over", "comm_only"), CASES)
def test_packet_log_identical_to_before_the_speedup(name, scenario, n, seconds, over, comm_only):
    runtime.load()
    assert run_case(scenario, n, seconds, over, comm_only) == BEFORE[name]


def _plain_digest(cfg) -> str:
    """The digest of ``cfg``'s run through ``cosim``'s plain closed loop over :class:`Ns3Loop`
    (network and plant window by window, commands from the log's tail)."""
    import pandas as pd

    from carrynet.cosim import ClosedLoop, Plants, start_positions_m, trace_columns
    from carrynet.net.episode import prepare
    from carrynet.net.ns3 import Ns3Loop

    loop = Ns3Loop(prepare(cfg), start_positions_m(cfg))
    try:
        res = ClosedLoop(cfg, Plants(1).get(cfg), loop, keep_samples=False).finish()
    finally:
        loop.close()
    return log_digest(res.log, pd.DataFrame(trace_columns(cfg, res)))


@needs_ns3
def test_blocks_follow_an_uneven_mobility_interval():
    """Position updates at least 35 ms apart (not a whole number of 10 ms windows: at the
    window starts 40 ms apart, blocks of 4 windows) and a seed of its own: the blocks and the
    plain windows agree."""
    import carrynet

    runtime.load()
    cfg = case_config("S1", 4, 2.0, {"network.ns3.phases": BUSY, "seed": 5,
                                     "network.ns3.mobility_dt_s": 0.035})  # fmt: skip
    res = carrynet.run(cfg)
    assert log_digest(res.log, res.trace) == _plain_digest(cfg)


@needs_ns3
def test_the_plain_windows_over_the_loop_give_the_same_digest():
    """``cosim``'s plain closed loop (network and plant window by window, commands from the
    log's tail) over today's :class:`Ns3Loop`: the pinned digest too, so the loop's own
    changes (ns-3 run ahead, the log in arrays) and the blocks of windows
    (:func:`plantloop.run_with_plant`) each leave the outcome alone."""
    runtime.load()
    name, scenario, n, seconds, over, _ = CASES[0]
    assert _plain_digest(case_config(scenario, n, seconds, over)) == BEFORE[name]


@needs_ns3
def test_receptions_past_the_write_through_room_keep_the_log():
    """A path an episode never takes: receptions beyond the write-through arrays' room
    (copied out of the helper: here all but the first 5). The comm-only case's pinned digest
    still."""
    from carrynet.cosim import start_positions_m
    from carrynet.net.episode import prepare
    from carrynet.net.ns3 import Ns3Loop

    runtime.load()
    name, scenario, n, seconds, over, comm_only = CASES[4]
    assert comm_only
    cfg = case_config(scenario, n, seconds, over)
    loop = Ns3Loop(prepare(cfg), start_positions_m(cfg))
    room = 5
    loop.rx_packet, loop.rx_robot = loop.rx_packet[:room].copy(), loop.rx_robot[:room].copy()
    loop.rx_ns, loop.rx_d = loop.rx_ns[:room].copy(), loop.rx_d[:room].copy()
    loop.net.SetReceptionsOut(loop.rx_packet, loop.rx_robot, loop.rx_ns, room)
    log = loop.finish()
    assert loop.n_read > room
    assert log_digest(log) == BEFORE[name]


def test_a_full_send_queue_goes_to_ns3_in_order_without_a_run(monkeypatch):
    """The queue of sends between two crossings (at most one in an episode: every generation
    comes after ns-3 ran to it): when full, its sends go to ns-3 in their order with the stop
    at where ns-3 stands (the helper's ``SendAndRun`` then schedules them and does not run),
    and the new send starts the next queue. No ns-3 needed: a stand-in records the calls."""
    from types import SimpleNamespace

    from carrynet.net.ns3 import loop as ns3_loop

    monkeypatch.setattr(ns3_loop, "_SENDS", 2)
    calls = []
    fake = SimpleNamespace(n_sends=0, _sends=np.zeros((2, 3), np.int64), ns3_ns=500)
    fake.net = SimpleNamespace(
        SendAndRun=lambda k, t: calls.append((k, t, fake._sends[:k].tolist())) or 0
    )
    for sender, packet, tx in [(1, 10, 600), (2, 11, 700), (3, 12, 800)]:
        ns3_loop.Ns3Loop._queue_send(fake, sender, packet, tx)
    assert calls == [(2, 500, [[1, 10, 600], [2, 11, 700]])]
    assert fake.n_sends == 1 and fake._sends[0].tolist() == [3, 12, 800]


if __name__ == "__main__":  # print the digests of this tree's co-simulation
    for case in CASES:
        print(f'    "{case[0]}": "{run_case(*case[1:])}",', flush=True)


# ---- the compiled parts against their plain references (no ns-3 needed) -------------------
def _random_log(rng, n_packets: int, n: int, d_max_s: float):
    """A per-receiver log of ``n_packets`` every 20-80 ms, delays up to 1.3 d_max (some near
    d_max: the window's tail cut matters), every status, a leader change per second."""
    from carrynet.net.packets import DELIVERED, DROPPED, ERASED, LATE, SENDER, PacketLog

    gen_ns = np.cumsum(rng.integers(20_000_000, 80_000_000, n_packets))
    gen = gen_ns * 1e-9
    leaders = rng.integers(0, n, int(gen[-1]) + 2)
    sender = leaders[np.floor(gen).astype(np.int64)]
    rx_ns = gen_ns[:, None] + rng.integers(100_000, int(1.3e9 * d_max_s), (n_packets, n))
    near = rng.random((n_packets, n)) < 0.5  # half of them within 2 ms of d_max
    d_max_ns = int(1e9 * d_max_s)
    close = rng.integers(d_max_ns - 2_000_000, d_max_ns + 1, (n_packets, n))
    rx_ns[near] = (gen_ns[:, None] + close)[near]
    rx_delay = (rx_ns - gen_ns[:, None]) * 1e-9
    rx_status = np.where(rx_delay > d_max_s, LATE, DELIVERED).astype(np.int8)
    lost = rng.random((n_packets, n)) < 0.2
    rx_status[lost], rx_delay[lost] = ERASED, np.nan
    release = np.where(rng.random(n_packets) < 0.05, DROPPED, DELIVERED).astype(np.int8)
    rx_status[release == DROPPED], rx_delay[release == DROPPED] = DROPPED, np.nan
    rx_status[np.arange(n_packets), sender] = SENDER
    rx_delay[np.arange(n_packets), sender] = np.nan
    log = PacketLog(gen_time_s=gen, sender=sender, tx_time_s=gen, delay_s=gen, status=release,
                    ts_time_s=np.zeros(1), ts_s=np.zeros(1), dhat_time_s=np.zeros(0),
                    dhat_s=np.zeros(0), leaders=leaders, t_rot_s=1.0, horizon_s=gen[-1],
                    rx_status=rx_status, rx_delay_s=rx_delay)  # fmt: skip
    return log, gen_ns


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_window_commands_equal_robot_commands_window_by_window(seed):
    """The incremental commands (:func:`plantloop.window_commands`) against
    ``cosim.robot_commands`` on each window's tail of the log (packets from ``t0 - d_max``
    on) with the newest generations carried, as the plain closed loop computes them."""
    from carrynet.cosim import newest_generation_s, robot_commands
    from carrynet.mission import DIRECTIONS
    from carrynet.net.mac.tdma import to_ns
    from carrynet.net.ns3.plantloop import Availability, window_commands
    from carrynet.net.packets import DELIVERED, DROPPED
    from carrynet.scenarios import scenario_config

    rng = np.random.default_rng(seed)
    n, dt, stride = 4, 1e-3, 10
    cfg = scenario_config("S1", n_robots=n, overrides={"mission.segment_s": 1.5})
    d_max_s = cfg.channel.d_max_s
    log, gen_ns = _random_log(rng, 120, n, d_max_s)
    av = Availability(8, n)  # grows as entries come
    for j in range(log.n_packets):
        if log.status[j] != DROPPED:
            av.add(log.gen_time_s[j], log.sender[j], log.gen_time_s[j], j)
        ok = log.rx_status[j] == DELIVERED
        av.add(log.gen_time_s[j] + log.rx_delay_s[j, ok], np.flatnonzero(ok),
               np.full(ok.sum(), log.gen_time_s[j]), j)  # fmt: skip
    n_steps = int(log.gen_time_s[-1] / dt) - 200
    newest, first, dropped = np.full(n, -np.inf), 0, 0
    for k0 in range(0, n_steps, stride):
        k1 = min(n_steps, k0 + stride)
        t_win = np.arange(k0, k1) * dt
        cut = to_ns(k0 * dt) - to_ns(d_max_s) - 1
        first = int(np.searchsorted(gen_ns, cut))
        tail = _tail(log, first)
        u_ref, age_ref = robot_commands(tail, cfg, t_win, newest)
        for i in range(n):
            newest[i] = max(newest[i], newest_generation_s(tail, i, t_win[-1:])[0])
        u, age = np.zeros((k1 - k0, n, 2)), np.zeros((k1 - k0, n))
        dropped += int(np.sum(av.packet[: av.count] < first))  # the tail cut's packets
        av.count = window_commands(t_win, first, av.t_s, av.robot, av.gen_s, av.packet,
                                   av.count, av.newest_s, log.leaders, log.t_rot_s,
                                   cfg.mission.segment_s, cfg.mission.n_segments,
                                   DIRECTIONS, u, age)  # fmt: skip
        np.testing.assert_array_equal(u, u_ref)
        np.testing.assert_array_equal(age, age_ref)
    assert dropped > 0 and np.isfinite(newest).all()


def _tail(log, first: int):
    """``log``'s packets from ``first`` on (the per-packet and per-receiver arrays)."""
    from dataclasses import replace

    per_packet = ("gen_time_s", "sender", "tx_time_s", "delay_s", "status", "rx_status",
                  "rx_delay_s")  # fmt: skip
    return replace(log, **{f: getattr(log, f)[first:] for f in per_packet})


@pytest.mark.parametrize("seed", [0, 1])
def test_tail_outcomes_equal_summarize_receivers(seed):
    """The compiled per-packet outcomes (:func:`loop.tail_outcomes`) against the numpy
    reference (:func:`loop.summarize_receivers`), with receptions after the sync time back to
    in flight, and the PHY start after it to nan."""
    from carrynet.net.ns3.loop import summarize_receivers, tail_outcomes
    from carrynet.net.packets import ERASED

    rng = np.random.default_rng(seed)
    log, gen_ns = _random_log(rng, 200, 5, 0.15)
    rx_ns = gen_ns[:, None] + np.rint(np.nan_to_num(log.rx_delay_s) * 1e9)
    rx_time = np.where(np.isnan(log.rx_delay_s), -1, rx_ns).astype(np.int64)
    on_air = gen_ns + rng.integers(0, 5_000_000, gen_ns.size)
    on_air[log.status == 3] = -1
    first, n = 30, 170
    sync = int(gen_ns[150])
    st, dl, status, delay, tx = tail_outcomes(log.rx_status, log.rx_delay_s, rx_time,
                                              log.status, on_air, first, n, sync)  # fmt: skip
    want_st, want_dl = log.rx_status[first:n].copy(), log.rx_delay_s[first:n].copy()
    late = rx_time[first:n] > sync
    assert late.any() and (~late & (want_st != ERASED)).any()
    want_st[late], want_dl[late] = ERASED, np.nan
    want_status, want_delay = summarize_receivers(want_st, want_dl, log.status[first:n])
    np.testing.assert_array_equal(st, want_st)
    np.testing.assert_array_equal(dl, want_dl)
    np.testing.assert_array_equal(status, want_status)
    np.testing.assert_array_equal(delay, want_delay)
    a = on_air[first:n]
    np.testing.assert_array_equal(tx, np.where((a >= 0) & (a <= sync), a * 1e-9, np.nan))


@pytest.mark.parametrize("seed", [0, 1])
def test_take_receptions_equals_the_numpy_form(seed):
    """The compiled receptions (:func:`receive.take_receptions`) against the numpy form it
    replaced (:func:`receive.take_receptions_plain`): the same per-receiver arrays, delays and
    availability entries, in the same order, with receptions on both sides of ``d_max``."""
    from carrynet.net.ns3.plantloop import Availability
    from carrynet.net.ns3.receive import take_receptions, take_receptions_plain
    from carrynet.net.packets import ERASED, LATE

    rng = np.random.default_rng(seed)
    n_packets, n, d_max_s = 50, 4, 0.15
    gen_ns = np.cumsum(rng.integers(20_000_000, 80_000_000, n_packets))
    pairs = rng.permutation(n_packets * n)[:120]  # distinct (packet, robot)
    packet, robot = pairs // n, pairs % n
    t_ns = gen_ns[packet] + rng.integers(100_000, int(1.3e9 * d_max_s), packet.size)
    order = np.argsort(t_ns, kind="stable")  # ns-3 records in time order
    packet, robot, t_ns = packet[order], robot[order], t_ns[order]
    want = [np.full((n_packets, n), np.nan), np.full((n_packets, n), ERASED, np.int8),
            np.full((n_packets, n), -1, np.int64)]  # fmt: skip
    got = [a.copy() for a in want]
    d_want, entries = take_receptions_plain(packet, robot, t_ns, gen_ns, d_max_s, *want)
    av, d_got = Availability(8, n), np.zeros(packet.size)
    av.add_one(0.5, 1, 0.25, 7)  # an entry before: kept in front
    av.reserve(packet.size)
    av.count = take_receptions(packet, robot, t_ns, gen_ns, d_max_s, *got, d_got, av.t_s,
                               av.robot, av.gen_s, av.packet, av.count)  # fmt: skip
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(d_got, d_want)
    assert (want[1] == LATE).any() and av.count == 1 + entries[0].size < 1 + packet.size
    for a, b in zip((av.t_s, av.robot, av.gen_s, av.packet), entries, strict=True):
        np.testing.assert_array_equal(a[1 : av.count], b)
    assert (av.t_s[0], av.robot[0], av.gen_s[0], av.packet[0]) == (0.5, 1, 0.25, 7)
