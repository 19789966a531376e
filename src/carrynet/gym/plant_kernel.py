"""One step of ``SamplingPeriod-v0`` with the plant, compiled: the decision's tick, the closed
loop's windows to the next tick (:func:`carrynet.closedloop.run_windows`), the running
objective, the plant's reward terms and the observation, with no Python and without the GIL
(``nogil``), so that threads step several environments at once.

It does what :meth:`carrynet.gym.SamplingPeriodEnv.step` does when the step ends at the next
decision, with the same arithmetic in the same order: the ledger of
:mod:`carrynet.gym.ledger` (its ``*_nb`` scalar functions), the sums of
:class:`carrynet.gym.base.PlantTerms` over the trace samples of the windows run
(:func:`force_imbalance_row`, :func:`lyapunov_row`: NumPy's summation order, so the same bits as
:func:`carrynet.metrics.force_imbalance` and :func:`carrynet.metrics.lyapunov`) and the
observation of ``_observe``. A step that ends otherwise (the horizon, a plant failure, a
network error) returns its code with the state as the closed loop left it, and the caller
finishes it in Python (:mod:`carrynet.gym.plant_batched`).

State per environment, in two arrays: ``lf`` (float, :data:`N_LF`) and ``li`` (int64,
:data:`N_LI`), the fields of :class:`~carrynet.gym.ledger.Ledger`, ``PlantTerms`` and the
environment's previous objective.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from carrynet.closedloop import AT_TICK, run_windows
from carrynet.gym.ledger import recent_loss_nb
from carrynet.gym.ledger_row import (  # the ledger's columns, re-exported for the batched env
    AREA_D,  # noqa: F401
    AREA_R,  # noqa: F401
    LAST_D,  # noqa: F401
    LAST_R,  # noqa: F401
    N_DEL,  # noqa: F401
    N_LFSTATE,
    N_LOST,  # noqa: F401
    N_LSTATE,
    N_TOT,  # noqa: F401
    PREV,
    ROWS,
    SUM_D,  # noqa: F401
    close_pieces,
    objective_step,
    read_packets,
    read_points,
)
from carrynet.gym.ledger_row import L_DHAT as DHAT  # noqa: F401  (for the batched env)
from carrynet.gym.ledger_row import TICK_NS as T_NS
from carrynet.net import stepped
from carrynet.net.channel import phase_index_nb

# float state: the ledger's (carrynet.gym.ledger_row: D_hat in force, areas, ends of their
# pieces, delay sum, the objective's parts at the previous decision), then the period in
# force, the plant terms at the previous decision (2) and their running sums
PERIOD, PPREV, SUM_IMB, SUM_V = N_LFSTATE, N_LFSTATE + 1, N_LFSTATE + 3, N_LFSTATE + 4
N_LF = N_LFSTATE + 5
# int state: the ledger's (the decision's time (ns), packet rows read, packets counted, lost,
# with a delay), then D_hat points read, trace samples read, trace samples in the window
POINTS, READ, N_WINDOW = N_LSTATE, N_LSTATE + 1, N_LSTATE + 2
N_LI = N_LSTATE + 3
#: ``parts`` columns: the increments of J_D, J_rate, C_loss, C_delay, J_imb, V
N_PARTS = 6


class PlantGymParams(NamedTuple):
    """The numbers of the objective, the reward and the observation, the same for every
    environment of a batch."""

    d_star_s: float
    frame_s: float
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
    rw_imb: float
    rw_v: float
    d_max_ns: int
    loss_window_ns: int
    segment_ns: int
    observe_phase: int
    err_cap_m: float
    horizon_s: float


#: the most terms :func:`pairwise_sum` adds (NumPy's pairwise block; so at most 64 robots)
MAX_TERMS = 128


@njit(cache=True)
def pairwise_sum(x, lo, n):
    """``sum(x[lo:lo+n])`` in the order of NumPy's pairwise summation (``x`` contiguous,
    ``n <= MAX_TERMS``): sequential below 8 terms, else 8 accumulators. (Beyond 128 NumPy
    splits in halves; a recursive form here broke numba's cache, so larger sums are not
    batched.)"""
    if n < 8:
        s = 0.0
        for i in range(lo, lo + n):
            s += x[i]
        return s
    r0, r1, r2, r3 = x[lo], x[lo + 1], x[lo + 2], x[lo + 3]
    r4, r5, r6, r7 = x[lo + 4], x[lo + 5], x[lo + 6], x[lo + 7]
    m = n - n % 8
    for i in range(lo + 8, lo + m, 8):
        r0 += x[i]
        r1 += x[i + 1]
        r2 += x[i + 2]
        r3 += x[i + 3]
        r4 += x[i + 4]
        r5 += x[i + 5]
        r6 += x[i + 6]
        r7 += x[i + 7]
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for i in range(lo + m, lo + n):
        s += x[i]
    return s


@njit(cache=True)
def force_imbalance_row(f, scratch):
    """``J_imb`` of one trace row ``f (N, 2)`` (N^2), as :func:`carrynet.metrics.force_imbalance`
    computes it: the mean over robots summed in order, the squared deviations summed
    pairwise. ``scratch (2N,)``."""
    n = f.shape[0]
    for c in range(2):
        s = f[0, c]
        for i in range(1, n):
            s += f[i, c]
        m = s / n
        for i in range(n):
            d = f[i, c] - m
            scratch[2 * i + c] = d * d
    return pairwise_sum(scratch, 0, 2 * n)


@njit(cache=True)
def lyapunov_row(p, v, scratch):
    """``V`` of one trace row (``p``, ``v`` ``(N, 2)``), as :func:`carrynet.metrics.lyapunov`."""
    n = p.shape[0]
    for i in range(n):
        for c in range(2):
            scratch[2 * i + c] = p[i, c] ** 2
    sp = pairwise_sum(scratch, 0, 2 * n)
    for i in range(n):
        for c in range(2):
            scratch[2 * i + c] = v[i, c] ** 2
    return sp + pairwise_sum(scratch, 0, 2 * n)


@njit(cache=True)
def _max_or_nan(x, lo, hi):
    """``np.max(x[lo:hi])`` (nan if one is nan)."""
    m = -np.inf
    for i in range(lo, hi):
        if np.isnan(x[i]):
            return np.nan
        if x[i] > m:
            m = x[i]
    return m


@njit(cache=True)
def ledger_update(t_end_ns, gp, a, lf, li, gen_ns, lost):
    """:meth:`Ledger.update` on the compiled loop's arrays ``a``: read its new packet rows and
    ``D_hat`` points, integrate to ``t_end_ns``."""
    read_packets(li, lf, a.gen_ns, a.status, a.delay_s, a.ist[stepped.N_PK], gp.w0, gp.w1,
                 gen_ns, lost)  # fmt: skip
    read_points(lf, a.dh_t, a.dh_v, li[POINTS], a.ist[stepped.N_DH], gp.w0, gp.w1,
                gp.d_star_s)  # fmt: skip
    li[POINTS] = a.ist[stepped.N_DH]
    close_pieces(lf, t_end_ns * 1e-9, gp.w0, gp.w1, gp.d_star_s, gp.frame_s, lf[PERIOD])


@njit(cache=True)
def plant_totals(k0, stride, dt, gp, lf, li, force, pos_err, vel_err, scratch):
    """``PlantTerms.totals``: add the trace samples of the windows run (those before step
    ``k0``) that lie in the evaluation window; ``(J_imb, V)`` so far."""
    n_run = -(-k0 // stride)
    j1 = min(n_run, force.shape[0])
    for j in range(li[READ], j1):
        t_s = (j * stride) * dt
        imb = force_imbalance_row(force[j], scratch)
        v = lyapunov_row(pos_err[j], vel_err[j], scratch)
        if gp.w0 <= t_s < gp.w1:
            lf[SUM_IMB] += imb
            lf[SUM_V] += v
    if j1 > li[READ]:
        li[READ] = j1
    return lf[SUM_IMB] / li[N_WINDOW], lf[SUM_V] / li[N_WINDOW]


@njit(cache=True)
def reward_parts(gp, lf, li, k0, stride, dt, force, pos_err, vel_err, scratch, parts):
    """``SamplingPeriodEnv._reward`` (no divergence): the reward; ``parts (6,)`` its
    increments."""
    r, now = objective_step(li, lf, gp)
    p = PREV
    for i in range(4):
        parts[i] = now[i] - lf[p + i]
        lf[p + i] = now[i]
    imb, v = plant_totals(k0, stride, dt, gp, lf, li, force, pos_err, vel_err, scratch)
    d_imb, d_v = imb - lf[PPREV], v - lf[PPREV + 1]
    r -= gp.rw_imb * d_imb + gp.rw_v * d_v + 0.0
    parts[4], parts[5] = d_imb, d_v
    lf[PPREV], lf[PPREV + 1] = imb, v
    return r


@njit(cache=True)
def observe(t_ns, gp, a, lf, li, gen_ns, lost, view, n_robots, obs):
    """``SamplingPeriodEnv._observe`` at ``t_ns`` with the window open (``view`` its start,
    :mod:`carrynet.net.view`): writes ``obs``."""
    dhat = a.fst[stepped.DHAT]
    obs[0] = 0.0 if np.isnan(dhat) else dhat
    hi = t_ns - gp.d_max_ns
    obs[1] = recent_loss_nb(gen_ns, lost, li[ROWS], hi - gp.loss_window_ns, hi)
    obs[2] = lf[PERIOD]
    obs[3] = (t_ns % gp.segment_ns) * 1e-9
    k = 4
    if gp.observe_phase:
        obs[4] = float(phase_index_nb(t_ns * 1e-9, a.phase_start))
        k = 5
    nr = n_robots
    err = _max_or_nan(view, 7 + 4 * nr, 7 + 5 * nr)
    age = _max_or_nan(view, 7 + 5 * nr, 7 + 6 * nr)
    obs[k] = gp.err_cap_m if not err <= gp.err_cap_m else max(err, 0.0)
    obs[k + 1] = gp.horizon_s if not age <= gp.horizon_s else max(age, 0.0)


@njit(cache=True, nogil=True)
def env_step(period_s, gp, wp, kp, a, cursor, ages, newest, u, view, ctx, qpos, qvel, rx, ry,
             directions, hw, lf, li, gen_ns, lost, force, pos_err, vel_err, obs,
             parts):  # fmt: skip
    """One decision of one environment: the period ``period_s`` from its tick ``li[T_NS]``
    on, the windows to the next tick; then (if the loop stands at it, :data:`AT_TICK`) the
    ledger, the reward and ``obs``: ``parts (N_PARTS + 2,)`` holds the increments, the reward
    and ``D_hat`` (nan before the first arrival). Returns the code of ``run_windows``."""
    a.samp_state[0] = period_s
    lf[PERIOD] = period_s
    code = run_windows(2**62, True, li[T_NS], wp, kp, a, cursor, ages, newest, u, view, ctx,
                       qpos, qvel, rx, ry, directions, hw)  # fmt: skip
    if code != AT_TICK:
        return code
    t_ns = cursor[3]
    li[T_NS] = t_ns
    ledger_update(t_ns, gp, a, lf, li, gen_ns, lost)
    scratch = np.empty(2 * rx.shape[0])
    parts[N_PARTS] = reward_parts(gp, lf, li, cursor[0], wp.stride, wp.dt, force, pos_err,
                                  vel_err, scratch, parts)  # fmt: skip
    parts[N_PARTS + 1] = a.fst[stepped.DHAT]
    observe(t_ns, gp, a, lf, li, gen_ns, lost, view, rx.shape[0], obs)
    return code
