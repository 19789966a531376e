"""The batched communication-only episode: many environments of ``SamplingPeriod-v0``
advanced one decision (``K`` frames) at a time in one compiled call.

Per environment it runs the event loop of :mod:`carrynet.net.kernel` and
:mod:`carrynet.net.reference` (the same scalar functions, the parts called through their
function pointers, the same event order: arrival, then tick, then generation) and the running
objective of :mod:`carrynet.gym.ledger`, with its state in arrays of one row per environment,
so that it stops before each tick and resumes there. ``tests/test_gym.py`` checks it against
the single environment step for step.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from carrynet.gym.ledger import (
    objective_nb,
    overlap_s_nb,
    packet_counts_nb,
    rate_area_nb,
    recent_loss_nb,
    violation_area_nb,
)
from carrynet.net.channel import base_delay_s_nb, phase_index_nb
from carrynet.net.kernel import _earliest
from carrynet.net.packets import DELIVERED, DROPPED, ERASED, LATE
from carrynet.net.sampling import ewma_nb

# integer state columns: next generation (ns), packets, period (ns), next tick (ns), pending
# arrivals, packets counted, lost, with a delay
T_NS, N_PK, PER_NS, TICK_NS, NPEND, N_TOT, N_LOST, N_DEL = range(8)
N_ISTATE = 8
# float state columns: period (s), D_hat, the two areas and their ends, delay sum, J parts
# at the previous decision (4)
PER_S, DHAT, AREA_D, AREA_R, LAST_D, LAST_R, SUM_D, PREV = range(8)
N_FSTATE = PREV + 4


class BatchParams(NamedTuple):
    """The fixed numbers of every environment of the batch (ns where exact)."""

    horizon_ns: int
    frame_ns: int
    slot_ns: int
    trot_ns: int
    n_robots: int
    frame_s: float
    d_max_s: float
    d_max_ns: int
    alpha_l: float
    tick_ns: int
    period0_s: float
    period0_ns: int
    loss_window_ns: int
    segment_ns: int
    observe_phase: int
    d_star_s: float
    w_d: float
    w_rate: float
    alpha: float
    beta: float
    window_s: float
    w0: float
    w1: float
    rw_d: float
    rw_rate: float
    rw_loss: float
    rw_delay: float


class BatchArrays(NamedTuple):
    """Per environment (first axis ``B``): the channel's draws ``(B, P)``, the parts' draws
    ``(B, P, K)`` and loss state ``(B, S)``, the leaders ``(B, E)``; the loop's state
    (``ist (B, 8)`` int64, ``fst (B, 12)``), pending arrivals ``(B, Q)``, the ring of recent
    packets ``(B, R)``; the phase table ``(n_phases,)`` each."""

    exp_std: np.ndarray
    jitter_u: np.ndarray
    erase_u: np.ndarray
    mac_draws: np.ndarray
    loss_draws: np.ndarray
    loss_state: np.ndarray
    leaders: np.ndarray
    ist: np.ndarray
    fst: np.ndarray
    pend_t: np.ndarray
    pend_d: np.ndarray
    pend_j: np.ndarray
    ring_gen: np.ndarray
    ring_lost: np.ndarray
    phase_start: np.ndarray
    jit_lo: np.ndarray
    jit_hi: np.ndarray
    exp_mean: np.ndarray
    p_erase: np.ndarray


@njit(cache=True)
def _arrivals(b, limit_s, kp, a):
    """Environment ``b``'s pending arrivals at or before ``limit_s``, in (time, packet)
    order: each closes a piece of the ``D_hat`` violation and updates ``D_hat``."""
    ist, fst = a.ist, a.fst
    while ist[b, NPEND] > 0:
        npend = ist[b, NPEND]
        k = _earliest(a.pend_t[b], a.pend_j[b], npend)
        t = a.pend_t[b, k]
        if t > limit_s:
            return
        width = overlap_s_nb(fst[b, LAST_D], t, kp.w0, kp.w1)
        fst[b, AREA_D] = violation_area_nb(fst[b, AREA_D], width, fst[b, DHAT], kp.d_star_s)
        fst[b, LAST_D] = t
        fst[b, DHAT] = ewma_nb(fst[b, DHAT], a.pend_d[b, k], kp.alpha_l)
        npend -= 1
        a.pend_t[b, k] = a.pend_t[b, npend]
        a.pend_d[b, k] = a.pend_d[b, npend]
        a.pend_j[b, k] = a.pend_j[b, npend]
        ist[b, NPEND] = npend


@njit(cache=True)
def _transmit(b, n, t_ns, lead, kp, a, mac_fn, mac_c, loss_fn, loss_c, args, out):
    """Status and delay of environment ``b``'s packet ``n`` (the kernel's arithmetic)."""
    t_s = t_ns * 1e-9
    ph = phase_index_nb(t_s, a.phase_start)
    base = base_delay_s_nb(a.exp_std[b, n], a.jitter_u[b, n], a.exp_mean[ph], a.jit_lo[ph],
                           a.jit_hi[ph])  # fmt: skip
    args[0] = t_ns
    args[1] = lead
    args[2] = n
    args[3] = a.fst[b, PER_S]
    args[4] = kp.n_robots
    args[5] = kp.slot_ns
    args[6] = kp.frame_ns
    args[7] = kp.frame_s
    args[8] = a.mac_draws.shape[2]
    st = mac_fn(args.ctypes, mac_c.ctypes, a.mac_draws[b].ctypes, args.ctypes, out.ctypes)
    if st == DROPPED:
        return st, np.nan
    d = out[1] + base
    d = d + out[2]
    args[0] = n
    args[1] = a.erase_u[b, n]
    args[2] = a.p_erase[ph]
    args[3] = a.loss_state.shape[1]
    args[4] = a.loss_draws.shape[2]
    if loss_fn(args.ctypes, loss_c.ctypes, a.loss_draws[b].ctypes, a.loss_state[b].ctypes,
               out.ctypes) != 0:  # fmt: skip
        st = ERASED
    if st != ERASED and d > kp.d_max_s:
        st = LATE
    return st, d


@njit(cache=True)
def _generate(b, kp, a, mac_fn, mac_c, loss_fn, loss_c, args, out):
    """Generate environment ``b``'s next packet, queue its arrival and count it."""
    ist, fst = a.ist, a.fst
    n, t_ns = ist[b, N_PK], ist[b, T_NS]
    if n >= a.exp_std.shape[1]:
        raise ValueError("packet capacity exceeded")
    lead = a.leaders[b, min(t_ns // kp.trot_ns, a.leaders.shape[1] - 1)]
    st, d = _transmit(b, n, t_ns, lead, kp, a, mac_fn, mac_c, loss_fn, loss_c, args, out)
    if st != DROPPED and st != ERASED:
        q = ist[b, NPEND]
        if q >= a.pend_t.shape[1]:
            raise ValueError("too many packets in flight for the pending buffer")
        a.pend_t[b, q] = t_ns * 1e-9 + d
        a.pend_d[b, q] = d
        a.pend_j[b, q] = n
        ist[b, NPEND] = q + 1
    c, lost, has_d = packet_counts_nb(t_ns * 1e-9, st, kp.w0, kp.w1)
    ist[b, N_TOT] += c
    ist[b, N_LOST] += lost
    if has_d:
        fst[b, SUM_D] += d
        ist[b, N_DEL] += 1
    size = a.ring_gen.shape[1]
    a.ring_gen[b, n % size] = t_ns
    a.ring_lost[b, n % size] = 1 if st != DELIVERED else 0
    ist[b, N_PK] = n + 1
    ist[b, T_NS] = t_ns + ist[b, PER_NS]


@njit(cache=True)
def _run_to(b, t_stop, kp, a, mac_fn, mac_c, loss_fn, loss_c, args, out):
    """Every packet of ``b`` due before ``t_stop`` (ns), every arrival at or before it, and
    the pieces of the objective closed at ``t_stop``."""
    while a.ist[b, T_NS] < t_stop:
        _arrivals(b, a.ist[b, T_NS] * 1e-9, kp, a)
        _generate(b, kp, a, mac_fn, mac_c, loss_fn, loss_c, args, out)
    _arrivals(b, t_stop * 1e-9, kp, a)
    fst, t_s = a.fst, t_stop * 1e-9
    width_d = overlap_s_nb(fst[b, LAST_D], t_s, kp.w0, kp.w1)
    width_r = overlap_s_nb(fst[b, LAST_R], t_s, kp.w0, kp.w1)
    fst[b, AREA_D] = violation_area_nb(fst[b, AREA_D], width_d, fst[b, DHAT], kp.d_star_s)
    fst[b, AREA_R] = rate_area_nb(fst[b, AREA_R], width_r, kp.frame_s, fst[b, PER_S])
    fst[b, LAST_D] = t_s
    fst[b, LAST_R] = t_s


@njit(cache=True)
def _reward(b, kp, a):
    """Minus the weighted increment of the objective since the previous decision."""
    ist, fst = a.ist, a.fst
    now = objective_nb(fst[b, AREA_D], fst[b, AREA_R], ist[b, N_TOT], ist[b, N_LOST],
                       fst[b, SUM_D], ist[b, N_DEL], kp.w_d, kp.w_rate, kp.alpha, kp.beta,
                       kp.window_s)  # fmt: skip
    p = PREV
    r = -(
        kp.rw_d * (now[0] - fst[b, p])
        + kp.rw_rate * (now[1] - fst[b, p + 1])
        + kp.rw_loss * (now[2] - fst[b, p + 2])
        + kp.rw_delay * (now[3] - fst[b, p + 3])
    )
    for i in range(4):
        fst[b, p + i] = now[i]
    return r


@njit(cache=True)
def _observe(b, t_ns, kp, a, obs):
    """Row ``b`` of the observation at ``t_ns`` (the layout of ``observation_names``)."""
    dhat = a.fst[b, DHAT]
    obs[b, 0] = 0.0 if np.isnan(dhat) else dhat
    hi = t_ns - kp.d_max_ns
    obs[b, 1] = recent_loss_nb(a.ring_gen[b], a.ring_lost[b], a.ist[b, N_PK],
                               hi - kp.loss_window_ns, hi)  # fmt: skip
    obs[b, 2] = a.fst[b, PER_S]
    obs[b, 3] = (t_ns % kp.segment_ns) * 1e-9
    if kp.observe_phase:
        obs[b, 4] = phase_index_nb(t_ns * 1e-9, a.phase_start)


@njit(cache=True)
def reset_envs(kp, which, a, mac_fn, mac_c, loss_fn, loss_c, obs):
    """Start the environments ``which`` (their draws and loss state already loaded) and run
    each to its first decision; writes their rows of ``obs``."""
    args, out = np.zeros(10), np.zeros(4)
    for i in range(which.shape[0]):
        b = which[i]
        a.ist[b, :] = 0
        a.fst[b, :] = 0.0
        a.ist[b, PER_NS] = kp.period0_ns
        a.ist[b, TICK_NS] = kp.tick_ns
        a.fst[b, PER_S] = kp.period0_s
        a.fst[b, DHAT] = np.nan
        _run_to(b, kp.tick_ns, kp, a, mac_fn, mac_c, loss_fn, loss_c, args, out)
        _observe(b, kp.tick_ns, kp, a, obs)


@njit(cache=True)
def step_envs(kp, which, periods_s, a, mac_fn, mac_c, loss_fn, loss_c, obs, rewards, done):
    """One decision of each environment ``which``: the period ``periods_s[b]`` from its tick
    on, then run to the next tick (or the horizon: ``done[b]``); writes ``obs``, ``rewards``
    and ``done`` at rows ``b``. Returns the decision times reached ``(len(which),)`` ns."""
    args, out = np.zeros(10), np.zeros(4)
    t_end = np.empty(which.shape[0], np.int64)
    for i in range(which.shape[0]):
        b = which[i]
        p = periods_s[b]
        a.fst[b, PER_S] = p
        a.ist[b, PER_NS] = np.int64(np.round(p * 1e9))
        tick = a.ist[b, TICK_NS] + kp.tick_ns
        a.ist[b, TICK_NS] = tick
        last = tick >= kp.horizon_ns
        t_stop = kp.horizon_ns if last else tick
        _run_to(b, t_stop, kp, a, mac_fn, mac_c, loss_fn, loss_c, args, out)
        rewards[b] = _reward(b, kp, a)
        done[b] = last
        t_end[i] = t_stop
        _observe(b, t_stop, kp, a, obs)
    return t_end
