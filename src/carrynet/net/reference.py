"""The plain event loop of the communication layer: readable, open to any part, resumable.

It runs the same model as the compiled kernel (the tests check that they agree packet for
packet), with a heap of events and the parts' Python forms: a part without a compiled form
runs here, and so does a sampling policy that reads the plant, for which the co-simulation
calls :meth:`ReferenceLoop.advance` window by window, handing it the plant's state.

Event order at equal times: arrival, then controller tick, then generation. A policy that
``triggers`` may answer a tick with "send now": the next packet is then generated at the tick
(right after it) instead of at the time its period had set, and the one after it a period
later.

For such a policy the ``T_s`` series is the realised interval between packets (``T_s(t) =
t_{j+1} - t_j`` on ``[t_j, t_{j+1})``, the period in force after the last one), so that
``J_rate`` charges the packets it sent.

With ``leadership.handover`` other than ``shared`` every robot has its own controller state
(sampling state, period, ``D_hat``), as in the kernel: an arrival updates its sender's
``D_hat``, and a new leader's first packet swaps the states (:meth:`ReferenceLoop._hand_over`).
"""

from __future__ import annotations

import heapq
import math
from typing import Any

import numpy as np

from carrynet.errors import SimulationError
from carrynet.net.channel import base_delay_s, phase_index
from carrynet.net.episode import Episode
from carrynet.net.mac.tdma import to_ns
from carrynet.net.packets import DROPPED, ERASED, LATE, PacketLog, TxContext
from carrynet.net.sampling import ewma

#: The kinds of event in :attr:`ReferenceLoop.events` (``(time_s, kind, ...)``): a packet's
#: arrival, the controller's tick; an arrival sorts first at the same time.
ARRIVAL, TICK = 0, 1


class ReferenceLoop:
    """One episode, advanced in windows: ``advance(t1_ns)`` generates every packet due before
    ``t1_ns`` and processes the events up to the last of them; :meth:`finish` processes the
    rest up to the horizon and returns the :class:`PacketLog`."""

    def __init__(self, ep: Episode) -> None:
        self.ep = ep
        cfg = ep.cfg
        self.horizon_ns = to_ns(cfg.horizon_s)
        self.frame_ns, self.slot_ns = to_ns(cfg.frame_s), to_ns(cfg.frame.slot_s)
        self.trot_ns = ep.epoch_ns
        # a dynamic leadership policy fills its own copy of the frames' leaders as it decides
        self.leaders = ep.leaders if ep.leadership is None else ep.leaders.copy()
        self.lead_state = None if ep.leadership is None else ep.leadership.state.copy()
        self.lead_now = cfg.leadership.static_leader
        self.last_epoch = -1
        self.airtime_s = np.zeros(cfg.n_robots)
        self.window_ns = tuple(to_ns(t) for t in cfg.window_s)
        tick_s = ep.tick_s
        self.tick_ns = to_ns(tick_s) if tick_s else None
        self.period_s = ep.initial_period_s
        self.period_ns = to_ns(self.period_s)
        self.ts_t, self.ts_v = [0.0], [self.period_s]
        self.dh_t: list[float] = []
        self.dh_v: list[float] = []
        self.dhat = math.nan
        self.rows: list[tuple[int, int, float, float, int]] = []
        self.events: list[tuple[float, int, int, float]] = []  # (time_s, kind, packet, delay_s)
        self.next_tick_ns = self.tick_ns
        if self.next_tick_ns is not None:
            heapq.heappush(self.events, (self.next_tick_ns * 1e-9, TICK, -1, 0.0))
        self.t_ns = 0
        self.j = 0
        self.sampling_state = ep.sampling.state.copy()
        self.loss_state = ep.loss.state.copy()
        self.plant: Any = None
        self.triggers = bool(getattr(ep.sampling.impl, "triggers", False))
        # per-robot controller states (leadership.handover != "shared"), docs/model.md §3
        self.handover = cfg.leadership.handover
        self.holder = -1  # the robot whose state is live: the leader of the last packet
        n = cfg.n_robots
        self.saved = [(ep.sampling.state.copy(), self.period_s) for _ in range(n)]
        self.dh_all = [math.nan] * n  # D_hat of each robot not leading now

    # ---- handover -------------------------------------------------------------------------
    def _hand_over(self, lead: int, t_s: float) -> None:
        """On a change of leader (not ``shared``): store the outgoing leader's state (sampling
        state, period, D_hat), load the new leader's (``reset``: the initial one) and record
        the new period and D_hat in the series at ``t_s``."""
        if self.holder >= 0:
            ep = self.ep
            self.saved[self.holder] = (self.sampling_state.copy(), self.period_s)
            self.dh_all[self.holder] = self.dhat
            if self.handover == "reset":
                self.saved[lead] = (ep.sampling.state.copy(), ep.initial_period_s)
                self.dh_all[lead] = math.nan
            state, self.period_s = self.saved[lead]
            self.sampling_state = state.copy()
            self.period_ns = to_ns(self.period_s)
            self.dhat = self.dh_all[lead]
            if not self.triggers:  # (a triggering policy's series: its packets' intervals)
                self.ts_t.append(t_s)
                self.ts_v.append(self.period_s)
            self.dh_t.append(t_s)
            self.dh_v.append(self.dhat)
        self.holder = lead

    def _arrive(self, t_ev: float, j: int, d: float) -> None:
        """Packet ``j`` arrives at ``t_ev`` with delay ``d``: it updates D_hat (its sender's
        when the states are per robot)."""
        alpha_l = self.ep.cfg.sampling.alpha_l
        src = self.rows[j][1]
        if self.handover != "shared" and src != self.holder:
            self.dh_all[src] = ewma(self.dh_all[src], d, alpha_l)
            return
        self.dhat = ewma(self.dhat, d, alpha_l)
        self.dh_t.append(t_ev)
        self.dh_v.append(self.dhat)

    # ---- events ---------------------------------------------------------------------------
    def _process_until(self, limit_ns: int) -> None:
        """Process the events at or before ``limit_ns``; stop early after a tick that asks to
        send now (``t_ns`` is then the tick's time)."""
        ep, s = self.ep, self.ep.sampling
        while self.events:
            t_ev, kind, j, d = self.events[0]
            due = t_ev <= limit_ns * 1e-9 if kind == ARRIVAL else self.next_tick_ns <= limit_ns
            if not due:
                return
            heapq.heappop(self.events)
            if kind == ARRIVAL:
                self._arrive(t_ev, j, d)
                continue
            extra = {"plant": self.plant} if ep.reads_plant else {}
            self.period_s = float(
                s.impl.tick(t_ev, self.dhat, self.sampling_state, s.consts, **extra)
            )
            self.period_ns = to_ns(self.period_s)
            if not self.period_ns >= 1:
                raise SimulationError(
                    f"{s.part.label} returned the period {self.period_s!r} s at t={t_ev:.3f} s"
                )
            if not self.triggers:  # a triggering policy's series is its packets' intervals
                self.ts_t.append(t_ev)
                self.ts_v.append(self.period_s)
            tick_ns = self.next_tick_ns
            self.next_tick_ns += self.tick_ns
            heapq.heappush(self.events, (self.next_tick_ns * 1e-9, TICK, -1, 0.0))
            if self.triggers and tick_ns < min(self.t_ns, self.horizon_ns):
                last_s = self.rows[-1][0] * 1e-9 if self.rows else -math.inf
                if s.impl.send_now(t_ev, last_s, self.sampling_state, s.consts, **extra):
                    self.t_ns = tick_ns  # the next packet now, right after this tick
                    return

    def _generate(self) -> None:
        ep, cfg, j, t_ns = self.ep, self.ep.cfg, self.j, self.t_ns
        if j >= ep.capacity:
            raise SimulationError(
                f"{ep.sampling.part.label} sent more packets than its min_period_s allows"
            )
        ph, dr = ep.phases, ep.draws
        t_s = t_ns * 1e-9
        lead = self._leader(t_ns)
        if self.handover != "shared" and lead != self.holder:  # on leader change
            self._hand_over(lead, t_s)
        k = phase_index(t_s, ph.start_s)
        base = base_delay_s(
            dr.exp_std[j], dr.jitter_u[j], ph.exp_mean_s[k], ph.jitter_lo_s[k], ph.jitter_hi_s[k]
        )
        ctx = TxContext(t_ns, lead, j, self.period_s, cfg.n_robots, self.slot_ns,
                        self.frame_ns, cfg.frame_s)  # fmt: skip
        tx, access_s, post_s, status = ep.mac.impl.transmit(ctx, ep.mac.consts, ep.mac.draws[j])
        if status == DROPPED:
            tx, d = math.nan, math.nan
        else:
            d = access_s + base
            d = d + post_s
            lo = ep.loss
            if lo.impl.erased(j, dr.erase_u[j], ph.p_erase[k], self.loss_state, lo.consts,
                              lo.draws[j]):  # fmt: skip
                status = ERASED
            if status != ERASED:
                if d > cfg.channel.d_max_s:
                    status = LATE
                heapq.heappush(self.events, (t_s + d, ARRIVAL, j, d))
        if self.triggers and self.rows:  # T_s(t) on [t_prev, t_ns): the realised interval
            self.ts_t.append(self.rows[-1][0] * 1e-9)
            self.ts_v.append((t_ns - self.rows[-1][0]) * 1e-9)
        self.rows.append((t_ns, lead, tx, d, int(status)))
        if status != DROPPED and self.window_ns[0] <= t_ns < self.window_ns[1]:
            self.airtime_s[lead] += cfg.frame.slot_s
        self.j += 1
        self.t_ns += self.period_ns

    def _leader(self, t_ns: int) -> int:
        """The sender of a packet generated at ``t_ns``: the schedule's entry, or a dynamic
        policy's decision at the first generation of each frame."""
        e = t_ns // self.trot_ns
        if self.lead_state is None:
            return int(self.leaders[min(e, len(self.leaders) - 1)])
        if e > self.last_epoch:
            lp, cfg = self.ep.leadership, self.ep.cfg
            self.leaders[self.last_epoch + 1 : e] = self.lead_now
            lead = lp.impl.decide(e * self.trot_ns * 1e-9, self.lead_now, self.airtime_s,
                                  self.window_ns[0] * 1e-9, self.window_ns[1] * 1e-9,
                                  self.lead_state, lp.consts)  # fmt: skip
            if not 0 <= lead < cfg.n_robots:
                raise SimulationError(
                    f"{lp.part.label}: it returned a leader out of range ({lead!r})"
                )
            self.lead_now = int(lead)
            self.leaders[e] = self.lead_now
            self.last_epoch = e
        return self.lead_now

    # ---- driving --------------------------------------------------------------------------
    def advance(self, t1_ns: int, plant: Any = None) -> None:
        """Generate every packet due before ``min(t1_ns, horizon)`` and process every event
        before it; ``plant`` is what a plant-reading policy sees at the ticks on the way.
        Events are processed in time order whatever the windows, so the result does not
        depend on them."""
        self.plant = plant
        stop = min(t1_ns, self.horizon_ns)
        while True:
            if self.t_ns < stop:
                self._process_until(self.t_ns)  # a tick may move t_ns earlier (send now)
                self._generate()
                continue
            self._process_until(stop - 1)
            if self.t_ns >= stop:  # no tick asked for a packet before stop
                break

    def advance_to_tick(self, plant: Any = None) -> int | None:
        """Advance to the policy's next tick and stop just before it: every packet due before
        the tick generated, every arrival at or before it processed (at equal times an
        arrival comes first), the tick itself not yet run. Returns the tick's time (ns), or
        None (nothing done) when the policy never ticks or its next tick is not before the
        horizon. The tick runs on the next :meth:`advance` past it, for example
        ``advance(t + 1)``: a caller can read the state the tick will see (``dhat``,
        ``rows``) and set the policy's state before it runs. The event order, and so the
        result, is that of an uninterrupted run."""
        t = self.next_tick_ns
        if t is None or t >= self.horizon_ns:
            return None
        self.advance(t, plant)
        limit_s = t * 1e-9
        while self.events and self.events[0][1] == ARRIVAL and self.events[0][0] <= limit_s:
            t_ev, _, j, d = heapq.heappop(self.events)
            self._arrive(t_ev, j, d)
        return t

    def set_leader(self, epoch: int, robot: int) -> None:
        """Make ``robot`` the leader of rotation epoch ``epoch`` (of ``leadership.t_rot_s``),
        replacing the drawn schedule's entry (``ep.leaders``, which the log carries too).
        Only an epoch that no generated packet has used yet may be set: a caller decides the
        schedule epoch by epoch, each before advancing into it. A dynamic leadership policy
        decides itself: its run refuses this."""
        if self.lead_state is not None:
            raise ValueError(f"{self.ep.leadership.part.label} decides during the run")
        leaders = self.leaders
        last = len(leaders) - 1
        if not 0 <= epoch <= last:
            raise ValueError(f"epoch={epoch} is out of range: allowed [0, {last}]")
        n = self.ep.cfg.n_robots
        if not 0 <= robot < n:
            raise ValueError(f"robot={robot} is out of range: allowed [0, {n - 1}]")
        if self.rows and min(self.rows[-1][0] // self.trot_ns, last) >= epoch:
            raise ValueError(f"epoch {epoch} has begun: its packets already have a leader")
        leaders[epoch] = robot

    def rows_from(self, start: int) -> list[tuple[int, int, float, float, int]]:
        """The packet rows ``(gen_ns, sender, tx_s, delay_s, status)`` from ``start`` on."""
        return self.rows[start:]

    def dhat_from(self, start: int) -> tuple[list[float], list[float]]:
        """The ``D_hat`` series points ``(times, values)`` from ``start`` on."""
        return self.dh_t[start:], self.dh_v[start:]

    def first_generated_from(self, t_ns: int, start: int = 0) -> int:
        """Index of the first packet generated at or after ``t_ns`` (searching from
        ``start``; the packet count if none)."""
        rows, k = self.rows, start
        while k < len(rows) and rows[k][0] < t_ns:
            k += 1
        return k

    def log(self, first: int = 0, *, series: bool = True) -> PacketLog:
        """The packets generated so far from packet ``first`` on, and (unless not ``series``)
        the T_s and D_hat series up to the last generation."""
        cfg, ep = self.ep.cfg, self.ep
        rows = self.rows[first:]
        gen, snd, tx, dl, st = (
            (np.array(c) for c in zip(*rows, strict=True))
            if rows
            else (np.zeros(0) for _ in range(5))
        )
        return PacketLog(
            gen_time_s=gen.astype(np.int64) * 1e-9,
            sender=snd.astype(np.int64),
            tx_time_s=tx.astype(np.float64),
            delay_s=dl.astype(np.float64),
            status=st.astype(np.int8),
            ts_time_s=np.array(self.ts_t if series else self.ts_t[:1]),
            ts_s=np.array(self.ts_v if series else self.ts_v[:1]),
            dhat_time_s=np.array(self.dh_t if series else []),
            dhat_s=np.array(self.dh_v if series else []),
            leaders=self.leaders_so_far(),
            t_rot_s=ep.epoch_s,
            horizon_s=cfg.horizon_s,
        )

    def leaders_so_far(self) -> np.ndarray:
        """``leaders`` with a dynamic policy's undecided frames (after the last generation)
        held by the current leader; the schedule itself for a schedule policy."""
        if self.lead_state is None:
            return self.leaders
        out = self.leaders.copy()
        out[self.last_epoch + 1 :] = self.lead_now
        return out

    def finish(self, plant: Any = None) -> PacketLog:
        """Run to the horizon and return the whole packet log."""
        self.advance(self.horizon_ns, plant)
        self._process_until(self.horizon_ns)
        if self.triggers and self.rows and self.ts_t[-1] < self.rows[-1][0] * 1e-9:
            # after the last packet: the period in force (the longest silence)
            self.ts_t.append(self.rows[-1][0] * 1e-9)
            self.ts_v.append(self.period_s)
        return self.log()


def run_reference(ep: Episode) -> PacketLog:
    """One whole episode in the plain loop."""
    return ReferenceLoop(ep).finish()
