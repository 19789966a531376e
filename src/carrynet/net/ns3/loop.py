"""The episode driver: the plain reference loop (:class:`~carrynet.net.reference.ReferenceLoop`)
with its channel replaced by ns-3.

A packet is generated as today (sampling policy, leader, period); its MAC's ns-3 form
(``ns3_release``) gives the time the application hands it to 802.11; ns-3 carries it to every
other robot, or not. Before the loop processes its events up to a time ``t`` (a controller tick
or the next generation), ns-3 runs up to ``t`` and each reception it recorded becomes an arrival
event at its own time, so that ``D_hat`` is updated at each (packet, receiver) arrival, in time
order with the ticks, exactly as in the parametric loop. Running ns-3 up to ``t`` is safe: no
packet not yet generated can be on the air before ``t``. For a policy that may ask a tick to
send now, ns-3 stops at every tick.

Robot positions go to ns-3 when a window starts (:meth:`Ns3Loop.advance` with the plant), at
most ``network.ns3.mobility_dt_s`` apart; comm-only runs keep the start positions.

Speed (docs/ns3.md, "Speed"), with the outcome of the plain scheme above unchanged: ns-3 runs
*ahead* of the loop, up to the next time Python must act on it (the next generation, a
triggering policy's next tick, the earliest next position update, the horizon), so that the
plant's 10 ms windows in between cross into ns-3 not at all; :attr:`Ns3Loop.sync_ns` keeps the
time the plain scheme would have run ns-3 to, at which positions are set and up to which
:meth:`Ns3Loop.log` shows receptions (later ones still count as in flight). A crossing is one
call, the helper's ``SendAndRun``: it schedules the sends queued since the last one (ns-3
schedules nothing in between, so the order of its events is that of sending at once), runs,
and returns the reception count; the helper writes the receptions through into this loop's
numpy arrays, taken in one compiled pass (:mod:`carrynet.net.ns3.receive`). fd 2 is pointed to
the log inside the helper's run; the packet log is kept in preallocated arrays and a window's
tail is summarised in one compiled call (:func:`tail_outcomes`).
"""

from __future__ import annotations

import heapq
import math
from typing import Any

import numpy as np

from carrynet.errors import CarrynetError, SimulationError
from carrynet.net.episode import Episode
from carrynet.net.lazyjit import njit
from carrynet.net.mac.tdma import to_ns
from carrynet.net.ns3 import runtime, topology
from carrynet.net.ns3.plantloop import Availability
from carrynet.net.ns3.receive import take_receptions
from carrynet.net.packets import DELIVERED, DROPPED, ERASED, LATE, SENDER, PacketLog, TxContext
from carrynet.net.reference import ARRIVAL, ReferenceLoop

#: After the horizon ns-3 runs this much longer (or 2 d_max if longer) for the packets still
#: in flight; a packet that has not arrived by then counts as erased at that receiver.
TAIL_S = 1.0
_READ = 4096
#: Sends queued between two crossings before they are handed to ns-3 without a run.
_SENDS = 64


class Ns3Loop(ReferenceLoop):
    """One episode over ns-3. ``positions_m``: ``(N, 2)`` robot positions at the start."""

    def __init__(self, ep: Episode, positions_m: np.ndarray) -> None:
        super().__init__(ep)
        self.net: Any = None
        self._log: Any = None
        self._locked = False
        self.log_file = runtime.log_path()
        self.cppyy = runtime.load()
        runtime.EPISODE_LOCK.acquire()
        self._locked = True
        try:
            cfg = ep.cfg
            n, cap = cfg.n_robots, ep.capacity
            self.rx_delay = np.full((cap, n), np.nan)
            self.rx_status = np.full((cap, n), ERASED, dtype=np.int8)
            self.rx_time_ns = np.full((cap, n), -1, dtype=np.int64)  # -1: not received
            self.gen_ns = np.zeros(cap, dtype=np.int64)
            self.sender = np.zeros(cap, dtype=np.int64)
            self.release_status = np.zeros(cap, dtype=np.int8)
            self.on_air_ns = np.full(cap, -1, dtype=np.int64)  # written by the helper
            self.n_read = 0
            self.mob_dt_ns = to_ns(cfg.network.ns3.mobility_dt_s)
            self.last_move_ns = 0
            self.sync_ns = 0  # where the plain scheme's ns-3 would stand now
            self.ns3_ns = 0  # where ns-3 stands
            self.d_max_s = cfg.channel.d_max_s
            self.available = Availability(cap * n, n)  # what each robot can use, not yet used
            self._buf = [np.zeros(_READ, dtype=np.int64) for _ in range(3)]
            # the receptions, written through by the helper (packet, robot, time ns), and
            # their delays: every robot receives a packet at most once
            room = cap * n
            self.rx_packet, self.rx_robot, self.rx_ns = (np.zeros(room, np.int64)
                                                         for _ in range(3))  # fmt: skip
            self.rx_d = np.zeros(room)
            # the sends generated since the last crossing: (sender, packet, tx ns), handed to
            # ns-3 by the next SendAndRun in their order (ns-3 schedules nothing in between)
            self._sends = np.zeros((_SENDS, 3), dtype=np.int64)
            self.n_sends = 0
            self._xy = np.zeros(2 * n)
            self._log = open(self.log_file, "ab")  # noqa: SIM115 - closed in close()
            with runtime.stderr_to_log(self._log):
                self.net = topology.build(self.cppyy, cfg, np.asarray(positions_m, float), cap)
            self.net.SetLogFd(self._log.fileno())
            self.net.SetOnAirOut(self.on_air_ns)
            self.net.SetReceptionsOut(self.rx_packet, self.rx_robot, self.rx_ns, room)
            self.net.SetSendsIn(self._sends)
        except Exception as exc:  # a C++ exception from the helper or ns-3
            self.close()
            if isinstance(exc, CarrynetError):
                raise
            raise self._failure(exc) from None

    # ---- ns-3 ------------------------------------------------------------------------------
    def _failure(self, exc: BaseException) -> runtime.Ns3Failure:
        t = self.net.NowNs() * 1e-9 if self.net is not None else 0.0
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return runtime.Ns3Failure(f"ns-3 failed at t={t:.3f} s ({msg}); its log: {self.log_file}")

    def _run_ns3(self, t_ns: int) -> None:
        """Run ns-3 up to ``t_ns`` (fd 2 to the log meanwhile, in the helper), the sends queued
        since the last run scheduled first in the same call, and turn its new receptions into
        arrival events."""
        t_ns = int(t_ns)
        if t_ns <= self.ns3_ns:
            return
        try:
            total = int(self.net.SendAndRun(self.n_sends, t_ns))
            self.n_sends = 0
            self.ns3_ns = t_ns
        except SimulationError:
            raise
        except Exception as exc:
            raise self._failure(exc) from None
        if total > self.n_read:
            self._take(total)

    def _queue_send(self, sender: int, packet: int, tx_ns: int) -> None:
        """``ScheduleSend(sender, packet, tx_ns)`` at the next crossing (at once when the
        queue is full: ns-3 has not moved since, so the order of its events is the same)."""
        if self.n_sends == _SENDS:
            try:
                self.net.SendAndRun(self.n_sends, self.ns3_ns)  # schedules only: no run
            except Exception as exc:
                raise self._failure(exc) from None
            self.n_sends = 0
        row = self._sends[self.n_sends]
        row[0], row[1], row[2] = sender, packet, tx_ns
        self.n_sends += 1

    def _take(self, total: int) -> None:
        """Receptions ``n_read..total`` (the helper's write-through arrays, beyond their room
        copied out of the helper) to the per-receiver arrays and arrival events."""
        k0, k1 = self.n_read, min(total, self.rx_packet.size)
        if k1 > k0:
            self._receive(self.rx_packet[k0:k1], self.rx_robot[k0:k1], self.rx_ns[k0:k1],
                          self.rx_d[k0:k1])  # fmt: skip
        self.n_read = max(k0, k1)
        pk, rb, tn = self._buf
        while self.n_read < total:  # never in practice: a robot receives a packet once
            k = int(self.net.CopyReceptions(self.n_read, pk, rb, tn, _READ))
            self.n_read += k
            self._receive(pk[:k].copy(), rb[:k].copy(), tn[:k].copy(), np.zeros(k))

    def _receive(self, packet: np.ndarray, robot: np.ndarray, t_ns: np.ndarray,
                 d_out: np.ndarray) -> None:  # fmt: skip
        """Receptions ``(K,)`` into the per-receiver arrays (a delivered one available to its
        robot from its arrival on) and the event heap; ``d_out (K,)`` gets their delays."""
        av = self.available
        av.reserve(packet.size)
        av.count = take_receptions(packet, robot, t_ns, self.gen_ns, self.d_max_s,
                                   self.rx_delay, self.rx_status, self.rx_time_ns, d_out,
                                   av.t_s, av.robot, av.gen_s, av.packet, av.count)  # fmt: skip
        push, events = heapq.heappush, self.events
        for j, t, dj in zip(packet.tolist(), t_ns.tolist(), d_out.tolist(), strict=True):
            push(events, (t * 1e-9, ARRIVAL, j, dj))

    def _ahead_ns(self) -> int:
        """How far ns-3 may run before Python must act on it: not past the next generation
        (its send is scheduled then), a triggering policy's next tick (it may send at it),
        the earliest next position update (``last_move + mobility_dt``: positions are set
        at the plain scheme's time, which ns-3 must not have passed) nor the horizon."""
        bound = min(self.t_ns, self.last_move_ns + self.mob_dt_ns, self.horizon_ns)
        if self.triggers and self.next_tick_ns is not None:
            bound = min(bound, self.next_tick_ns)
        return bound

    def _reach(self, stop_ns: int) -> None:
        """Make every reception up to ``stop_ns`` an event: ns-3 runs to ``stop_ns`` or, when
        it must run at all, on to :meth:`_ahead_ns`."""
        self.sync_ns = max(self.sync_ns, stop_ns)
        if self.ns3_ns < stop_ns:
            self._run_ns3(max(stop_ns, self._ahead_ns()))

    def _process_until(self, limit_ns: int) -> None:
        while True:
            stop = limit_ns
            if self.triggers and self.next_tick_ns is not None:
                stop = min(stop, self.next_tick_ns)
            self._reach(stop)
            t_before = self.t_ns
            super()._process_until(stop)
            if stop >= limit_ns or self.t_ns != t_before:
                return

    # ---- packets ---------------------------------------------------------------------------
    def _generate(self) -> None:
        """Today's generation (leader, handover, period) with the channel left to ns-3."""
        ep, cfg, j, t_ns = self.ep, self.ep.cfg, self.j, self.t_ns
        if j >= ep.capacity:
            raise SimulationError(
                f"{ep.sampling.part.label} sent more packets than its min_period_s allows"
            )
        t_s = t_ns * 1e-9
        lead = self._leader(t_ns)
        if self.handover != "shared" and lead != self.holder:  # on leader change
            self._hand_over(lead, t_s)
        ctx = TxContext(t_ns, lead, j, self.period_s, cfg.n_robots, self.slot_ns,
                        self.frame_ns, cfg.frame_s)  # fmt: skip
        release_s, status = ep.mac.impl.ns3_release(ctx, ep.mac.consts, ep.mac.draws[j])
        self.gen_ns[j], self.sender[j], self.release_status[j] = t_ns, lead, status
        self.rx_status[j, lead] = SENDER
        if status != DROPPED:  # the sender uses its own packet from its generation on
            self.available.add_one(t_s, lead, t_s, j)
        if status == DELIVERED:
            self._queue_send(lead, j, max(to_ns(release_s), t_ns))
        else:  # never on the air: every receiver misses it
            self.rx_status[j, :] = DROPPED if status == DROPPED else ERASED
            self.rx_status[j, lead] = SENDER
        if self.triggers and self.rows:  # T_s(t) on [t_prev, t_ns): the realised interval
            self.ts_t.append(self.rows[-1][0] * 1e-9)
            self.ts_v.append((t_ns - self.rows[-1][0]) * 1e-9)
        tx = math.nan if status == DROPPED else release_s
        self.rows.append((t_ns, lead, tx, math.nan, int(status)))
        if status != DROPPED and self.window_ns[0] <= t_ns < self.window_ns[1]:
            self.airtime_s[lead] += cfg.frame.slot_s
        self.j += 1
        self.t_ns += self.period_ns

    # ---- driving ---------------------------------------------------------------------------
    def advance(self, t1_ns: int, plant: Any = None) -> None:
        """As :meth:`ReferenceLoop.advance`; a plant view moves the robots in ns-3 first (at
        most every ``mobility_dt_s``; its ``robot_pos_m`` at the window's start)."""
        pos = getattr(plant, "robot_pos_m", None)
        now = self.sync_ns  # where the plain scheme's ns-3 stands (never behind ns-3 here)
        if pos is not None and self.move_due(now):
            self._run_ns3(now)
            self._xy[:] = np.asarray(pos, dtype=np.float64).ravel()
            self.net.SetRobotPositionsFrom(self._xy)
            self.last_move_ns = now
        super().advance(t1_ns, plant)

    def window_sync_ns(self, t_s: float) -> int:
        """Where the plain scheme's ns-3 stands after :meth:`advance` to ``t_s``."""
        return min(to_ns(t_s), self.horizon_ns) - 1

    def move_due(self, sync_ns: int) -> bool:
        """True when :meth:`advance` with the plant would set the positions with the plain
        scheme's ns-3 at ``sync_ns``."""
        return sync_ns - self.last_move_ns >= self.mob_dt_ns or sync_ns == 0

    def log(self, first: int = 0, *, series: bool = True) -> PacketLog:
        """The packet log with the per-receiver outcomes so far: up to :attr:`sync_ns`
        (receptions after it, or still in flight, count as erased until they arrive)."""
        n = self.j
        st, dl, status, delay, tx = tail_outcomes(
            self.rx_status, self.rx_delay, self.rx_time_ns, self.release_status,
            self.on_air_ns, first, n, self.sync_ns,
        )  # fmt: skip
        return PacketLog(
            gen_time_s=self.gen_ns[first:n] * 1e-9, sender=self.sender[first:n].copy(),
            tx_time_s=tx, delay_s=delay, status=status,
            ts_time_s=np.array(self.ts_t if series else self.ts_t[:1]),
            ts_s=np.array(self.ts_v if series else self.ts_v[:1]),
            dhat_time_s=np.array(self.dh_t if series else []),
            dhat_s=np.array(self.dh_v if series else []),
            leaders=self.leaders_so_far(), t_rot_s=self.ep.epoch_s,
            horizon_s=self.ep.cfg.horizon_s, rx_status=st, rx_delay_s=dl,
        )  # fmt: skip

    def first_generated_from(self, t_ns: int, start: int = 0) -> int:
        """Index of the first packet generated at or after ``t_ns`` (from ``start`` on)."""
        return start + int(np.searchsorted(self.gen_ns[start : self.j], t_ns, side="left"))

    def finish(self, plant: Any = None) -> PacketLog:
        """Run to the horizon, then ns-3 on for the packets in flight, and free ns-3."""
        try:
            self.advance(self.horizon_ns, plant)
            self._process_until(self.horizon_ns)
            if self.triggers and self.rows and self.ts_t[-1] < self.rows[-1][0] * 1e-9:
                self.ts_t.append(self.rows[-1][0] * 1e-9)
                self.ts_v.append(self.period_s)
            end_ns = self.horizon_ns + to_ns(max(TAIL_S, 2 * self.d_max_s))
            self.sync_ns = max(self.sync_ns, end_ns)
            self._run_ns3(end_ns)
            return self.log()
        finally:
            self.close()

    def close(self) -> None:
        """Free ns-3's simulation (``Simulator::Destroy``); the process keeps ns-3 loaded."""
        net, self.net = self.net, None
        try:
            if net is not None:
                with runtime.stderr_to_log(self._log):
                    net.Destroy()
        finally:
            if self._log is not None and not self._log.closed:
                self._log.close()
            if self._locked:
                self._locked = False
                runtime.EPISODE_LOCK.release()


def summarize_receivers(
    rx_status: np.ndarray, rx_delay_s: np.ndarray, release_status: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per-packet ``status`` and ``delay_s`` from the per-receiver outcomes ``(P, N)``
    (docs/model.md §5): DROPPED when the MAC never sent it, DELIVERED when every receiver had
    it in time, LATE when every receiver had it but some late, ERASED when some receiver never
    had it; ``delay_s`` the last receiver's delay (nan when none received it)."""
    recv = rx_status != SENDER
    got = recv & ((rx_status == DELIVERED) | (rx_status == LATE))
    all_got = np.all(got | ~recv, axis=1)
    in_time = np.all((rx_status == DELIVERED) | ~recv, axis=1)
    status = np.where(in_time, DELIVERED, np.where(all_got, LATE, ERASED)).astype(np.int8)
    status[release_status == DROPPED] = DROPPED
    d = np.where(got, rx_delay_s, -np.inf).max(axis=1, initial=-np.inf)
    return status, np.where(np.isfinite(d), d, np.nan)


@njit(cache=True)
def tail_outcomes(rx_status, rx_delay_s, rx_time_ns, release_status, on_air_ns, first, n,
                  sync_ns):  # fmt: skip
    """Packets ``first..n``'s outcomes as seen at ``sync_ns``, in one compiled pass: copies
    of ``rx_status`` and ``rx_delay_s`` ``(P, N)`` with the receptions after ``sync_ns``
    back to in flight (ERASED, nan), the per-packet ``status`` and ``delay_s`` of
    :func:`summarize_receivers` on them (the same values, tested), and ``tx_time_s`` (the
    PHY start, nan when not on the air by ``sync_ns``)."""
    p, nr = n - first, rx_status.shape[1]
    st = np.empty((p, nr), dtype=np.int8)
    dl = np.empty((p, nr), dtype=np.float64)
    status = np.empty(p, dtype=np.int8)
    delay = np.empty(p, dtype=np.float64)
    tx = np.empty(p, dtype=np.float64)
    for k in range(p):
        j = first + k
        all_got, in_time, best = True, True, -np.inf
        for i in range(nr):
            s, d = rx_status[j, i], rx_delay_s[j, i]
            if rx_time_ns[j, i] > sync_ns:
                s, d = ERASED, np.nan
            st[k, i], dl[k, i] = s, d
            if s == SENDER:
                continue
            got = (s == DELIVERED) | (s == LATE)
            all_got = all_got and got
            in_time = in_time and s == DELIVERED
            if got and d > best:
                best = d
        status[k] = DELIVERED if in_time else (LATE if all_got else ERASED)
        if release_status[j] == DROPPED:
            status[k] = DROPPED
        delay[k] = best if np.isfinite(best) else np.nan
        a = on_air_ns[j]
        tx[k] = a * 1e-9 if 0 <= a <= sync_ns else np.nan
    return st, dl, status, delay, tx
