"""The compiled event loop, made of small compiled steps: the plain loop of
:mod:`carrynet.net.reference` (its event order, its "send now" and its series) with the parts
as function pointers and the whole state in arrays, so that compiled code can run it to the
horizon in one call (the open loop, :func:`carrynet.net.network.run_compiled`), window by
window with a plant view (:mod:`carrynet.closedloop`), or one decision at a time for many
environments (:mod:`carrynet.gym.kernel`, one row of batched arrays per environment,
:func:`row`). This is the only compiled event loop; the plain loop stays its oracle.

Same model, same order as the plain loop (``tests/test_closedloop.py`` checks them packet for
packet):

1. at equal times an arrival comes before a tick, and both before a generation;
2. after a tick a policy that ``triggers`` may answer "send now": the next packet is then
   generated at the tick, and the one after it a period later; its ``T_s`` series is the
   realised interval between packets;
3. with ``leadership.handover`` other than ``shared`` each robot has its own controller state
   (sampling state, period, ``D_hat``), swapped at a new leader's first packet;
4. a dynamic leadership policy decides at the first generation of each frame.

The sampling policy is called through :func:`carrynet.net.compiled.closed_sampling_cfunc`
(mode 0: tick, mode 1: send now?) with the view array of :mod:`carrynet.net.view`, or, in the
open loop, through :func:`carrynet.net.compiled.sampling_cfunc` (which ignores the view). One
episode's arrays are built, read and checked from Python by
:class:`carrynet.net.stepped_run.SteppedLoop`.

Speed: the steps are inlined (``inline="always"``) into the entry functions (:func:`advance`,
:func:`finish`, :func:`run_to`, :func:`advance_to_tick`), which are compiled without numba's
reference counting (``_nrt=False``: they allocate nothing). Passing the 40-array
:class:`LoopArrays` to a step that is a call of its own costs about 0.5 us per call (the
arguments and the atomic reference counts of every array), ten times the open loop's work.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from carrynet.net.channel import base_delay_s_nb, phase_index_nb
from carrynet.net.compiled import call_part
from carrynet.net.packets import DROPPED, ERASED, LATE
from carrynet.net.sampling import ewma_nb

# integer state: next generation (ns), packets, period (ns), next tick (ns), pending arrivals,
# the robot whose controller state is live, a dynamic policy's leader and last frame, series
# lengths, error code
T_NS, N_PK, PER_NS, NEXT_TICK, NPEND, HOLDER, LEAD_NOW, LAST_E, N_TS, N_DH, ERR = range(11)
N_ISTATE = 11
# float state: period (s), D_hat; an error's value and time
PER_S, DHAT, ERR_V, ERR_T = range(4)
N_FSTATE = 4
#: Error codes (``ist[ERR]``): packet capacity exceeded, a period below 1 ns, a leader out of
#: range, more packets in flight than the pending arrays hold.
ERR_CAPACITY, ERR_PERIOD, ERR_LEADER, ERR_PENDING = 1, 2, 3, 4
#: Entries of ``LoopArrays.fns``.
MAC, LOSS, SAMP, LEAD = range(4)


class LoopParams(NamedTuple):
    """The episode's fixed numbers (ns where exact); ``tick_ns = 0``: the policy never ticks;
    ``handover`` indexes :data:`carrynet.config.HANDOVER_MODES`; ``lead_dynamic``: 1 when a
    dynamic leadership policy decides at the first generation of each frame (``trot_ns``),
    starting from leader ``lead0``, airtime counted over ``[win0_ns, win1_ns)`` at ``slot_s``
    per packet sent; ``triggers``: 1 when a tick may answer "send now"."""

    horizon_ns: int
    frame_ns: int
    slot_ns: int
    trot_ns: int
    n_robots: int
    frame_s: float
    slot_s: float
    d_max_s: float
    alpha_l: float
    period0_s: float
    period0_ns: int
    tick_ns: int
    handover: int
    lead_dynamic: int
    win0_ns: int
    win1_ns: int
    triggers: int
    lead0: int


class LoopArrays(NamedTuple):
    """The loop's state and inputs: ``ist (11,)`` int64, ``fst (4,)``; the packet rows
    ``(P,)``; pending arrivals ``(P,)``; the ``T_s`` and ``D_hat`` series; the sampling state
    ``(S,)``, its initial copy and the per-robot copies ``(N, S)``, periods and ``D_hat``
    ``(N,)``; the airtime ``(N,)``; the leaders ``(E,)``; the phase table; the channel draws
    ``(P,)``; each part's packed constants, draws and state; scratch ``args (10,)``,
    ``out (4,)``; the parts' cfunc addresses ``fns (4,)`` (:data:`MAC`, :data:`LOSS`,
    :data:`SAMP`, :data:`LEAD`)."""

    ist: np.ndarray
    fst: np.ndarray
    gen_ns: np.ndarray
    sender: np.ndarray
    tx_s: np.ndarray
    delay_s: np.ndarray
    status: np.ndarray
    pend_t: np.ndarray
    pend_d: np.ndarray
    pend_j: np.ndarray
    ts_t: np.ndarray
    ts_v: np.ndarray
    dh_t: np.ndarray
    dh_v: np.ndarray
    samp_state: np.ndarray
    st_init: np.ndarray
    st_all: np.ndarray
    per_all: np.ndarray
    dh_all: np.ndarray
    air: np.ndarray
    leaders: np.ndarray
    phase_start: np.ndarray
    jit_lo: np.ndarray
    jit_hi: np.ndarray
    exp_mean: np.ndarray
    p_erase: np.ndarray
    exp_std: np.ndarray
    jitter_u: np.ndarray
    erase_u: np.ndarray
    mac_consts: np.ndarray
    mac_draws: np.ndarray
    loss_consts: np.ndarray
    loss_draws: np.ndarray
    loss_state: np.ndarray
    samp_consts: np.ndarray
    lead_consts: np.ndarray
    lead_state: np.ndarray
    args: np.ndarray
    out: np.ndarray
    fns: np.ndarray


@njit(cache=True)
def row(a, b):
    """Environment ``b``'s :class:`LoopArrays` in batched ones (each per-episode field with a
    leading axis ``B``; the phase table, constants, scratch and ``fns`` shared): views."""
    return LoopArrays(
        a.ist[b], a.fst[b], a.gen_ns[b], a.sender[b], a.tx_s[b], a.delay_s[b], a.status[b],
        a.pend_t[b], a.pend_d[b], a.pend_j[b], a.ts_t[b], a.ts_v[b], a.dh_t[b], a.dh_v[b],
        a.samp_state[b], a.st_init[b], a.st_all[b], a.per_all[b], a.dh_all[b], a.air[b],
        a.leaders[b], a.phase_start, a.jit_lo, a.jit_hi, a.exp_mean, a.p_erase, a.exp_std[b],
        a.jitter_u[b], a.erase_u[b], a.mac_consts, a.mac_draws[b], a.loss_consts,
        a.loss_draws[b], a.loss_state[b], a.samp_consts, a.lead_consts, a.lead_state[b],
        a.args, a.out, a.fns,
    )  # fmt: skip


@njit(cache=True)
def start(kp, a):
    """The episode's initial state: no packet, the initial period, no ``D_hat``, the series
    at their first point, every robot with the initial sampling state (``a.st_init``)."""
    a.ist[:] = 0
    a.ist[PER_NS], a.ist[NEXT_TICK], a.ist[HOLDER] = kp.period0_ns, kp.tick_ns, -1
    a.ist[LEAD_NOW], a.ist[LAST_E], a.ist[N_TS] = kp.lead0, -1, 1
    a.fst[PER_S], a.fst[DHAT], a.fst[ERR_V], a.fst[ERR_T] = kp.period0_s, np.nan, 0.0, 0.0
    a.ts_t[0], a.ts_v[0] = 0.0, kp.period0_s
    a.samp_state[:] = a.st_init
    for i in range(a.st_all.shape[0]):
        a.st_all[i, :] = a.st_init
    a.per_all[:] = kp.period0_s
    a.dh_all[:] = np.nan
    a.air[:] = 0.0


@njit(cache=True)
def _earliest(pend_t, pend_j, n):
    """Index of the pending arrival with the smallest (time, packet index)."""
    best = 0
    for k in range(1, n):
        if pend_t[k] < pend_t[best] or (pend_t[k] == pend_t[best] and pend_j[k] < pend_j[best]):
            best = k
    return best


@njit(cache=True, inline="always")
def _ts(a, t_s, v):
    n = a.ist[N_TS]
    a.ts_t[n] = t_s
    a.ts_v[n] = v
    a.ist[N_TS] = n + 1


@njit(cache=True, inline="always")
def _dh(a, t_s, v):
    n = a.ist[N_DH]
    a.dh_t[n] = t_s
    a.dh_v[n] = v
    a.ist[N_DH] = n + 1


@njit(cache=True)
def to_ns_nb(t_s):
    return np.int64(np.round(t_s * 1e9))


@njit(cache=True, inline="always")
def _arrive(kp, a, k):
    """Pending arrival ``k`` happens: it updates ``D_hat`` (its sender's when the states are
    per robot) and leaves the pending set."""
    ist, fst = a.ist, a.fst
    t_ev, d, j = a.pend_t[k], a.pend_d[k], a.pend_j[k]
    npend = ist[NPEND] - 1
    a.pend_t[k] = a.pend_t[npend]
    a.pend_d[k] = a.pend_d[npend]
    a.pend_j[k] = a.pend_j[npend]
    ist[NPEND] = npend
    src = a.sender[j]
    if kp.handover != 0 and src != ist[HOLDER]:
        a.dh_all[src] = ewma_nb(a.dh_all[src], d, kp.alpha_l)
        return
    fst[DHAT] = ewma_nb(fst[DHAT], d, kp.alpha_l)
    _dh(a, t_ev, fst[DHAT])


@njit(cache=True, inline="always")
def process_until(limit_ns, kp, a, view):
    """Process the events at or before ``limit_ns``; stop early after a tick that asks to send
    now (the next generation is then the tick's time), or on an error."""
    ist, fst = a.ist, a.fst
    has_tick = kp.tick_ns > 0
    while True:
        npend = ist[NPEND]
        k = _earliest(a.pend_t, a.pend_j, npend) if npend > 0 else -1
        tick_t = ist[NEXT_TICK] * 1e-9 if has_tick else np.inf
        if k >= 0 and a.pend_t[k] <= tick_t:  # an arrival comes first
            if not a.pend_t[k] <= limit_ns * 1e-9:
                return
            _arrive(kp, a, k)
            continue
        if not has_tick or ist[NEXT_TICK] > limit_ns:
            return
        tick_ns = ist[NEXT_TICK]
        args, out = a.args, a.out
        args[0] = tick_t
        args[1] = fst[DHAT]
        args[2] = a.samp_state.shape[0]
        args[3] = 0.0
        args[4] = view.shape[0]
        call_part(a.fns[SAMP], args.ctypes.data, a.samp_consts.ctypes.data, view.ctypes.data,
                  a.samp_state.ctypes.data, out.ctypes.data)  # fmt: skip
        period_s = out[0]
        p_ns = np.round(period_s * 1e9)
        if not p_ns >= 1.0:
            ist[ERR], fst[ERR_V], fst[ERR_T] = ERR_PERIOD, period_s, tick_t
            return
        fst[PER_S] = period_s
        ist[PER_NS] = np.int64(p_ns)
        if not kp.triggers:  # a triggering policy's series is its packets' intervals
            _ts(a, tick_t, period_s)
        ist[NEXT_TICK] = tick_ns + kp.tick_ns
        if kp.triggers and tick_ns < min(ist[T_NS], kp.horizon_ns):
            n = ist[N_PK]
            args[0] = tick_t
            args[1] = a.gen_ns[n - 1] * 1e-9 if n > 0 else -np.inf
            args[2] = a.samp_state.shape[0]
            args[3] = 1.0
            args[4] = view.shape[0]
            answer = call_part(
                a.fns[SAMP],
                args.ctypes.data,
                a.samp_consts.ctypes.data,
                view.ctypes.data,
                a.samp_state.ctypes.data,
                out.ctypes.data,
            )
            if answer != 0:
                ist[T_NS] = tick_ns  # the next packet now, right after this tick
                return


@njit(cache=True, inline="always")
def _leader(t_ns, kp, a):
    """The sender of a packet generated at ``t_ns`` (-1 on an error)."""
    ist = a.ist
    e = t_ns // kp.trot_ns
    if not kp.lead_dynamic:
        return a.leaders[min(e, a.leaders.shape[0] - 1)]
    if e > ist[LAST_E]:
        a.leaders[ist[LAST_E] + 1 : e] = ist[LEAD_NOW]
        args = a.args
        args[0] = e * kp.trot_ns * 1e-9
        args[1] = ist[LEAD_NOW]
        args[2] = kp.win0_ns * 1e-9
        args[3] = kp.win1_ns * 1e-9
        args[4] = kp.n_robots
        args[5] = a.lead_state.shape[0]
        lead = call_part(
            a.fns[LEAD],
            args.ctypes.data,
            a.lead_consts.ctypes.data,
            a.air.ctypes.data,
            a.lead_state.ctypes.data,
            a.out.ctypes.data,
        )
        if not 0 <= lead < kp.n_robots:
            ist[ERR], a.fst[ERR_V], a.fst[ERR_T] = ERR_LEADER, lead, t_ns * 1e-9
            return -1
        ist[LEAD_NOW] = lead
        a.leaders[e] = lead
        ist[LAST_E] = e
    return ist[LEAD_NOW]


@njit(cache=True, inline="always")
def _copy(src, dst):
    """``dst[:] = src`` element by element (no temporary: the loop runs without NRT)."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@njit(cache=True, inline="always")
def _hand_over(lead, t_s, kp, a):
    """A new leader's first packet: store the outgoing leader's state, load the new one's."""
    ist, fst = a.ist, a.fst
    h = ist[HOLDER]
    if h >= 0:
        _copy(a.samp_state, a.st_all[h])
        a.per_all[h] = fst[PER_S]
        a.dh_all[h] = fst[DHAT]
        if kp.handover == 2:  # reset: the new leader starts from the initial state
            _copy(a.st_init, a.st_all[lead])
            a.per_all[lead] = kp.period0_s
            a.dh_all[lead] = np.nan
        _copy(a.st_all[lead], a.samp_state)
        fst[PER_S] = a.per_all[lead]
        ist[PER_NS] = to_ns_nb(fst[PER_S])
        fst[DHAT] = a.dh_all[lead]
        if not kp.triggers:
            _ts(a, t_s, fst[PER_S])
        _dh(a, t_s, fst[DHAT])
    ist[HOLDER] = lead


@njit(cache=True, inline="always")
def _generate(kp, a):
    """Generate the next packet at ``ist[T_NS]`` (sets ``ist[ERR]`` instead on an error)."""
    ist, fst, args, out = a.ist, a.fst, a.args, a.out
    j, t_ns = ist[N_PK], ist[T_NS]
    if j >= a.gen_ns.shape[0]:
        ist[ERR] = ERR_CAPACITY
        return
    t_s = t_ns * 1e-9
    lead = _leader(t_ns, kp, a)
    if lead < 0:
        return
    if kp.handover != 0 and lead != ist[HOLDER]:
        _hand_over(lead, t_s, kp, a)
    ph = phase_index_nb(t_s, a.phase_start)
    base = base_delay_s_nb(a.exp_std[j], a.jitter_u[j], a.exp_mean[ph], a.jit_lo[ph],
                           a.jit_hi[ph])  # fmt: skip
    args[0] = t_ns
    args[1] = lead
    args[2] = j
    args[3] = fst[PER_S]
    args[4] = kp.n_robots
    args[5] = kp.slot_ns
    args[6] = kp.frame_ns
    args[7] = kp.frame_s
    args[8] = a.mac_draws.shape[1]
    st = call_part(a.fns[MAC], args.ctypes.data, a.mac_consts.ctypes.data,
                   a.mac_draws.ctypes.data, args.ctypes.data, out.ctypes.data)  # fmt: skip
    if st == DROPPED:
        tx, d = np.nan, np.nan
    else:
        tx = out[0]
        d = out[1] + base
        d = d + out[2]
        args[0] = j
        args[1] = a.erase_u[j]
        args[2] = a.p_erase[ph]
        args[3] = a.loss_state.shape[0]
        args[4] = a.loss_draws.shape[1]
        if call_part(a.fns[LOSS], args.ctypes.data, a.loss_consts.ctypes.data,
                     a.loss_draws.ctypes.data, a.loss_state.ctypes.data,
                     out.ctypes.data) != 0:  # fmt: skip
            st = ERASED
        if st != ERASED:
            if d > kp.d_max_s:
                st = LATE
            q = ist[NPEND]
            if q >= a.pend_t.shape[0]:
                ist[ERR], fst[ERR_V], fst[ERR_T] = ERR_PENDING, q, t_s
                return
            a.pend_t[q] = t_s + d
            a.pend_d[q] = d
            a.pend_j[q] = j
            ist[NPEND] = q + 1
    if kp.triggers and j > 0:  # T_s(t) on [t_prev, t_ns): the realised interval
        _ts(a, a.gen_ns[j - 1] * 1e-9, (t_ns - a.gen_ns[j - 1]) * 1e-9)
    a.gen_ns[j] = t_ns
    a.sender[j] = lead
    a.tx_s[j] = tx
    a.delay_s[j] = d
    a.status[j] = st
    if st != DROPPED and kp.win0_ns <= t_ns < kp.win1_ns:
        a.air[lead] += kp.slot_s
    ist[N_PK] = j + 1
    ist[T_NS] = t_ns + ist[PER_NS]


@njit(cache=True, _nrt=False)
def advance(t1_ns, kp, a, view):
    """Generate every packet due before ``min(t1_ns, horizon)`` and process every event
    before it (the plain loop's ``advance``); ``view`` is the plant the ticks on the way see.
    Stops at once on an error (``ist[ERR]``)."""
    ist = a.ist
    stop = min(t1_ns, kp.horizon_ns)
    while ist[ERR] == 0:
        if ist[T_NS] < stop:
            process_until(ist[T_NS], kp, a, view)  # a tick may move T_NS earlier
            if ist[ERR] != 0:
                return
            _generate(kp, a)
            continue
        process_until(stop - 1, kp, a, view)
        if ist[T_NS] >= stop:
            return


@njit(cache=True, _nrt=False)
def finish(kp, a, view):
    """Run to the horizon (the plain loop's ``finish``)."""
    advance(kp.horizon_ns, kp, a, view)
    if a.ist[ERR] != 0:
        return
    process_until(kp.horizon_ns, kp, a, view)
    n = a.ist[N_PK]
    if kp.triggers and n > 0 and a.ts_t[a.ist[N_TS] - 1] < a.gen_ns[n - 1] * 1e-9:
        _ts(a, a.gen_ns[n - 1] * 1e-9, a.fst[PER_S])  # after the last packet


@njit(cache=True, _nrt=False)
def run_to(t_ns, kp, a, view):
    """Every packet due before ``min(t_ns, horizon)`` generated, every arrival at or before
    ``t_ns`` processed, a tick at ``t_ns`` not run."""
    advance(t_ns, kp, a, view)
    if a.ist[ERR] != 0:
        return
    limit_s = t_ns * 1e-9
    while a.ist[NPEND] > 0:
        k = _earliest(a.pend_t, a.pend_j, a.ist[NPEND])
        if not a.pend_t[k] <= limit_s:
            break
        _arrive(kp, a, k)


@njit(cache=True, _nrt=False)
def advance_to_tick(kp, a, view):
    """Advance to the policy's next tick and stop just before it (the plain loop's
    ``advance_to_tick``): every packet due before it generated, every arrival at or before it
    processed, the tick not run. Returns its time (ns), or -1 (nothing done) when the policy
    never ticks or its next tick is not before the horizon."""
    t = a.ist[NEXT_TICK]
    if kp.tick_ns <= 0 or t >= kp.horizon_ns:
        return -1
    run_to(t, kp, a, view)
    return t


@njit(cache=True)
def first_generated_from(t_ns, start, a):
    """Index of the first packet generated at or after ``t_ns`` (from ``start``)."""
    k = start
    while k < a.ist[N_PK] and a.gen_ns[k] < t_ns:
        k += 1
    return k
