"""Delay components and the erasure decision of one packet, §III-C eq. ``delay_model``.

``D = D_sched + D_base + D_q`` with ``D_base = Exp(mean theta) + U[j0, j1]`` drawn from the
packet's phase (by generation time) and ``D_q`` the queueing term of eq. ``mdone``. The plain
functions here are the specification; :mod:`carrynet.network_kernel` compiles the same
functions with numba (``*_nb``), and the reference event loop calls them as they are.
"""

from __future__ import annotations

from numba import njit

#: Queueing-delay laws: the paper's printed form and the textbook M/D/1 mean wait.
QUEUE_MODELS = {"paper": 0, "md1": 1}
RHO_CAP = 0.95


def utilisation(frame_s: float, period_s: float) -> float:
    """Offered load ``rho = min(0.95, T_f / T_s)`` (eq. ``mdone``)."""
    return min(RHO_CAP, frame_s / period_s)


def queue_delay_s(frame_s: float, period_s: float, model: int) -> float:
    """``D_q``: paper ``rho T_f / (1 - rho)``; textbook M/D/1 ``rho T_f / (2 (1 - rho))``."""
    rho = min(RHO_CAP, frame_s / period_s)
    if model == 0:
        return rho * frame_s / (1.0 - rho)
    return rho * frame_s / (2.0 * (1.0 - rho))


def phase_index(t_s: float, phase_start_s) -> int:
    """Index of the phase active at ``t_s``: the last phase whose start is ``<= t_s``."""
    k = 0
    for i in range(phase_start_s.shape[0]):
        if phase_start_s[i] <= t_s:
            k = i
    return k


def base_delay_s(
    exp_std: float, jitter_u: float, exp_mean_s: float, jitter_lo_s: float, jitter_hi_s: float
) -> float:
    """``D_base = theta * E + j0 + (j1 - j0) U`` from a standard exponential ``E`` and a
    uniform ``U`` on [0, 1) (the raw draws are shared by all scenarios of one seed)."""
    return exp_mean_s * exp_std + (jitter_lo_s + (jitter_hi_s - jitter_lo_s) * jitter_u)


utilisation_nb = njit(cache=True)(utilisation)
queue_delay_s_nb = njit(cache=True)(queue_delay_s)
phase_index_nb = njit(cache=True)(phase_index)
base_delay_s_nb = njit(cache=True)(base_delay_s)
