"""The running objective of one environment (:class:`carrynet.gym.ledger.Ledger`) as two
arrays, for the compiled batched forms (:mod:`carrynet.gym.kernel` without the plant,
:mod:`carrynet.gym.plant_kernel` with it): their common columns and the steps both take,
with the ledger's arithmetic in its order (its ``*_nb`` scalar functions).

``lst`` (int64): the decision's tick (ns), packet rows read, packets counted, lost, with a
delay (:data:`N_LSTATE` columns; a form may add its own after them). ``lfs`` (float):
``D_hat`` of the last point read, the two areas and the ends of their pieces, the delay sum,
the objective's parts at the previous decision (4) (:data:`N_LFSTATE` columns; likewise).
"""

from __future__ import annotations

from numba import njit

from carrynet.gym.ledger import (
    objective_nb,
    overlap_s_nb,
    packet_counts_nb,
    rate_area_nb,
    violation_area_nb,
)
from carrynet.net.packets import DELIVERED

TICK_NS, ROWS, N_TOT, N_LOST, N_DEL = range(5)
N_LSTATE = 5
L_DHAT, AREA_D, AREA_R, LAST_D, LAST_R, SUM_D, PREV = range(7)
N_LFSTATE = PREV + 4


@njit(cache=True)
def read_packets(lst, lfs, gen_ns, status, delay_s, hi, w0, w1, ring_gen, ring_lost):
    """Count the packet rows ``[lst[ROWS], hi)`` (their generation time (ns), status and
    delay): totals, losses and the delay sum of those in the window ``[w0, w1)``; each row's
    generation time and whether it was lost into the ring ``(R,)`` at ``row % R``."""
    size = ring_gen.shape[0]
    for j in range(lst[ROWS], hi):
        t_ns, st = gen_ns[j], status[j]
        c, lost, has_d = packet_counts_nb(t_ns * 1e-9, st, w0, w1)
        lst[N_TOT] += c
        lst[N_LOST] += lost
        if has_d:
            lfs[SUM_D] += delay_s[j]
            lst[N_DEL] += 1
        ring_gen[j % size] = t_ns
        ring_lost[j % size] = 1 if st != DELIVERED else 0
    lst[ROWS] = hi


@njit(cache=True)
def read_points(lfs, dh_t, dh_v, lo, hi, w0, w1, d_star_s):
    """Integrate the ``D_hat`` points ``[lo, hi)`` (times ``dh_t`` s, values ``dh_v``) into
    the violation area: each piece up to a point at the ``D_hat`` in force before it."""
    for k in range(lo, hi):
        width = overlap_s_nb(lfs[LAST_D], dh_t[k], w0, w1)
        lfs[AREA_D] = violation_area_nb(lfs[AREA_D], width, lfs[L_DHAT], d_star_s)
        lfs[LAST_D], lfs[L_DHAT] = dh_t[k], dh_v[k]


@njit(cache=True)
def close_pieces(lfs, t_s, w0, w1, d_star_s, frame_s, period_s):
    """Close both areas' pieces at ``t_s``: the violation area at the ``D_hat`` in force, the
    rate area at the period in force ``period_s``."""
    width_d = overlap_s_nb(lfs[LAST_D], t_s, w0, w1)
    width_r = overlap_s_nb(lfs[LAST_R], t_s, w0, w1)
    lfs[AREA_D] = violation_area_nb(lfs[AREA_D], width_d, lfs[L_DHAT], d_star_s)
    lfs[AREA_R] = rate_area_nb(lfs[AREA_R], width_r, frame_s, period_s)
    lfs[LAST_D] = t_s
    lfs[LAST_R] = t_s


@njit(cache=True)
def objective_step(lst, lfs, gp):
    """The objective's parts now and minus their weighted increment since the previous
    decision (``gp`` holds the objective's and the reward's weights): ``(reward, now)``; the
    caller stores ``now`` as the previous parts."""
    now = objective_nb(lfs[AREA_D], lfs[AREA_R], lst[N_TOT], lst[N_LOST], lfs[SUM_D],
                       lst[N_DEL], gp.w_d, gp.w_rate, gp.alpha, gp.beta,
                       gp.window_s)  # fmt: skip
    p = PREV
    r = -(
        gp.rw_d * (now[0] - lfs[p])
        + gp.rw_rate * (now[1] - lfs[p + 1])
        + gp.rw_loss * (now[2] - lfs[p + 2])
        + gp.rw_delay * (now[3] - lfs[p + 3])
    )
    return r, now
