"""The channel: delay components and erasure probability per phase, §III-C eq. ``delay_model``.

``D = D_access + D_base + D_post``: the MAC gives the access delay (the TDMA slot wait, the
CSMA backoff) and the term after it (TDMA: the queueing term ``D_q`` of eq. ``mdone``);
``D_base = Exp(mean theta) + U[j0, j1]`` is drawn from the packet's phase (by generation
time). The plain functions here are the specification; the compiled event loop
(:mod:`carrynet.net.stepped`) runs the same functions compiled with numba (``*_nb``), and the
reference loop (:mod:`carrynet.net.reference`) calls them as they are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from carrynet.net.lazyjit import njit
from carrynet.profiles import Phase

#: Queueing-delay laws: the paper's printed form and the textbook M/D/1 mean wait.
QUEUE_MODELS = {"paper": 0, "md1": 1, "none": 2}
RHO_CAP = 0.95


def utilisation(frame_s: float, period_s: float) -> float:
    """Offered load ``rho = min(0.95, T_f / T_s)`` (eq. ``mdone``)."""
    return min(RHO_CAP, frame_s / period_s)


def queue_delay_s(frame_s: float, period_s: float, model: int) -> float:
    """``D_q``: paper ``rho T_f / (1 - rho)``; textbook M/D/1 ``rho T_f / (2 (1 - rho))``;
    ``none`` (2): 0, for a channel whose ``D_base`` carries the queueing (a calibrated one)."""
    if model == 2:
        return 0.0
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


@dataclass(frozen=True)
class PhaseTable:
    """Phases as arrays for the kernels; all arrays have shape ``(n_phases,)``."""

    start_s: np.ndarray
    jitter_lo_s: np.ndarray
    jitter_hi_s: np.ndarray
    exp_mean_s: np.ndarray
    p_erase: np.ndarray

    @classmethod
    def from_phases(
        cls, phases: tuple[Phase, ...], p_loss: float, p_extra_independent: float = 0.0
    ) -> PhaseTable:
        """``p_erase = min(1, p_loss + extra)``, then combined with a loss independent of the
        channel that the MAC adds (the CSMA collision, [A7]) as ``1 - (1-p)(1-p_coll)``."""
        p = np.minimum(1.0, p_loss + np.array([ph.extra_loss for ph in phases]))
        p = 1.0 - (1.0 - p) * (1.0 - p_extra_independent)
        return cls(
            start_s=np.array([ph.start_s for ph in phases], dtype=np.float64),
            jitter_lo_s=np.array([ph.jitter_lo_s for ph in phases], dtype=np.float64),
            jitter_hi_s=np.array([ph.jitter_hi_s for ph in phases], dtype=np.float64),
            exp_mean_s=np.array([ph.exp_mean_s for ph in phases], dtype=np.float64),
            p_erase=p.astype(np.float64),
        )
