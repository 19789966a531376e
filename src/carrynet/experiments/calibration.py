"""Calibrate the parametric channel on observed packet logs (ns-3's, or the parametric model's
own for the round-trip test), and compare two sets of runs phase by phase.

The parametric delay is ``D = access + D_base + post`` (``docs/model.md`` §1): for TDMA,
``access`` is the slot wait ``D_sched`` and ``post`` the queueing term ``D_q``, both fixed by
the generation time, the sender and the period in force. :func:`model_offset_s` computes them
for each packet of a log with the MAC of the configuration the calibrated profile will run
under, so that the residual ``D - access - post`` is what ``D_base`` must reproduce; the fit
itself is :mod:`carrynet.analysis.calibrate`. A MAC is calibratable when its access delay is
deterministic given the packet: :data:`CALIBRATABLE_MACS` names them (add one with
:func:`register_calibratable`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import tomli_w

from carrynet.analysis.calibrate import ChannelFit, fit_channel
from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.net.episode import prepare
from carrynet.net.mac.tdma import to_ns
from carrynet.net.packets import DROPPED, ERASED, LATE, PacketLog, TxContext

#: MACs whose ``access`` and ``post`` terms are deterministic given the packet (so the fit can
#: subtract them); a random access (CSMA's backoff) is not.
CALIBRATABLE_MACS: set[str] = {"tdma"}


def register_calibratable(mac_name: str) -> None:
    """Declare that MAC ``mac_name``'s ``transmit`` is deterministic given the packet (and the
    run's MAC draws), so :func:`model_offset_s` may subtract it."""
    CALIBRATABLE_MACS.add(mac_name)


def check_calibratable(cfg: RunConfig) -> None:
    """A one-line :class:`ConfigError` when ``cfg``'s MAC has a random access delay."""
    if cfg.mac.name not in CALIBRATABLE_MACS:
        raise ConfigError(
            f"mac.name={cfg.mac.name!r} cannot be calibrated: its access delay is random in "
            f"the parametric model (calibratable: {', '.join(sorted(CALIBRATABLE_MACS))})"
        )


def period_at_s(log: PacketLog, t_s: np.ndarray) -> np.ndarray:
    """The sampling period in force at each time ``t_s`` ``(P,)`` (s), from the log's step
    series (a change at ``t`` applies to a packet generated at ``t``: the tick comes first)."""
    idx = np.searchsorted(log.ts_time_s, t_s, side="right") - 1
    return log.ts_s[np.clip(idx, 0, log.ts_s.shape[0] - 1)]


def model_offset_s(cfg: RunConfig, log: PacketLog) -> np.ndarray:
    """``access + post`` of each packet of ``log`` as ``cfg``'s MAC gives it in the
    parametric model (TDMA: ``D_sched + D_q`` at the period in force), ``(P,)`` s; nan where
    the MAC drops the packet."""
    check_calibratable(cfg)
    ep = prepare(cfg)
    impl, consts, draws = ep.mac.impl, ep.mac.consts, ep.mac.draws
    period = period_at_s(log, log.gen_time_s)
    slot_ns, frame_ns = to_ns(cfg.frame.slot_s), to_ns(cfg.frame_s)
    out = np.empty(log.n_packets)
    for j in range(log.n_packets):
        ctx = TxContext(to_ns(float(log.gen_time_s[j])), int(log.sender[j]), j,
                        float(period[j]), cfg.n_robots, slot_ns, frame_ns, cfg.frame_s)  # fmt: skip
        _, access_s, post_s, status = impl.transmit(ctx, consts, draws[min(j, len(draws) - 1)])
        out[j] = np.nan if status == DROPPED else access_s + post_s
    return out


@dataclass(frozen=True)
class Observations:
    """Per (packet, receiver) pair, ``(M,)``: generation time (s), delay (s; nan if never
    received), lost (never received), and the packet's model offset (s)."""

    gen_time_s: np.ndarray
    delay_s: np.ndarray
    lost: np.ndarray
    offset_s: np.ndarray

    @property
    def residual_s(self) -> np.ndarray:
        return self.delay_s - self.offset_s

    @staticmethod
    def concat(items: list[Observations]) -> Observations:
        return Observations(*(np.concatenate([getattr(o, f) for o in items])
                              for f in ("gen_time_s", "delay_s", "lost", "offset_s")))  # fmt: skip


def receiver_outcomes(log: PacketLog) -> tuple[np.ndarray, np.ndarray]:
    """``(status, delay_s)`` per (packet, receiver), ``(P, R)``: the log's per-receiver
    matrices when it has them (``rx_status``, ``rx_delay_s``), else its one fate per packet
    as one column (the parametric model: every receiver shares it)."""
    st = getattr(log, "rx_status", None)
    if st is not None:
        return np.asarray(st), np.asarray(log.rx_delay_s, dtype=np.float64)
    return log.status[:, None], log.delay_s[:, None]


def observations(cfg: RunConfig, log: PacketLog) -> Observations:
    """The pairs of one run's log with the model offset of ``cfg``'s MAC (``cfg`` is the
    parametric configuration the calibrated profile runs under; same team, frame and seed as
    the run). A pair is lost when erased or dropped; a late one is received."""
    st, d = receiver_outcomes(log)
    offset = model_offset_s(cfg, log)
    n_rx = st.shape[1]
    gen = np.repeat(log.gen_time_s, n_rx).reshape(st.shape)
    off = np.repeat(offset, n_rx).reshape(st.shape)
    lost = (st == ERASED) | (st == DROPPED)
    delay = np.where(lost, np.nan, d)
    return Observations(gen.ravel(), delay.ravel(), lost.ravel(), off.ravel())


def phase_windows(cfg: RunConfig) -> list[tuple[str, float, float]]:
    """``(name, start_s, end_s)`` of each phase of ``cfg``'s channel over the mission."""
    ph = cfg.channel.phases
    out = []
    for k, p in enumerate(ph):
        end = ph[k + 1].start_s if k + 1 < len(ph) else cfg.horizon_s
        if p.start_s < cfg.horizon_s:
            out.append((p.name or f"phase{k}", float(p.start_s), float(min(end, cfg.horizon_s))))
    return out


def fit_logs(
    cfg: RunConfig, logs: list[tuple[RunConfig, PacketLog]], method: str = "mle"
) -> ChannelFit:
    """Fit the channel to the logs ``(run configuration's seed, log)`` over the phase windows
    of ``cfg`` (the parametric target; each log's offsets use ``cfg`` at that log's seed)."""
    obs = Observations.concat(
        [observations(cfg.replace(seed=run_cfg.seed), log) for run_cfg, log in logs]
    )
    return fit_channel(obs.gen_time_s, obs.residual_s, obs.lost, phase_windows(cfg), method)


def profile_table(fit: ChannelFit) -> dict:
    """The calibrated ``[channel]`` table (``profile = "custom"``, ``p_loss``, phases), the
    layout ``carrynet run --config`` reads."""
    phases = [
        {"name": ph.name, "start_s": ph.start_s, "jitter_lo_s": ph.jitter_lo_s,
         "jitter_hi_s": ph.jitter_hi_s, "exp_mean_s": ph.exp_mean_s,
         "extra_loss": ph.extra_loss}
        for ph in fit.phases
    ]  # fmt: skip
    return {"channel": {"profile": "custom", "p_loss": fit.p_loss, "phases": phases}}


def profile_toml(fit: ChannelFit, header: list[str]) -> str:
    """:func:`profile_table` as TOML, after ``header`` as ``#`` comment lines (what it was
    fitted on, the per-phase sample sizes)."""
    lines = [f"# {h}" for h in header]
    for f in fit.fits:
        lines.append(f"# {f.name} [{f.start_s:g}, {f.end_s:g}) s: {f.n_pairs} pairs, "
                     f"{f.n_lost} lost, {f.delay.n} delays, fit {f.delay.method}")  # fmt: skip
    return "\n".join(lines) + "\n" + tomli_w.dumps(profile_table(fit))


def phase_stats(cfg: RunConfig, logs: list[PacketLog]) -> pd.DataFrame:
    """Per phase window of ``cfg``, over all pairs of ``logs``: ``pairs``, ``loss`` (erased,
    dropped or late: the metrics' ``loss_rate``), ``erased`` (never received), ``mean_delay_s``
    and ``p95_delay_s`` of the received pairs."""
    rows = []
    windows = phase_windows(cfg)
    per = [receiver_outcomes(log) + (log.gen_time_s,) for log in logs]
    for name, t0, t1 in windows:
        st_all, d_all = [], []
        for st, d, gen in per:
            sel = (gen >= t0) & (gen < t1)
            st_all.append(st[sel].ravel())
            d_all.append(d[sel].ravel())
        st = np.concatenate(st_all)
        d = np.concatenate(d_all)
        rx = (st != ERASED) & (st != DROPPED)
        dr = d[rx]
        rows.append({
            "phase": name, "start_s": t0, "end_s": t1, "pairs": int(st.size),
            "loss": float(np.mean(~rx | (st == LATE))) if st.size else np.nan,
            "erased": float(np.mean(~rx)) if st.size else np.nan,
            "mean_delay_s": float(np.mean(dr)) if dr.size else np.nan,
            "p95_delay_s": float(np.percentile(dr, 95)) if dr.size else np.nan,
        })  # fmt: skip
    return pd.DataFrame(rows)
