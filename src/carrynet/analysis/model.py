"""The model's deterministic parts, as the closed form needs them: generation times, the TDMA
slot wait, the queueing term, the slot grid of the period, the leader of each packet.

:mod:`carrynet.analysis` sits below :mod:`carrynet.net` in the layers (the oracle sampling
policy in :mod:`carrynet.net.oracle` imports it), so it cannot call the network's functions;
these are the same formulas, written from ``docs/model.md`` §1-§3, and
``tests/test_analyze.py`` checks each against its counterpart in :mod:`carrynet.net`
(``next_slot_ns``, ``queue_delay_s``, ``align_period_s``, ``phase_index``) and the whole
closed form against the simulator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from carrynet.config import RunConfig

NS_PER_S = 1_000_000_000
#: Cap of the offered load ``rho`` (eq. ``mdone``).
RHO_CAP = 0.95


def to_ns(t_s: float) -> int:
    """Seconds to integer nanoseconds (rounded), as the network does."""
    return int(round(t_s * NS_PER_S))


def queue_delay_s(frame_s: float, period_s: float, queue_model: str) -> float:
    """``D_q`` at a fixed period: ``rho T_f / (1 - rho)`` (``paper``) or half of it (``md1``),
    ``rho = min(0.95, T_f / T_s)``; 0 for ``none``."""
    if queue_model == "none":
        return 0.0
    rho = min(RHO_CAP, frame_s / period_s)
    d = rho * frame_s / (1.0 - rho)
    return d if queue_model == "paper" else 0.5 * d


def align_period_s(period_s: float, slot_s: float, t_min_s: float, t_max_s: float) -> float:
    """The FF+PI controller's applied period: clamp to ``[T_min, T_max]``, round up to whole
    slots within the bounds [A11]."""
    p = min(max(period_s, t_min_s), t_max_s)
    k = math.ceil(p / slot_s - 1e-9)
    if k * slot_s > t_max_s + 1e-12:
        k -= 1
    return max(k, 1) * slot_s


def slot_periods_s(cfg: RunConfig) -> np.ndarray:
    """Every period the FF+PI controller (and the oracle) can apply: the slot multiples
    ``k slot`` from ``align(T_min)`` to ``align(T_max)``, ``(n,)`` s increasing."""
    s, slot = cfg.sampling, cfg.frame.slot_s
    k0 = round(align_period_s(s.t_min_s, slot, s.t_min_s, s.t_max_s) / slot)
    k1 = round(align_period_s(s.t_max_s, slot, s.t_min_s, s.t_max_s) / slot)
    return np.array([k * slot for k in range(k0, k1 + 1)])


def phase_of(t_ns: np.ndarray, starts_s: np.ndarray) -> np.ndarray:
    """Phase of each time: the last phase whose start is ``<= t`` (t in s from ns, as the
    network compares), ``(n,)`` int."""
    return np.searchsorted(starts_s, np.asarray(t_ns) * 1e-9, side="right") - 1


def first_tick_ns(start_s: float, step_ns: int, min_steps: int) -> int:
    """The first multiple ``m step_ns`` (``m >= min_steps``) whose time in s is ``>= start_s``."""
    m = max(min_steps, -(-to_ns(start_s) // step_ns))
    while m * step_ns * 1e-9 < start_s:
        m += 1
    while m - 1 >= min_steps and (m - 1) * step_ns * 1e-9 >= start_s:
        m -= 1
    return m * step_ns


@dataclass(frozen=True)
class Schedule:
    """The deterministic generation schedule of a run.

    gen_ns: ``(n,)`` int64 generation times; period_s: ``(n,)`` the period in force at each
    (it gives ``D_q`` and the next generation); ts_time_s, ts_s: ``(m,)`` the step function
    ``T_s(t)`` (value from its time on), for ``J_rate``.
    """

    gen_ns: np.ndarray
    period_s: np.ndarray
    ts_time_s: np.ndarray
    ts_s: np.ndarray


def generation_schedule(
    horizon_ns: int, starts_s: np.ndarray, periods_s: Sequence[float], tick_ns: int
) -> Schedule:
    """Generation times under a per-phase period ``periods_s[k]`` (``(n_phases,)`` s).

    ``tick_ns > 0``: a policy that ticks every ``tick_ns`` (the first at ``tick_ns``) and
    returns the period of the phase active at the tick, starting with ``periods_s[0]`` (the
    oracle): the period changes at the first tick at or after each phase start. ``tick_ns = 0``:
    the period changes at the phase start itself (the idealised FF+PI steady state; with one
    period, the fixed policy). ``t_{j+1} = t_j + T_s(t_j)`` for ``t_j < horizon``.
    """
    if tick_ns > 0:
        change = [0] + [first_tick_ns(s, tick_ns, 1) for s in starts_s[1:]]
    else:
        change = [0] + [first_tick_ns(s, 1, 0) for s in starts_s[1:]]
    change.append(horizon_ns)
    gens, pers = [], []
    t = 0
    for k, p_s in enumerate(periods_s):
        end, p_ns = min(change[k + 1], horizon_ns), to_ns(p_s)
        g = np.arange(t, end, p_ns, dtype=np.int64) if t < end else np.zeros(0, np.int64)
        if g.size:
            t = int(g[-1]) + p_ns
        gens.append(g)
        pers.append(np.full(g.size, float(p_s)))
    return Schedule(
        gen_ns=np.concatenate(gens),
        period_s=np.concatenate(pers),
        ts_time_s=np.array(change[:-1], dtype=np.float64) * 1e-9,
        ts_s=np.asarray(periods_s, dtype=np.float64),
    )


def packet_leaders(cfg: RunConfig, gen_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sender of each packet as a distribution: ``(leaders (n, m) int, weights (m,))``.

    ``static``: ``static_leader`` (m = 1); ``round_robin``: ``static_leader + epoch`` mod N;
    ``random``: every robot with weight 1/N (m = N; each epoch's leader is uniform, so the
    law of each packet's slot wait is the uniform mixture over the N slots).
    """
    ld, n = cfg.leadership, cfg.n_robots
    if ld.policy == "random":
        return np.tile(np.arange(n), (gen_ns.size, 1)), np.full(n, 1.0 / n)
    if ld.policy == "round_robin":
        n_epochs = max(1, math.ceil(cfg.horizon_s / ld.t_rot_s - 1e-12))
        epoch = np.minimum(gen_ns // to_ns(ld.t_rot_s), n_epochs - 1)
        return ((ld.static_leader + epoch) % n)[:, None], np.ones(1)
    return np.full((gen_ns.size, 1), ld.static_leader), np.ones(1)


def slot_wait_ns(gen_ns: np.ndarray, slot_i: np.ndarray, slot_ns: int, frame_ns: int) -> np.ndarray:
    """``D_sched`` in ns: the start of slot ``i`` in the first frame ``k`` with
    ``k T_f + i slot >= t`` minus ``t``; gen_ns ``(n,)``, slot_i ``(n, m)`` -> ``(n, m)``."""
    t = np.asarray(gen_ns, dtype=np.int64)[:, None]
    offset = slot_i.astype(np.int64) * slot_ns
    k = -((offset - t) // frame_ns)
    return k * frame_ns + offset - t


def step_mean(t_s: np.ndarray, v: np.ndarray, t0: float, t1: float) -> float:
    """Time average over ``[t0, t1)`` of the step function ``v[k]`` from ``t_s[k]`` on
    (``t_s[0] <= t0`` or the first value holds before it)."""
    edges = np.concatenate(([t0], np.clip(t_s[1:], t0, t1), [t1]))
    return float(np.sum(np.diff(edges) * v) / (t1 - t0))
