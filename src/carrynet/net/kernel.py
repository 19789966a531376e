"""The compiled communication kernel: one episode of the network, with its parts as function
pointers (:mod:`carrynet.net.compiled`), so that it compiles once and is cached on disk for
built-in and user parts alike.

It executes the same scalar functions as the plain event loop in
:mod:`carrynet.net.reference` (``tests/test_network.py`` checks that both give identical
packet logs), in the same event order:

1. at equal times an arrival comes before a controller tick, and both before a generation;
2. a packet is generated at ``t_j`` with the period in force at ``t_j``, and the next one at
   ``t_j + T_s(t_j)``;
3. an arriving packet (every packet not erased, late ones included, [A6]) updates ``D_hat``
   at its arrival time ``t_j + D_j``;
4. with ``leadership.handover`` other than ``shared``, each robot has its own controller state
   (sampling state, period, ``D_hat``): a packet's arrival updates its sender's ``D_hat``, and
   the first packet of a new leader stores the outgoing leader's state and loads the new
   one's (``per_robot``: as it left it; ``reset``: the initial state) before it is sent.

Generation and tick times are integer nanoseconds; delays and arrival times are float seconds.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from carrynet.net.channel import base_delay_s_nb, phase_index_nb
from carrynet.net.compiled import N_ARGS, N_OUT
from carrynet.net.packets import DROPPED, ERASED, LATE
from carrynet.net.sampling import ewma_nb


class KernelParams(NamedTuple):
    """The episode's fixed numbers. Times in integer ns where the schedule must be exact.

    tick_ns: interval of the sampling policy's ticks (0: it never ticks).
    trot_ns: length of one entry of ``leaders`` (the TDMA frame for a dynamic policy).
    lead_dynamic: 1 when a dynamic leadership policy decides at the first generation of each
    frame (starting from leader ``lead0``, airtime counted over ``[win0_ns, win1_ns)`` at
    ``slot_s`` per transmitted packet); 0 for a schedule drawn before the run.
    handover: index of ``leadership.handover`` in :data:`carrynet.config.HANDOVER_MODES`
    (0 shared, 1 per_robot, 2 reset).
    """

    horizon_ns: int
    frame_ns: int
    slot_ns: int
    trot_ns: int
    n_robots: int
    frame_s: float
    d_max_s: float
    alpha_l: float
    period0_s: float
    period0_ns: int
    tick_ns: int
    handover: int
    lead_dynamic: int = 0
    lead0: int = 0
    win0_ns: int = 0
    win1_ns: int = 0
    slot_s: float = 0.0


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
    kp,
    phase_start,
    jit_lo,
    jit_hi,
    exp_mean,
    p_erase,
    leaders,
    exp_std,
    jitter_u,
    erase_u,
    mac_fn,
    mac_consts,
    mac_draws,
    loss_fn,
    loss_consts,
    loss_draws,
    loss_state,
    samp_fn,
    samp_consts,
    samp_state,
    lead_fn,
    lead_consts,
    lead_state,
):
    """Run one episode.

    kp: :class:`KernelParams`; phase arrays (start_s, jitter_lo_s, jitter_hi_s, exp_mean_s,
    p_erase): ``(n_phases,)``; leaders: ``(n_epochs,)`` (a dynamic policy's frames are filled
    in place); exp_std, jitter_u, erase_u: ``(P,)`` channel draws (``P`` = packet capacity).
    Each part (MAC, loss model, sampling policy, leadership policy) comes as its function
    pointer (:data:`carrynet.net.compiled.PART_TYPE`), packed constants ``(C,)``, draws
    ``(P, K)`` and state ``(S,)`` (the kernel updates the state in place); a dynamic leadership
    policy gets the per-robot airtime ``(N,)`` in place of draws.
    Arguments are flat (no tuples) because numba types flat arrays fastest at each call.

    Returns ``(n, gen_ns, sender, tx_s, delay_s, status, n_ts, ts_t_s, ts_s, n_dh, dh_t_s,
    dhat_s)``: the first ``n`` packets and the first ``n_ts`` / ``n_dh`` series points are valid.
    """
    horizon_ns = kp.horizon_ns
    tick_ns = kp.tick_ns
    cap = exp_std.shape[0]
    args = np.zeros(N_ARGS)
    out = np.zeros(N_OUT)
    # pointers passed to the parts, taken once: (scratch in, scratch out, constants, state,
    # draws of all packets; a part indexes its row by the packet index in ``args``)
    args_p, out_p = args.ctypes, out.ctypes
    mac_c, mac_d = mac_consts.ctypes, mac_draws.ctypes
    loss_c, loss_s, loss_d = loss_consts.ctypes, loss_state.ctypes, loss_draws.ctypes
    samp_c, samp_s = samp_consts.ctypes, samp_state.ctypes
    lead_c, lead_s = lead_consts.ctypes, lead_state.ctypes
    air = np.zeros(kp.n_robots)  # airtime so far in the window, for a dynamic policy
    air_p = air.ctypes
    lead_now = kp.lead0
    last_e = -1

    gen_ns = np.empty(cap, np.int64)
    sender = np.empty(cap, np.int64)
    tx_s = np.empty(cap, np.float64)
    delay_s = np.empty(cap, np.float64)
    status = np.empty(cap, np.int8)
    n_ticks = horizon_ns // tick_ns + 2 if tick_ns > 0 else 1
    n_epochs = leaders.shape[0]  # at most one series point per handover besides
    ts_t = np.empty(n_ticks + 1 + n_epochs, np.float64)
    ts_v = np.empty(n_ticks + 1 + n_epochs, np.float64)
    dh_t = np.empty(cap + n_epochs, np.float64)
    dh_v = np.empty(cap + n_epochs, np.float64)
    pend_t = np.empty(cap, np.float64)
    pend_d = np.empty(cap, np.float64)
    pend_j = np.empty(cap, np.int64)
    npend = 0

    period_s = kp.period0_s
    period_ns = kp.period0_ns
    dhat = np.nan
    ts_t[0] = 0.0
    ts_v[0] = period_s
    n_ts = 1
    n_dh = 0
    next_tick_ns = tick_ns if tick_ns > 0 else horizon_ns + 1
    t_ns = 0
    n = 0
    # per-robot controller states (handover != 0): row i is robot i's while it does not lead
    own_states = kp.handover != 0
    holder = -1  # the robot whose state is live (the leader of the last packet)
    n_st = samp_state.shape[0]
    st_init = samp_state.copy()
    st_all = np.empty((kp.n_robots, n_st), np.float64)
    for i in range(kp.n_robots):
        st_all[i, :] = st_init
    per_all = np.full(kp.n_robots, kp.period0_s)
    dh_all = np.full(kp.n_robots, np.nan)
    while True:
        gen_due = t_ns < horizon_ns
        limit_ns = t_ns if gen_due else horizon_ns
        # -- events up to and including the next generation (or the horizon) ---------------
        while True:
            k = _earliest(pend_t, pend_j, npend) if npend > 0 else -1
            a_t = pend_t[k] if k >= 0 else np.inf
            tick_t = next_tick_ns * 1e-9
            if k >= 0 and a_t <= tick_t and a_t <= limit_ns * 1e-9:
                src = sender[pend_j[k]]
                if own_states and src != holder:  # the packet of a robot not leading now
                    dh_all[src] = ewma_nb(dh_all[src], pend_d[k], kp.alpha_l)
                else:
                    dhat = ewma_nb(dhat, pend_d[k], kp.alpha_l)
                    dh_t[n_dh] = a_t
                    dh_v[n_dh] = dhat
                    n_dh += 1
                npend -= 1
                pend_t[k] = pend_t[npend]
                pend_d[k] = pend_d[npend]
                pend_j[k] = pend_j[npend]
            elif next_tick_ns <= limit_ns:
                args[0] = next_tick_ns * 1e-9
                args[1] = dhat
                args[2] = samp_state.shape[0]
                samp_fn(args_p, samp_c, args_p, samp_s, out_p)
                period_s = out[0]
                period_ns = np.int64(np.round(period_s * 1e9))
                if not period_ns >= 1:
                    raise ValueError("the sampling policy returned a period below 1 ns")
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
            raise ValueError("packet capacity exceeded: a period below the policy's minimum")
        t_s = t_ns * 1e-9
        if kp.lead_dynamic:  # consulted at the first generation of each frame
            e = t_ns // kp.trot_ns
            if e > last_e:
                leaders[last_e + 1 : e] = lead_now
                args[0] = e * kp.trot_ns * 1e-9
                args[1] = lead_now
                args[2] = kp.win0_ns * 1e-9
                args[3] = kp.win1_ns * 1e-9
                args[4] = kp.n_robots
                args[5] = lead_state.shape[0]
                lead_now = lead_fn(args_p, lead_c, air_p, lead_s, out_p)
                if not 0 <= lead_now < kp.n_robots:
                    raise IndexError("it returned a leader out of range")
                leaders[e] = lead_now
                last_e = e
            lead = lead_now
        else:
            lead = leaders[min(t_ns // kp.trot_ns, leaders.shape[0] - 1)]
        # -- on leader change (handover != shared): swap the live controller state ----------
        if own_states and lead != holder:
            if holder >= 0:
                st_all[holder, :] = samp_state
                per_all[holder] = period_s
                dh_all[holder] = dhat
                if kp.handover == 2:  # reset: the new leader starts from the initial state
                    st_all[lead, :] = st_init
                    per_all[lead] = kp.period0_s
                    dh_all[lead] = np.nan
                samp_state[:] = st_all[lead, :]
                period_s = per_all[lead]
                period_ns = np.int64(np.round(period_s * 1e9))
                dhat = dh_all[lead]
                ts_t[n_ts] = t_s
                ts_v[n_ts] = period_s
                n_ts += 1
                dh_t[n_dh] = t_s
                dh_v[n_dh] = dhat
                n_dh += 1
            holder = lead
        ph = phase_index_nb(t_s, phase_start)
        base = base_delay_s_nb(exp_std[n], jitter_u[n], exp_mean[ph], jit_lo[ph], jit_hi[ph])
        gen_ns[n] = t_ns
        sender[n] = lead
        args[0] = t_ns
        args[1] = lead
        args[2] = n
        args[3] = period_s
        args[4] = kp.n_robots
        args[5] = kp.slot_ns
        args[6] = kp.frame_ns
        args[7] = kp.frame_s
        args[8] = mac_draws.shape[1]
        st = mac_fn(args_p, mac_c, mac_d, args_p, out_p)
        if st == DROPPED:
            d = np.nan
            tx_s[n] = np.nan
        else:
            tx_s[n] = out[0]
            d = out[1] + base
            d = d + out[2]
            args[0] = n
            args[1] = erase_u[n]
            args[2] = p_erase[ph]
            args[3] = loss_state.shape[0]
            args[4] = loss_draws.shape[1]
            if loss_fn(args_p, loss_c, loss_d, loss_s, out_p) != 0:
                st = ERASED
            if st != ERASED:
                if d > kp.d_max_s:
                    st = LATE
                pend_t[npend] = t_s + d
                pend_d[npend] = d
                pend_j[npend] = n
                npend += 1
        delay_s[n] = d
        status[n] = st
        if st != DROPPED and kp.win0_ns <= t_ns < kp.win1_ns:
            air[lead] += kp.slot_s
        n += 1
        t_ns += period_ns
    if kp.lead_dynamic:
        leaders[last_e + 1 :] = lead_now
    return n, gen_ns, sender, tx_s, delay_s, status, n_ts, ts_t, ts_v, n_dh, dh_t, dh_v


__all__ = ["KernelParams", "run_episode"]
