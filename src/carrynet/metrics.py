"""Pure metrics: packet log and plant trace -> numbers, §III-F (``docs/model.md``, "Metrics").

Time averages of step functions (``D_hat(t)``, ``T_s(t)``) are exact integrals over the
evaluation window divided by its length. ``D_hat`` is undefined before the first arrival and
counts as no violation there.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from carrynet.config import RunConfig
from carrynet.net.mac.base import packet_airtime_s
from carrynet.net.packets import DELIVERED, DROPPED, ERASED, LATE, SENDER, PacketLog


def step_mean(t_s: np.ndarray, v: np.ndarray, t0: float, t1: float, before: float = 0.0) -> float:
    """Time average over ``[t0, t1)`` of the step function that takes ``v[k]`` from ``t_s[k]``
    (sorted) until ``t_s[k+1]``, and ``before`` ahead of ``t_s[0]``."""
    if t1 <= t0:
        raise ValueError("empty evaluation window")
    edges = np.concatenate(([t0], np.clip(t_s, t0, t1), [t1]))
    vals = np.concatenate(([before], v))
    return float(np.sum(np.diff(edges) * vals) / (t1 - t0))


def jain(x: np.ndarray) -> float:
    """Jain's index ``(sum x)^2 / (N sum x^2)`` in ``[1/N, 1]`` (1 when all are zero)."""
    x = np.asarray(x, dtype=np.float64)
    s2 = float(np.sum(x * x))
    return 1.0 if s2 == 0 else float(np.sum(x) ** 2 / (x.size * s2))


def gini(x: np.ndarray) -> float:
    """Gini coefficient ``sum_ij |x_i - x_j| / (2 N^2 mean)`` in ``[0, (N-1)/N]``."""
    x = np.asarray(x, dtype=np.float64)
    m = float(np.mean(x))
    if m == 0:
        return 0.0
    return float(np.abs(x[:, None] - x[None, :]).sum() / (2 * x.size**2 * m))


def cov(x: np.ndarray) -> float:
    """Coefficient of variation: population standard deviation over mean."""
    x = np.asarray(x, dtype=np.float64)
    m = float(np.mean(x))
    return 0.0 if m == 0 else float(np.std(x) / m)


def airtime_s(log: PacketLog, n_robots: int, slot_s: float, t0: float, t1: float) -> np.ndarray:
    """Airtime of each robot ``(n_robots,)``: one slot per packet it transmitted in the window
    (a CSMA packet dropped before transmission uses none). ``comm_metrics`` asks the run's MAC
    instead, which charges TDMA and CSMA this way (CSMA with its ``airtime_s`` per packet)."""
    return packet_airtime_s(log, n_robots, _in_window(log, t0, t1), slot_s)


def leader_stints(leaders: np.ndarray, epoch_s: float, t0: float, t1: float) -> int:
    """Leadership stints in the window ``[t0, t1)``: maximal runs of one leader over the epochs
    (of ``epoch_s``; ``leaders`` ``(n_epochs,)``) that overlap the window. A schedule that
    draws the same robot twice in a row makes one stint of the two epochs."""
    lo = int(np.floor(t0 / epoch_s + 1e-9))
    hi = int(np.ceil(t1 / epoch_s - 1e-9))
    seg = leaders[max(lo, 0) : min(hi, leaders.shape[0])]
    return 1 + int(np.count_nonzero(seg[1:] != seg[:-1])) if seg.size else 0


def _in_window(log: PacketLog, t0: float, t1: float) -> np.ndarray:
    return (log.gen_time_s >= t0) & (log.gen_time_s < t1)


def every_packet_late(comm: dict[str, Any]) -> int:
    """1 when packets reached the receivers but every one after the deadline (none delivered
    in time, at least one late), else 0; from the counts of :func:`comm_metrics`. With the
    defaults it happens from N = 20 (S1, S2), where the TDMA frame and its queueing wait
    exceed ``D_max`` (docs/experiments.md, "Large N")."""
    return int(comm["packets_delivered"] == 0 and comm["packets_late"] > 0)


def comm_metrics(log: PacketLog, cfg: RunConfig) -> dict[str, float | int | list[float]]:
    """Packet counts, loss, delay statistics, ``J_D``, ``J_rate``, ``C_comm`` parts,
    ``J_combined``, airtime fairness and the leadership stints over the evaluation window."""
    t0, t1 = cfg.window_s
    sel = _in_window(log, t0, t1)
    st = log.status[sel]
    n_total = int(st.size)
    if log.per_receiver:  # per (packet, receiver): docs/model.md §5, "Per-receiver outcomes"
        return _per_receiver_metrics(log, cfg, sel)
    counts = {
        name: int(np.sum(st == code))
        for name, code in (
            ("delivered", DELIVERED),
            ("erased", ERASED),
            ("late", LATE),
            ("dropped", DROPPED),
        )
    }
    n_lost = counts["erased"] + counts["late"] + counts["dropped"]
    loss_rate = n_lost / n_total if n_total else float("nan")
    return {
        "packets_attempted": n_total,
        "packets_delivered": counts["delivered"],
        "packets_erased": counts["erased"],
        "packets_late": counts["late"],
        "packets_dropped": counts["dropped"],
        **_cost_terms(log, cfg, sel, loss_rate, log.delay_s[sel][st != DROPPED]),
    }


def _cost_terms(
    log: PacketLog, cfg: RunConfig, sel: np.ndarray, loss_rate: float, d: np.ndarray
) -> dict:
    """The summary from ``loss_rate`` on (delays, D_hat, the costs, airtime fairness), given
    the loss rate and the delays ``d`` ``(K,)`` s it is taken over (per packet or per
    (packet, receiver) pair) of the ``sel`` packets."""
    t0, t1 = cfg.window_s
    m = cfg.metrics
    mean_d = float(np.mean(d)) if d.size else float("nan")
    p95_d = float(np.percentile(d, 95)) if d.size else float("nan")
    # D_hat is nan where the controller has no estimate yet (before the first arrival, and
    # after a handover to a leader without one): no violation, 0 in the mean
    dhat = np.nan_to_num(log.dhat_s, nan=0.0)
    viol = np.fmax(0.0, log.dhat_s - m.d_star_s) ** 2
    j_d = m.w_d * step_mean(log.dhat_time_s, viol, t0, t1)
    j_rate = m.w_rate * step_mean(
        log.ts_time_s, cfg.frame_s / log.ts_s, t0, t1, before=cfg.frame_s / log.ts_s[0]
    )
    c_loss = m.alpha * loss_rate
    c_delay = m.beta * mean_d
    air = cfg.mac.part.impl.airtime_s(cfg.mac.params, cfg, log, sel)
    return {
        "loss_rate": loss_rate,
        "mean_delay_s": mean_d,
        "p95_delay_s": p95_d,
        "mean_ts_s": step_mean(log.ts_time_s, log.ts_s, t0, t1, before=log.ts_s[0]),
        "mean_dhat_s": step_mean(log.dhat_time_s, dhat, t0, t1),
        "J_D": j_d,
        "J_rate": j_rate,
        "C_loss": c_loss,
        "C_delay": c_delay,
        "C_comm": c_loss + c_delay,
        "J_combined": j_d + j_rate + c_loss + c_delay,
        "airtime_s": air.tolist(),
        "jain": jain(air),
        "gini": gini(air),
        "cov": cov(air),
        "leader_stints": leader_stints(log.leaders, log.t_rot_s, t0, t1),
    }


def receiver_outcomes(log: PacketLog, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(status, delay_s)`` of every (packet, receiver) pair of the ``sel`` packets (the
    sender of each excluded), flattened ``(K,)``; delay nan where it never arrived."""
    st = log.rx_status[sel]
    recv = st != SENDER
    return st[recv], log.rx_delay_s[sel][recv]


def _per_receiver_metrics(log: PacketLog, cfg: RunConfig, sel: np.ndarray) -> dict:
    """:func:`comm_metrics` with loss and delay over (packet, receiver) pairs: ``loss_rate``
    the share of pairs not delivered in time, ``mean_delay_s``/``p95_delay_s`` over the pairs
    that arrived (late ones included, as the parametric path includes late packets). The
    ``packets_*`` counts stay per packet (:func:`carrynet.net.ns3.loop.summarize_receivers`);
    ``receptions_*`` count the pairs."""
    st = log.status[sel]
    rx_st, rx_d = receiver_outcomes(log, sel)
    n_pairs = int(rx_st.size)
    n_lost = int(np.sum(rx_st != DELIVERED))
    loss_rate = n_lost / n_pairs if n_pairs else float("nan")
    return {
        "packets_attempted": int(st.size),
        "packets_delivered": int(np.sum(st == DELIVERED)),
        "packets_erased": int(np.sum(st == ERASED)),
        "packets_late": int(np.sum(st == LATE)),
        "packets_dropped": int(np.sum(st == DROPPED)),
        "receptions_expected": n_pairs,
        "receptions_delivered": int(np.sum(rx_st == DELIVERED)),
        "receptions_erased": int(np.sum(rx_st == ERASED)),
        "receptions_late": int(np.sum(rx_st == LATE)),
        **_cost_terms(log, cfg, sel, loss_rate, rx_d[np.isfinite(rx_d)]),
    }


def time_avg_delay_s(log: PacketLog, t0: float, t1: float) -> float:
    """The time average of the one-way delay ``D(t)``: the step function that takes each
    transmitted packet's delay (dropped CSMA packets have none) from its generation time until
    the next transmitted packet's, averaged over ``[t_first, t1)`` from the window's first
    transmitted packet (nan without one). At a fixed ``T_s`` it equals the per-packet mean up
    to the window's edges; with an adaptive ``T_s`` a packet weighs by the time until the
    next one (docs/model.md §5, "Readings")."""
    sel = _in_window(log, t0, t1) & (log.status != DROPPED)
    gen, d = log.gen_time_s[sel], log.delay_s[sel]
    if gen.size == 0:
        return float("nan")
    order = np.argsort(gen, kind="stable")
    gen, d = gen[order], d[order]
    if gen[0] >= t1:
        return float("nan")
    return step_mean(gen, d, float(gen[0]), t1)


def reading_comm_metrics(
    log: PacketLog, cfg: RunConfig, base: dict[str, float | int | list[float]]
) -> dict[str, float]:
    """The alternative reading of eq. ``ccomm`` with a time-averaged ``D̄``
    (:func:`time_avg_delay_s`): ``mean_delay_time_avg_s``, ``C_delay_time_avg``,
    ``C_comm_time_avg`` and ``J_combined_time_avg`` (``base``: :func:`comm_metrics` of the same
    log, whose ``J_D``, ``J_rate`` and ``C_loss`` are unchanged)."""
    t0, t1 = cfg.window_s
    d_bar = time_avg_delay_s(log, t0, t1)
    c_delay = cfg.metrics.beta * d_bar
    c_comm = float(base["C_loss"]) + c_delay
    return {
        "mean_delay_time_avg_s": d_bar,
        "C_delay_time_avg": c_delay,
        "C_comm_time_avg": c_comm,
        "J_combined_time_avg": float(base["J_D"])
        + float(base["J_rate"])
        + float(base["C_loss"])
        + c_delay,
    }


# ---- control metrics (plant trace) ----------------------------------------------------------
def force_imbalance(force_n: np.ndarray) -> np.ndarray:
    """``J_imb(t) = sum_i ||F_i - F_mean||^2``: force_n ``(T, N, 2)`` N -> ``(T,)`` N^2."""
    dev = force_n - force_n.mean(axis=1, keepdims=True)
    return np.sum(dev * dev, axis=(1, 2))


def lyapunov(pos_err_m: np.ndarray, vel_err_m_s: np.ndarray) -> np.ndarray:
    """``V(t) = sum_i ||x_i - x_i^des||^2 + ||v_i - v_att,i||^2``: ``(T, N, 2)`` -> ``(T,)``."""
    return np.sum(pos_err_m**2, axis=(1, 2)) + np.sum(vel_err_m_s**2, axis=(1, 2))


def segment_peaks(
    time_s: np.ndarray, x: np.ndarray, segment_s: float, n_segments: int
) -> np.ndarray:
    """Peak of ``x`` within each mission segment: ``(n_segments,)`` (nan for an empty one)."""
    seg = np.minimum((time_s / segment_s + 1e-9).astype(np.int64), n_segments - 1)
    out = np.full(n_segments, np.nan)
    np.fmax.at(out, seg, x)
    return out


def switch_areas(
    time_s: np.ndarray, j_imb: np.ndarray, dt_s: float, switch_s: np.ndarray, window_s: float
) -> np.ndarray:
    """Area of ``J_imb`` over ``[t_k, t_k + window_s)`` after each switch ``t_k``: the
    rectangle sum ``sum J_imb(t_i) dt_s`` of the samples ``t_i`` (spaced ``dt_s``) in the
    interval. time_s, j_imb ``(T,)``; switch_s ``(K,)``; returns ``(K,)`` N^2 s."""
    lo = np.searchsorted(time_s, switch_s - 1e-9, side="left")
    hi = np.searchsorted(time_s, switch_s + window_s - 1e-9, side="left")
    csum = np.concatenate(([0.0], np.cumsum(j_imb)))
    return (csum[hi] - csum[lo]) * dt_s


def switch_lags_s(
    time_s: np.ndarray, age_s: np.ndarray, switch_s: np.ndarray, window_s: float
) -> np.ndarray:
    """Time from each switch ``t_k`` until every robot applies a command generated at or
    after it: the first ``t >= t_k`` with ``min_i (t - age_i(t)) >= t_k`` (the leader's age is
    0), ``window_s`` when that does not happen within the window (censored).
    time_s ``(T,)`` sorted; age_s ``(T, N)``; switch_s ``(K,)``; returns ``(K,)`` s."""
    gen_min = time_s - np.max(age_s, axis=1)  # generation time of the oldest command in use
    out = np.full(switch_s.shape, window_s)
    for k, t_k in enumerate(switch_s):
        lo = np.searchsorted(time_s, t_k - 1e-9, side="left")
        hi = np.searchsorted(time_s, t_k + window_s - 1e-9, side="left")
        ok = np.nonzero(gen_min[lo:hi] >= t_k - 1e-9)[0]
        if ok.size:
            out[k] = time_s[lo + ok[0]] - t_k
    return out


def switch_times_s(cfg: RunConfig) -> np.ndarray:
    """The mission's direction switches (segment starts after the first) whose whole window
    ``[t_k, t_k + metrics.switch_window_s)`` lies in the evaluation window: ``(K,)`` s."""
    t0, t1 = cfg.window_s
    ms, w = cfg.mission, cfg.metrics.switch_window_s
    sw = np.arange(1, ms.n_segments) * ms.segment_s
    return sw[(sw >= t0) & (sw + w <= t1 + 1e-9)]


def control_metrics(
    time_s: np.ndarray,
    force_n: np.ndarray,
    pos_err_m: np.ndarray,
    vel_err_m_s: np.ndarray,
    cfg: RunConfig,
) -> dict[str, float | list[float]]:
    """``J_imb`` mean and per-segment peaks (raw and normalised by their mean), the mean area
    of ``J_imb`` over ``metrics.switch_window_s`` after each direction switch (N^2 s), ``V_ss`` mean
    and max after the first ``ss_fraction`` of the window, slope of the per-segment V peaks
    (least-squares line against segment index, in V per segment)."""
    t0, t1 = cfg.window_s
    sel = (time_s >= t0) & (time_s < t1)
    t = time_s[sel]
    j_imb = force_imbalance(force_n[sel])
    ms = cfg.mission
    peaks = segment_peaks(t, j_imb, ms.segment_s, ms.n_segments)
    peak_mean = float(np.nanmean(peaks))
    w = cfg.metrics.switch_window_s
    areas = switch_areas(t, j_imb, cfg.sim.trace_dt_s, switch_times_s(cfg), w)
    return {
        "J_imb_mean": float(np.mean(j_imb)),
        "J_imb_switch_area": float(np.mean(areas)) if areas.size else float("nan"),
        "J_imb_peak_mean": peak_mean,
        "J_imb_peaks": peaks.tolist(),
        "J_imb_peaks_norm": (peaks / peak_mean).tolist() if peak_mean > 0 else peaks.tolist(),
        **stability_metrics(time_s, pos_err_m, vel_err_m_s, cfg),
    }


def stability_metrics(
    time_s: np.ndarray,
    pos_err_m: np.ndarray,
    vel_err_m_s: np.ndarray,
    cfg: RunConfig,
    suffix: str = "",
) -> dict[str, float]:
    """``V_ss_mean``, ``V_ss_max`` (after the first ``ss_fraction`` of the window) and
    ``V_peak_slope`` of ``V(t)`` from the errors ``(T, N, 2)`` at ``time_s`` ``(T,)``; each name
    followed by ``suffix`` (the readings of ``docs/model.md`` §5 use ``_received``)."""
    t0, t1 = cfg.window_s
    sel = (time_s >= t0) & (time_s < t1)
    t = time_s[sel]
    v = lyapunov(pos_err_m[sel], vel_err_m_s[sel])
    ms = cfg.mission
    v_peaks = segment_peaks(t, v, ms.segment_s, ms.n_segments)
    ok = np.isfinite(v_peaks)
    slope = (
        float(np.polyfit(np.nonzero(ok)[0], v_peaks[ok], 1)[0]) if ok.sum() >= 2 else float("nan")
    )
    ss = t >= t0 + cfg.metrics.ss_fraction * (t1 - t0)
    return {
        f"V_ss_mean{suffix}": float(np.mean(v[ss])),
        f"V_ss_max{suffix}": float(np.max(v[ss])),
        f"V_peak_slope{suffix}": slope,
    }


#: The network metrics that ``metrics.per_phase`` adds per channel phase.
PHASE_METRICS = ("loss_rate", "mean_delay_s", "p95_delay_s", "mean_ts_s", "mean_dhat_s", "J_D",
                 "J_rate", "C_comm", "J_combined")  # fmt: skip


def phase_windows_s(cfg: RunConfig) -> list[tuple[str, float, float]]:
    """``(name, start_s, end_s)`` of each channel phase (by generation time) inside the
    evaluation window; a phase outside it is left out."""
    t0, t1 = cfg.window_s
    ph = cfg.channel.phases
    out = []
    for k, p in enumerate(ph):
        end = ph[k + 1].start_s if k + 1 < len(ph) else cfg.horizon_s
        a, b = max(t0, p.start_s), min(t1, end)
        if b > a:
            out.append((p.name or f"phase{k}", float(a), float(b)))
    return out


def phase_comm_metrics(log: PacketLog, cfg: RunConfig) -> dict[str, float]:
    """``<metric>@<phase>`` for each metric of :data:`PHASE_METRICS`: :func:`comm_metrics`
    with the evaluation window set to the phase's part of it (:func:`phase_windows_s`)."""
    out: dict[str, float] = {}
    for name, a, b in phase_windows_s(cfg):
        m = dataclasses.replace(cfg.metrics, window_start_s=a, window_end_s=b)
        sub = comm_metrics(log, dataclasses.replace(cfg, metrics=m))
        out.update({f"{key}@{name}": sub[key] for key in PHASE_METRICS})
    return out
