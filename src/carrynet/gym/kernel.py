"""The batched communication-only episode: many environments of ``SamplingPeriod-v0``
advanced one decision (``K`` frames) at a time in one compiled call.

Each environment is one row of the event loop's batched arrays (:mod:`carrynet.net.stepped`,
the one compiled event loop, whose steps run on the row :func:`~carrynet.net.stepped.row`
gives), run with no tick of its own: a decision sets the period, and the loop runs to the next
decision (:func:`~carrynet.net.stepped.run_to`). The running objective of
:mod:`carrynet.gym.ledger` is then read from the packet rows and ``D_hat`` points that the
decision added, as the single environment's :class:`~carrynet.gym.ledger.Ledger` reads them,
so both give the same numbers (``tests/test_gym.py`` checks it step for step).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from carrynet.gym.ledger import recent_loss_nb
from carrynet.gym.ledger_row import (
    L_DHAT,
    N_LFSTATE,  # noqa: F401  (the ledger's columns, re-exported for the batched env)
    N_LSTATE,  # noqa: F401
    PREV,
    TICK_NS,
    close_pieces,
    objective_step,
    read_packets,
    read_points,
)
from carrynet.net import stepped
from carrynet.net.channel import phase_index_nb
from carrynet.net.stepped import DHAT, ERR, N_DH, N_PK, PER_NS, PER_S


class GymParams(NamedTuple):
    """The numbers of the decisions and the objective, the same for every environment (the
    event loop's own are a :class:`carrynet.net.stepped.LoopParams`)."""

    tick_ns: int
    d_max_ns: int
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


class LedgerArrays(NamedTuple):
    """Per environment (first axis ``B``): the ledger's state (``lst (B, 5)`` int64,
    ``lfs (B, 11)``) and the ring of its recent packets ``(B, R)``."""

    lst: np.ndarray
    lfs: np.ndarray
    ring_gen: np.ndarray
    ring_lost: np.ndarray


@njit(cache=True)
def _run(b, t_stop, kp, gp, a, g, view):
    """Run environment ``b``'s loop to ``t_stop`` (ns), then read what it added: count its
    new packets, integrate its new ``D_hat`` points (and drop them from the loop's series),
    close the pieces of the objective at ``t_stop``."""
    r = stepped.row(a, b)
    stepped.run_to(t_stop, kp, r, view)
    if r.ist[ERR] == stepped.ERR_CAPACITY:
        raise ValueError("packet capacity exceeded")
    if r.ist[ERR] != 0:
        raise ValueError("too many packets in flight for the pending buffer")
    lst, lfs = g.lst[b], g.lfs[b]
    read_packets(lst, lfs, r.gen_ns, r.status, r.delay_s, r.ist[N_PK], gp.w0, gp.w1,
                 g.ring_gen[b], g.ring_lost[b])  # fmt: skip
    read_points(lfs, r.dh_t, r.dh_v, 0, r.ist[N_DH], gp.w0, gp.w1, gp.d_star_s)
    r.ist[N_DH] = 0  # read: the series holds one decision's points at most
    close_pieces(lfs, t_stop * 1e-9, gp.w0, gp.w1, gp.d_star_s, kp.frame_s, r.fst[PER_S])


@njit(cache=True)
def _reward(b, gp, g):
    """Minus the weighted increment of the objective since the previous decision."""
    lfs = g.lfs[b]
    r, now = objective_step(g.lst[b], lfs, gp)
    for i in range(4):
        lfs[PREV + i] = now[i]
    return r


@njit(cache=True)
def _observe(b, t_ns, gp, a, g, obs):
    """Row ``b`` of the observation at ``t_ns`` (the layout of ``observation_names``)."""
    dhat = a.fst[b, DHAT]
    obs[b, 0] = 0.0 if np.isnan(dhat) else dhat
    hi = t_ns - gp.d_max_ns
    obs[b, 1] = recent_loss_nb(g.ring_gen[b], g.ring_lost[b], a.ist[b, N_PK],
                               hi - gp.loss_window_ns, hi)  # fmt: skip
    obs[b, 2] = a.fst[b, PER_S]
    obs[b, 3] = (t_ns % gp.segment_ns) * 1e-9
    if gp.observe_phase:
        obs[b, 4] = phase_index_nb(t_ns * 1e-9, a.phase_start)


@njit(cache=True)
def reset_envs(kp, gp, which, a, g, view, obs):
    """Start the environments ``which`` (their draws, loss state and leaders already loaded
    in ``a``, the batched :class:`~carrynet.net.stepped.LoopArrays`) and run each to its
    first decision; writes their rows of ``obs``."""
    for i in range(which.shape[0]):
        b = which[i]
        stepped.start(kp, stepped.row(a, b))
        g.lst[b, :] = 0
        g.lfs[b, :] = 0.0
        g.lfs[b, L_DHAT] = np.nan
        g.lst[b, TICK_NS] = gp.tick_ns
        _run(b, gp.tick_ns, kp, gp, a, g, view)
        _observe(b, gp.tick_ns, gp, a, g, obs)


@njit(cache=True)
def step_envs(kp, gp, which, periods_s, a, g, view, obs, rewards, done):
    """One decision of each environment ``which``: the period ``periods_s[b]`` from its tick
    on, then run to the next tick (or the horizon: ``done[b]``); writes ``obs``, ``rewards``
    and ``done`` at rows ``b``. Returns the decision times reached ``(len(which),)`` ns."""
    t_end = np.empty(which.shape[0], np.int64)
    for i in range(which.shape[0]):
        b = which[i]
        p = periods_s[b]
        a.fst[b, PER_S] = p
        a.ist[b, PER_NS] = np.int64(np.round(p * 1e9))
        tick = g.lst[b, TICK_NS] + gp.tick_ns
        g.lst[b, TICK_NS] = tick
        last = tick >= kp.horizon_ns
        t_stop = kp.horizon_ns if last else tick
        _run(b, t_stop, kp, gp, a, g, view)
        rewards[b] = _reward(b, gp, g)
        done[b] = last
        t_end[i] = t_stop
        _observe(b, t_stop, gp, a, g, obs)
    return t_end
