"""The plain event loop of the communication layer: readable, and open to any policy.

It runs the same model as the compiled kernel (and the tests check they agree packet for
packet), with a heap of events and the policy objects of :mod:`carrynet.sampling`. A sampling
policy registered by a user runs here.

Event order at equal times: arrival, then controller tick, then generation.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from carrynet.channel import QUEUE_MODELS, base_delay_s, phase_index, queue_delay_s
from carrynet.config import RunConfig
from carrynet.mac.csma import access
from carrynet.mac.tdma import next_slot_ns, to_ns
from carrynet.network import ChannelDraws, PacketLog, phase_table
from carrynet.network_kernel import DELIVERED, DROPPED, ERASED, LATE
from carrynet.sampling import ewma

_ARRIVAL, _TICK = 0, 1


def run_reference(cfg: RunConfig, policy, draws: ChannelDraws, leaders: np.ndarray) -> PacketLog:
    """One episode with ``policy`` (see :mod:`carrynet.sampling` for its three methods)."""
    ph = phase_table(cfg)
    horizon_ns = to_ns(cfg.horizon_s)
    frame_ns, slot_ns = to_ns(cfg.frame_s), to_ns(cfg.tdma.slot_s)
    trot_ns = to_ns(cfg.leadership.t_rot_s)
    qmodel = QUEUE_MODELS[cfg.channel.queue_model]
    tick_ns = to_ns(policy.tick_s) if policy.tick_s else None

    period_s = policy.initial_period_s()
    period_ns = to_ns(period_s)
    ts_t, ts_v = [0.0], [period_s]
    dh_t, dh_v = [], []
    dhat = math.nan
    rows = []
    events: list[tuple[float, int, int, float]] = []  # (time_s, kind, packet, delay_s)
    next_tick_ns = tick_ns if tick_ns else None
    if next_tick_ns is not None:
        heapq.heappush(events, (next_tick_ns * 1e-9, _TICK, -1, 0.0))

    def process_until(limit_ns: int) -> None:
        nonlocal dhat, period_s, period_ns, next_tick_ns
        while events:
            t_ev, kind, j, d = events[0]
            due = t_ev <= limit_ns * 1e-9 if kind == _ARRIVAL else next_tick_ns <= limit_ns
            if not due:
                return
            heapq.heappop(events)
            if kind == _ARRIVAL:
                policy.on_delay(t_ev, d)
                dhat = ewma(dhat, d, cfg.sampling.alpha_l)
                dh_t.append(t_ev)
                dh_v.append(dhat)
            else:
                period_s = policy.on_tick(t_ev)
                period_ns = to_ns(period_s)
                ts_t.append(t_ev)
                ts_v.append(period_s)
                next_tick_ns += tick_ns
                heapq.heappush(events, (next_tick_ns * 1e-9, _TICK, -1, 0.0))

    t_ns, j = 0, 0
    while t_ns < horizon_ns:
        process_until(t_ns)
        t_s = t_ns * 1e-9
        lead = int(leaders[min(t_ns // trot_ns, len(leaders) - 1)])
        k = phase_index(t_s, ph.start_s)
        base = base_delay_s(
            draws.exp_std[j],
            draws.jitter_u[j],
            ph.exp_mean_s[k],
            ph.jitter_lo_s[k],
            ph.jitter_hi_s[k],
        )
        if cfg.mac == "tdma":
            tx_ns = next_slot_ns(t_ns, lead, slot_ns, frame_ns)
            d = (tx_ns - t_ns) * 1e-9 + base + queue_delay_s(cfg.frame_s, period_s, qmodel)
            tx, status = tx_ns * 1e-9, DELIVERED
        else:
            acc, dropped = access(
                draws.busy_u[j],
                draws.backoff_u[j],
                cfg.csma.p_busy,
                cfg.csma.w0,
                cfg.csma.max_stages,
                cfg.csma.backoff_slot_s,
            )
            d, tx, status = (
                (math.nan, math.nan, DROPPED) if dropped else (acc + base, t_s + acc, DELIVERED)
            )
        if status != DROPPED:
            if draws.erase_u[j] < ph.p_erase[k]:
                status = ERASED
            else:
                if d > cfg.channel.d_max_s:
                    status = LATE
                heapq.heappush(events, (t_s + d, _ARRIVAL, j, d))
        rows.append((t_ns, lead, tx, d, status))
        j += 1
        t_ns += period_ns
    process_until(horizon_ns)

    gen, snd, tx, dl, st = (np.array(c) for c in zip(*rows, strict=True))
    return PacketLog(
        gen_time_s=gen.astype(np.int64) * 1e-9,
        sender=snd.astype(np.int64),
        tx_time_s=tx.astype(np.float64),
        delay_s=dl.astype(np.float64),
        status=st.astype(np.int8),
        ts_time_s=np.array(ts_t),
        ts_s=np.array(ts_v),
        dhat_time_s=np.array(dh_t),
        dhat_s=np.array(dh_v),
        leaders=leaders,
        t_rot_s=cfg.leadership.t_rot_s,
        horizon_s=cfg.horizon_s,
    )
