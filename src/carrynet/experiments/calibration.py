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

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import tomli_w

from carrynet.analysis.calibrate import ChannelFit, fit_channel
from carrynet.api import run_config
from carrynet.config import RunConfig
from carrynet.cosim import Plants
from carrynet.errors import ConfigError
from carrynet.net.episode import prepare
from carrynet.net.mac.tdma import to_ns
from carrynet.net.packets import DROPPED, ERASED, LATE, SENDER, PacketLog, TxContext
from carrynet.ns3config import (  # ns3_profile re-exported
    NS3_PROFILE_SETTINGS,
    NS3_PROFILE_WINDOWS,
    NS3_PROFILES,
    ns3_profile,
)

#: How each calibratable MAC's parametric form is made deterministic given the packet, so that
#: the fit can subtract its ``access`` and ``post`` terms: the settings the calibrated
#: configuration runs with. TDMA's slot wait and ``D_q`` already are (none); CSMA's backoff and
#: collision are random, so its calibrated form turns them off (``p_busy = p_coll = 0``: no
#: backoff, no drop) and the fitted channel carries all of the observed access delay and loss.
CALIBRATION_FORMS: dict[str, dict[str, float]] = {
    "tdma": {},
    "csma": {"mac.params.p_busy": 0.0, "mac.params.p_coll": 0.0},
}


def register_calibratable(mac_name: str, settings: dict[str, float] | None = None) -> None:
    """Declare that MAC ``mac_name``'s ``transmit`` is deterministic given the packet (and the
    run's MAC draws) once ``settings`` (dotted ``mac.params.*`` keys) are applied, so that
    :func:`model_offset_s` may subtract it."""
    CALIBRATION_FORMS[mac_name] = dict(settings or {})


def check_calibratable(cfg: RunConfig) -> None:
    """A one-line :class:`ConfigError` when ``cfg``'s MAC has no calibration form."""
    if cfg.mac.name not in CALIBRATION_FORMS:
        raise ConfigError(
            f"mac.name={cfg.mac.name!r} cannot be calibrated: its access delay is random in "
            f"the parametric model (calibratable: {', '.join(sorted(CALIBRATION_FORMS))}; "
            "see carrynet.experiments.calibration.register_calibratable)"
        )


def calibration_target(cfg: RunConfig) -> RunConfig:
    """``cfg`` in its MAC's calibration form (:data:`CALIBRATION_FORMS`)."""
    check_calibratable(cfg)
    return cfg.with_overrides(CALIBRATION_FORMS[cfg.mac.name])


def period_at_s(log: PacketLog, t_s: np.ndarray) -> np.ndarray:
    """The sampling period in force at each time ``t_s`` ``(P,)`` (s), from the log's step
    series (a change at ``t`` applies to a packet generated at ``t``: the tick comes first)."""
    idx = np.searchsorted(log.ts_time_s, t_s, side="right") - 1
    return log.ts_s[np.clip(idx, 0, log.ts_s.shape[0] - 1)]


def model_offset_s(cfg: RunConfig, log: PacketLog) -> np.ndarray:
    """``access + post`` of each packet of ``log`` as ``cfg``'s MAC gives it in the
    parametric model (TDMA: ``D_sched + D_q`` at the period in force), ``(P,)`` s; nan where
    the MAC drops the packet. ``cfg`` must be in its calibration form
    (:func:`calibration_target`), where these terms are deterministic."""
    check_calibratable(cfg)
    if cfg.with_overrides(CALIBRATION_FORMS[cfg.mac.name]) != cfg:
        raise ConfigError(
            f"mac.name={cfg.mac.name!r}: calibrate its calibration form "
            f"({', '.join(f'{k}={v}' for k, v in CALIBRATION_FORMS[cfg.mac.name].items())})"
        )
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


def receiver_outcomes(log: PacketLog) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(status, delay_s, pair)`` per (packet, receiver), ``(P, R)``: the log's per-receiver
    outcomes when it has them (``rx_status``, ``rx_delay_s``; ``pair`` is False at the
    packet's own sender), else its one fate per packet as one column (the parametric model:
    every receiver shares it, so one column weighs each packet as the ``N - 1`` would)."""
    if log.per_receiver:
        st = np.asarray(log.rx_status)
        return st, np.asarray(log.rx_delay_s, dtype=np.float64), st != SENDER
    st = log.status[:, None]
    return st, log.delay_s[:, None], np.ones(st.shape, dtype=bool)


def observations(cfg: RunConfig, log: PacketLog) -> Observations:
    """The pairs of one run's log with the model offset of ``cfg``'s MAC (``cfg`` is the
    parametric configuration the calibrated profile runs under; same team, frame and seed as
    the run). A pair is lost when erased or dropped; a late one is received."""
    st, d, pair = receiver_outcomes(log)
    offset = model_offset_s(cfg, log)
    gen = np.broadcast_to(log.gen_time_s[:, None], st.shape)
    off = np.broadcast_to(offset[:, None], st.shape)
    lost = (st == ERASED) | (st == DROPPED)
    delay = np.where(lost, np.nan, d)
    return Observations(gen[pair], delay[pair], lost[pair], off[pair])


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


def profile_table(fit: ChannelFit, target: RunConfig) -> dict:
    """The calibrated ``[channel]`` table (``profile = "custom"``, ``p_loss``, the queue law
    of ``target``, the phases) and the ``[mac]`` of ``target``'s MAC's calibration form, if
    any: the layout ``carrynet run --config`` reads."""
    phases = [
        {"name": ph.name, "start_s": ph.start_s, "jitter_lo_s": ph.jitter_lo_s,
         "jitter_hi_s": ph.jitter_hi_s, "exp_mean_s": ph.exp_mean_s,
         "extra_loss": ph.extra_loss}
        for ph in fit.phases
    ]  # fmt: skip
    channel = {"profile": "custom", "p_loss": fit.p_loss,
               "queue_model": target.channel.queue_model, "phases": phases}  # fmt: skip
    out: dict = {"channel": channel}
    mac = target.mac.name
    form = CALIBRATION_FORMS.get(mac, {})
    if form:
        out["mac"] = {"name": mac, "params": {k.split(".")[-1]: v for k, v in form.items()}}
    return out


def profile_toml(fit: ChannelFit, target: RunConfig, header: list[str]) -> str:
    """:func:`profile_table` as TOML, after ``header`` as ``#`` comment lines (what it was
    fitted on, the per-phase sample sizes)."""
    lines = [f"# {h}" for h in header]
    for f in fit.fits:
        lines.append(f"# {f.name} [{f.start_s:g}, {f.end_s:g}) s: {f.n_pairs} pairs, "
                     f"{f.n_lost} lost, {f.delay.n} delays, fit {f.delay.method}")  # fmt: skip
    return "\n".join(lines) + "\n" + tomli_w.dumps(profile_table(fit, target))


def phase_stats(cfg: RunConfig, logs: list[PacketLog]) -> pd.DataFrame:
    """Per phase window of ``cfg``, over all pairs of ``logs``: ``pairs``, ``loss`` (erased,
    dropped or late: the metrics' ``loss_rate``), ``erased`` (never received), ``mean_delay_s``
    and ``p95_delay_s`` of the received pairs."""
    rows = []
    windows = phase_windows(cfg)
    per = [receiver_outcomes(log) + (log.gen_time_s,) for log in logs]
    for name, t0, t1 in windows:
        st_all, d_all = [], []
        for st, d, pair, gen in per:
            sel = ((gen >= t0) & (gen < t1))[:, None] & pair
            st_all.append(st[sel])
            d_all.append(d[sel])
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


def ns3_source(
    target: RunConfig, overrides: dict[str, Any] | None = None, profile: str | None = None
) -> RunConfig:
    """The ns-3 counterpart of the parametric configuration ``target``: the same scenario and
    settings under ``network.simulator = "ns3"`` and the ns-3 load profile ``profile``
    (default: the target profile's counterpart, ``nominal`` -> ``nominal-ns3``) with the
    ``[network.ns3]`` settings that profile is meant with (``NS3_PROFILE_SETTINGS``, e.g.
    ``edge-ns3``'s radio); ``overrides`` applied again last, so that ``network.ns3.*`` settings
    given by the user hold. ConfigError when ``profile`` is no ns-3 profile or does not share
    the target's phase windows (the fit compares them phase by phase)."""
    name = ns3_profile(target.channel.profile) if profile is None else profile
    if profile is not None:
        if profile not in NS3_PROFILES:
            raise ConfigError(
                f"--ns3-profile {profile!r} is not an ns-3 profile; choose one of "
                f"{', '.join(sorted(NS3_PROFILES))}"
            )
        windows = NS3_PROFILE_WINDOWS.get(profile, profile)
        if windows != target.channel.profile:
            raise ConfigError(
                f"--ns3-profile {profile!r} has the phase windows of {windows!r}, not of the "
                f"target profile {target.channel.profile!r}: add --profile {windows}"
            )
    ns3 = {
        "network.simulator": "ns3",
        "channel.profile": name,
        **{f"network.ns3.{k}": v for k, v in NS3_PROFILE_SETTINGS.get(name, {}).items()},
    }
    return target.with_overrides({**ns3, **(overrides or {})})


def run_logs(
    cfg: RunConfig,
    seeds: list[int],
    comm_only: bool,
    notify: Callable[[str], None] | None = None,
) -> list[tuple[RunConfig, PacketLog]]:
    """Run ``cfg`` at each seed (one process, plants reused): ``(run config, packet log)``."""
    plants = None if comm_only else Plants()
    out = []
    for s in seeds:
        run_cfg = cfg.replace(seed=s)
        t0 = time.perf_counter()
        res = run_config(run_cfg, comm_only=comm_only, plants=plants)
        if notify is not None:
            notify(f"{cfg.scenario} seed {s}: {time.perf_counter() - t0:.1f} s")
        out.append((run_cfg, res.log))
    return out


def calibrated_config(target: RunConfig, fit: ChannelFit) -> RunConfig:
    """``target`` with the fitted channel: its phases and ``p_loss``."""
    cfg = target.with_phases(fit.phases)
    return cfg.replace(channel=dataclasses.replace(cfg.channel, p_loss=fit.p_loss))


#: The round trip's tolerances: loss (absolute) and mean delay (relative), per phase.
LOSS_TOL = 0.02
MEAN_DELAY_RTOL = 0.10


def compare_phases(
    windows_cfg: RunConfig, reference: list[PacketLog], candidate: list[PacketLog]
) -> pd.DataFrame:
    """Per phase window of ``windows_cfg``: :func:`phase_stats` of ``reference`` (columns
    ``*_ref``) and ``candidate`` (``*_cal``), the loss difference and the mean delay's relative
    difference, and whether each is within :data:`LOSS_TOL` / :data:`MEAN_DELAY_RTOL`."""
    ref = phase_stats(windows_cfg, reference).set_index("phase")
    cal = phase_stats(windows_cfg, candidate).set_index("phase")
    out = ref[["start_s", "end_s"]].copy()
    for col in ("pairs", "loss", "erased", "mean_delay_s", "p95_delay_s"):
        out[f"{col}_ref"], out[f"{col}_cal"] = ref[col], cal[col]
    out["loss_diff"] = cal["loss"] - ref["loss"]
    out["mean_delay_rel"] = cal["mean_delay_s"] / ref["mean_delay_s"] - 1.0
    out["loss_ok"] = out["loss_diff"].abs() <= LOSS_TOL
    out["mean_delay_ok"] = out["mean_delay_rel"].abs() <= MEAN_DELAY_RTOL
    return out.reset_index()


@dataclass(frozen=True)
class Calibration:
    """A calibration: the fit, the calibrated configuration, the target it was fitted for
    (in its calibration form), and (when held-out seeds were
    run) the round trip of :func:`compare_phases`, source against calibrated."""

    fit: ChannelFit
    config: RunConfig
    target: RunConfig
    fit_seeds: tuple[int, ...]
    check_seeds: tuple[int, ...]
    round_trip: pd.DataFrame | None


def calibrate(
    source: RunConfig,
    target: RunConfig,
    seeds: list[int],
    check_seeds: list[int] = (),
    *,
    comm_only: bool = True,
    method: str = "mle",
    queue_model: str | None = None,
    notify: Callable[[str], None] | None = None,
) -> Calibration:
    """Run ``source`` (ns-3) at ``seeds``, fit ``target``'s (the parametric counterpart's)
    phases to it, and, at the held-out ``check_seeds``, run both ``source`` and the calibrated
    ``target`` and compare them per phase. ``target`` is taken in its MAC's calibration form
    (:func:`calibration_target`) and with ``queue_model`` (``channel.queue_model``) when
    given: ``none`` leaves ``D_base`` to carry every delay beyond the slot wait."""
    target = calibration_target(target)
    if queue_model is not None:
        target = target.with_overrides({"channel.queue_model": queue_model})
    fit = fit_logs(target, run_logs(source, list(seeds), comm_only, notify), method)
    cal = calibrated_config(target, fit)
    trip = None
    if check_seeds:
        ref = [log for _, log in run_logs(source, list(check_seeds), comm_only, notify)]
        got = [log for _, log in run_logs(cal, list(check_seeds), comm_only, notify)]
        trip = compare_phases(target, ref, got)
    return Calibration(fit, cal, target, tuple(seeds), tuple(check_seeds), trip)
