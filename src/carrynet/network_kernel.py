"""The compiled communication kernel: one episode of the network for the built-in policies.

It executes the same scalar functions as the plain event loop in
:mod:`carrynet.network_reference` (``tests/test_network.py`` checks that both give identical
packet logs), in the same event order:

1. at equal times an arrival comes before a controller tick, and both before a generation;
2. a packet is generated at ``t_j`` with the period in force at ``t_j``, and the next one at
   ``t_j + T_s(t_j)``;
3. an arriving packet (every packet not erased, late ones included, [A6]) updates ``D_hat``
   at its arrival time ``t_j + D_j``.

Generation and tick times are integer nanoseconds; delays and arrival times are float seconds.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from carrynet.channel import base_delay_s_nb, phase_index_nb, queue_delay_s_nb
from carrynet.mac.csma import access_nb
from carrynet.mac.tdma import next_slot_ns_nb
from carrynet.sampling import align_period_s_nb, ewma_nb, ffpi_update_nb

# Packet status codes (PacketLog.status).
DELIVERED, ERASED, LATE, DROPPED = 0, 1, 2, 3

# Integer parameter slots.
(
    I_HORIZON_NS,
    I_FRAME_NS,
    I_SLOT_NS,
    I_TROT_NS,
    I_MAC,
    I_QUEUE,
    I_SAMPLING,
    I_TS0_NS,
    I_TICK_NS,
    I_W0,
    I_STAGES,
    I_LEN,
) = range(12)
# Float parameter slots.
(
    F_DMAX,
    F_FRAME,
    F_SLOT,
    F_ALPHA,
    F_TFF,
    F_TICK,
    F_TARGET,
    F_DEADBAND,
    F_KP,
    F_KI,
    F_GAMMA,
    F_BUP,
    F_BDOWN,
    F_TMIN,
    F_TMAX,
    F_PBUSY,
    F_BOSLOT,
    F_TS0,
    F_LEN,
) = range(19)
MAC_TDMA, MAC_CSMA = 0, 1


@njit(cache=True)
def _earliest(pend_t, pend_j, n):
    """Index of the pending arrival with the smallest (time, packet index)."""
    best = 0
    for k in range(1, n):
        if pend_t[k] < pend_t[best] or (pend_t[k] == pend_t[best] and pend_j[k] < pend_j[best]):
            best = k
    return best


@njit(cache=True)
def run_episode(
    ip,
    fp,
    phase_start,
    jit_lo,
    jit_hi,
    exp_mean,
    p_erase,
    leaders,
    exp_std,
    jitter_u,
    erase_u,
    busy_u,
    backoff_u,
):
    """Run one episode. Shapes: phase arrays ``(n_phases,)``, ``leaders (n_epochs,)``, draws
    ``(P,)`` and CSMA draws ``(P, max_stages + 1)`` (``P`` = packet capacity).

    Returns ``(n, gen_ns, sender, tx_s, delay_s, status, n_ts, ts_t_s, ts_s, n_dh, dh_t_s,
    dhat_s)``: the first ``n`` packets and the first ``n_ts`` / ``n_dh`` series points are valid.
    """
    horizon_ns = ip[I_HORIZON_NS]
    frame_ns = ip[I_FRAME_NS]
    slot_ns = ip[I_SLOT_NS]
    trot_ns = ip[I_TROT_NS]
    mac = ip[I_MAC]
    qmodel = ip[I_QUEUE]
    adaptive = ip[I_SAMPLING] == 1
    tick_ns = ip[I_TICK_NS]
    cap = exp_std.shape[0]

    gen_ns = np.empty(cap, np.int64)
    sender = np.empty(cap, np.int64)
    tx_s = np.empty(cap, np.float64)
    delay_s = np.empty(cap, np.float64)
    status = np.empty(cap, np.int8)
    n_ticks = horizon_ns // tick_ns + 2 if adaptive else 1
    ts_t = np.empty(n_ticks + 1, np.float64)
    ts_v = np.empty(n_ticks + 1, np.float64)
    dh_t = np.empty(cap, np.float64)
    dh_v = np.empty(cap, np.float64)
    pend_t = np.empty(cap, np.float64)
    pend_d = np.empty(cap, np.float64)
    pend_j = np.empty(cap, np.int64)
    npend = 0

    period_s = fp[F_TS0]
    period_ns = ip[I_TS0_NS]
    filt_s = period_s
    integ = 0.0
    dhat = np.nan
    ts_t[0] = 0.0
    ts_v[0] = period_s
    n_ts = 1
    n_dh = 0
    next_tick_ns = tick_ns if adaptive else horizon_ns + 1
    t_ns = 0
    n = 0
    while True:
        gen_due = t_ns < horizon_ns
        limit_ns = t_ns if gen_due else horizon_ns
        # -- events up to and including the next generation (or the horizon) ---------------
        while True:
            k = _earliest(pend_t, pend_j, npend) if npend > 0 else -1
            a_t = pend_t[k] if k >= 0 else np.inf
            tick_t = next_tick_ns * 1e-9
            if k >= 0 and a_t <= tick_t and a_t <= limit_ns * 1e-9:
                dhat = ewma_nb(dhat, pend_d[k], fp[F_ALPHA])
                dh_t[n_dh] = a_t
                dh_v[n_dh] = dhat
                n_dh += 1
                npend -= 1
                pend_t[k] = pend_t[npend]
                pend_d[k] = pend_d[npend]
                pend_j[k] = pend_j[npend]
            elif next_tick_ns <= limit_ns:
                if not np.isnan(dhat):
                    filt_s, integ = ffpi_update_nb(
                        filt_s,
                        integ,
                        dhat,
                        fp[F_TFF],
                        fp[F_TICK],
                        fp[F_TARGET],
                        fp[F_DEADBAND],
                        fp[F_KP],
                        fp[F_KI],
                        fp[F_GAMMA],
                        fp[F_BUP],
                        fp[F_BDOWN],
                        fp[F_TMIN],
                        fp[F_TMAX],
                    )
                    period_s = align_period_s_nb(filt_s, fp[F_SLOT], fp[F_TMIN], fp[F_TMAX])
                    period_ns = np.int64(np.round(period_s * 1e9))
                ts_t[n_ts] = next_tick_ns * 1e-9
                ts_v[n_ts] = period_s
                n_ts += 1
                next_tick_ns += tick_ns
            else:
                break
        if not gen_due:
            break
        # -- generate packet n at t_ns ------------------------------------------------------
        if n >= cap:
            raise ValueError("packet capacity exceeded")
        t_s = t_ns * 1e-9
        lead = leaders[min(t_ns // trot_ns, leaders.shape[0] - 1)]
        ph = phase_index_nb(t_s, phase_start)
        base = base_delay_s_nb(exp_std[n], jitter_u[n], exp_mean[ph], jit_lo[ph], jit_hi[ph])
        gen_ns[n] = t_ns
        sender[n] = lead
        if mac == MAC_TDMA:
            tx_ns = next_slot_ns_nb(t_ns, lead, slot_ns, frame_ns)
            d = (tx_ns - t_ns) * 1e-9 + base + queue_delay_s_nb(fp[F_FRAME], period_s, qmodel)
            tx_s[n] = tx_ns * 1e-9
            st = DELIVERED
        else:
            acc, dropped = access_nb(
                busy_u[n], backoff_u[n], fp[F_PBUSY], ip[I_W0], ip[I_STAGES], fp[F_BOSLOT]
            )
            if dropped:
                d = np.nan
                tx_s[n] = np.nan
                st = DROPPED
            else:
                d = acc + base
                tx_s[n] = t_s + acc
                st = DELIVERED
        if st != DROPPED:
            if erase_u[n] < p_erase[ph]:
                st = ERASED
            else:
                if d > fp[F_DMAX]:
                    st = LATE
                pend_t[npend] = t_s + d
                pend_d[npend] = d
                pend_j[npend] = n
                npend += 1
        delay_s[n] = d
        status[n] = st
        n += 1
        t_ns += period_ns
    return n, gen_ns, sender, tx_s, delay_s, status, n_ts, ts_t, ts_v, n_dh, dh_t, dh_v
