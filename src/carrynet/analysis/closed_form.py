"""The closed form of the communication metrics for a deterministic period schedule.

For each channel phase (``docs/model.md`` §1, §5; derivation in §9):

- the packets are the generation times of the schedule in the phase (and in the evaluation
  window), enumerated exactly;
- TDMA: the offset ``V = D_sched + D_q`` of each packet is exact (its slot wait from its
  generation time and sender, ``D_q`` from the period in force), so the offset law is the
  empirical law of the enumerated values; CSMA: ``V`` is the backoff, enumerated over the slot
  counts, and ``P(drop) = p_busy^(n_bo + 1)``;
- ``D = V + Exp(theta) + U[j0, j1]``; its mean, its 95th percentile, ``P(D <= D_max)``;
- loss ``= P(drop) + (1 - P(drop)) (p_erase + (1 - p_erase) P(D > D_max))`` with
  ``p_erase = 1 - (1 - min(1, p_loss + extra))(1 - p_MAC)``;
- ``C_comm = alpha loss + beta E[D | transmitted]``, ``J_rate = w_rate`` times the time
  average of ``T_f / T_s``, ``J_D = w_D E[max(0, D_hat - D*)^2]`` for the stationary EWMA
  under a normal approximation (:func:`~carrynet.analysis.distribution.ewma_excess_sq`).

The whole mission weights the per-packet quantities (loss, delay) by each phase's packets and
the time averages (``J_D``, ``J_rate``) by each phase's duration in the window.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from carrynet.analysis.distribution import (
    DelayLaw,
    csma_access,
    ewma_excess_sq,
    mixture_quantile,
)
from carrynet.analysis.model import (
    Schedule,
    generation_schedule,
    packet_leaders,
    phase_of,
    queue_delay_s,
    slot_wait_ns,
    step_mean,
    to_ns,
)
from carrynet.config import RunConfig
from carrynet.errors import ConfigError

#: What the closed form covers, by registry name.
MACS = ("tdma", "csma")
LOSS_MODELS = ("bernoulli",)
SAMPLING_POLICIES = ("fixed", "delay_aware", "oracle")
TDMA_LEADERSHIP = ("static", "round_robin", "random")
#: Keys of a result object (JSON), beside ``name``.
KEYS = (
    "start_s", "end_s", "period_s", "n_packets", "p_drop", "p_erase", "p_on_time", "loss_rate",
    "mean_delay_s", "p95_delay_s", "J_D", "J_rate", "C_loss", "C_delay", "C_comm", "J_combined",
)  # fmt: skip


def check_supported(cfg: RunConfig, what: str = "carrynet analyze", sampling: bool = True
                    ) -> None:  # fmt: skip
    """Raise :class:`ConfigError` (one line, naming the setting) unless the closed form
    covers ``cfg``: MAC tdma or csma, bernoulli loss, sampling fixed, delay_aware or oracle
    (not checked with ``sampling=False``: an evaluation at given periods), and under TDMA a
    static, round_robin or random leader."""
    checks: tuple[tuple[str, str, tuple[str, ...]], ...] = (
        ("mac.name", cfg.mac.name, MACS),
        ("channel.loss_model", cfg.channel.loss_model, LOSS_MODELS),
    )
    if sampling:
        checks += (("sampling.policy", cfg.sampling.policy, SAMPLING_POLICIES),)
    if cfg.mac.name == "tdma":
        checks += (("leadership.policy", cfg.leadership.policy, TDMA_LEADERSHIP),)
    for key, value, allowed in checks:
        if value not in allowed:
            raise ConfigError(
                f"{what} has no closed form for {key}={value!r} (it covers {', '.join(allowed)})"
            )


@dataclass(frozen=True)
class PhaseChannel:
    """What the closed form reads of one phase: window ``[start_s, end_s)``, ``theta``,
    jitter ``[lo, hi]`` (s) and the erasure probability of a transmitted packet."""

    index: int
    name: str
    start_s: float
    end_s: float
    theta_s: float
    lo_s: float
    hi_s: float
    p_erase: float


def phase_channels(cfg: RunConfig) -> list[PhaseChannel]:
    """The phases of ``cfg`` (``p_erase`` combined with the MAC's independent loss as
    ``1 - (1 - p)(1 - p_MAC)``, as the network's phase table does)."""
    phases = cfg.channel.phases
    p_mac = cfg.mac.part.impl.independent_loss(cfg.mac.params, cfg)
    out = []
    for k, ph in enumerate(phases):
        end = phases[k + 1].start_s if k + 1 < len(phases) else cfg.horizon_s
        p = min(1.0, cfg.channel.p_loss + ph.extra_loss)
        out.append(
            PhaseChannel(
                index=k,
                name=ph.name or f"phase {k}",
                start_s=ph.start_s,
                end_s=end,
                theta_s=ph.exp_mean_s,
                lo_s=ph.jitter_lo_s,
                hi_s=ph.jitter_hi_s,
                p_erase=1.0 - (1.0 - p) * (1.0 - p_mac),
            )
        )
    return out


@dataclass(frozen=True)
class Result:
    """The closed form of one phase (or, named ``mission``, of the whole window).

    n_packets: generated; p_drop: dropped by the MAC; p_erase: erased among transmitted;
    p_on_time: ``P(D <= D_max)`` among transmitted; loss_rate: not delivered among generated;
    mean/p95 delay over transmitted packets (s); the metrics of ``docs/model.md`` §5.
    period_s: the period of the phase (the mission: the time average of ``T_s``).
    """

    name: str
    start_s: float
    end_s: float
    period_s: float
    n_packets: int
    p_drop: float
    p_erase: float
    p_on_time: float
    loss_rate: float
    mean_delay_s: float
    p95_delay_s: float
    J_D: float
    J_rate: float
    C_loss: float
    C_delay: float
    C_comm: float
    J_combined: float
    law: DelayLaw | None = field(default=None, repr=False, compare=False)
    #: the phase's index in ``channel.phases`` (-1: the mission)
    index: int = -1
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """``name``, the :data:`KEYS` and the extras, as plain numbers."""
        out: dict[str, Any] = {"name": self.name}
        out.update({k: getattr(self, k) for k in KEYS})
        out.update(self.extra)
        return out


def phase_law(cfg: RunConfig, ch: PhaseChannel, gen_ns: np.ndarray, period_s: np.ndarray
              ) -> tuple[DelayLaw | None, float]:  # fmt: skip
    """``(law of D for a transmitted packet, P(drop))`` of the packets ``gen_ns`` ``(n,)``
    (periods in force ``period_s`` ``(n,)``) of phase ``ch``; the law is None when every
    packet is dropped."""
    if cfg.mac.name == "csma":
        mp = cfg.mac.params
        try:
            offsets, weights, p_drop = csma_access(
                mp.p_busy, mp.w0, mp.max_stages, mp.backoff_slot_s
            )
        except ValueError as exc:
            raise ConfigError(f"carrynet analyze: mac.params: {exc}") from None
        if weights.size == 0:
            return None, p_drop
        return DelayLaw(offsets, weights, ch.theta_s, ch.lo_s, ch.hi_s), p_drop
    leaders, _ = packet_leaders(cfg, gen_ns)  # equal weights: the samples are equally likely
    slot_ns, frame_ns = to_ns(cfg.frame.slot_s), to_ns(cfg.frame_s)
    wait_s = slot_wait_ns(gen_ns, leaders, slot_ns, frame_ns) * 1e-9
    periods, inverse = np.unique(period_s, return_inverse=True)
    dq = np.array([queue_delay_s(cfg.frame_s, p, cfg.channel.queue_model) for p in periods])
    offsets = wait_s + dq[inverse][:, None]
    return DelayLaw.from_samples(offsets, ch.theta_s, ch.lo_s, ch.hi_s), 0.0


def phase_result(cfg: RunConfig, ch: PhaseChannel, sched: Schedule, period_s: float,
                 t0: float, t1: float, p95: bool = True) -> Result | None:  # fmt: skip
    """The closed form of the packets of ``sched`` generated in ``[t0, t1)`` on phase ``ch``
    (None when there are none); ``J_rate`` over the same interval. ``p95=False`` skips the
    percentile (nan), which no objective needs."""
    t = sched.gen_ns * 1e-9
    sel = (t >= t0) & (t < t1)
    n = int(sel.sum())
    if n == 0 or t1 <= t0:
        return None
    law, p_drop = phase_law(cfg, ch, sched.gen_ns[sel], sched.period_s[sel])
    m, ch_cfg = cfg.metrics, cfg.channel
    if law is None:
        mean, q95, p_on, var = math.nan, math.nan, math.nan, math.nan
    else:
        mean, p_on, var = law.mean_s, law.cdf(ch_cfg.d_max_s), law.var_s2
        q95 = law.quantile(0.95) if p95 else math.nan
    p_lost_tx = ch.p_erase + (1.0 - ch.p_erase) * (1.0 - p_on) if law is not None else 1.0
    loss = p_drop + (1.0 - p_drop) * p_lost_tx
    j_d = m.w_d * ewma_excess_sq(mean, var, cfg.sampling.alpha_l, m.d_star_s)
    j_rate = m.w_rate * step_mean(sched.ts_time_s, cfg.frame_s / sched.ts_s, t0, t1)
    c_loss, c_delay = m.alpha * loss, m.beta * mean
    return Result(
        name=ch.name, start_s=t0, end_s=t1, period_s=period_s, n_packets=n, p_drop=p_drop,
        p_erase=ch.p_erase, p_on_time=p_on, loss_rate=loss, mean_delay_s=mean,
        p95_delay_s=q95, J_D=j_d, J_rate=j_rate, C_loss=c_loss, C_delay=c_delay,
        C_comm=c_loss + c_delay, J_combined=j_d + j_rate + c_loss + c_delay, law=law,
        index=ch.index,
    )  # fmt: skip


def phase_in_schedule(cfg: RunConfig, k: int, periods_s: list[float], tick_ns: int,
                      p95: bool = False) -> Result | None:  # fmt: skip
    """The closed form of phase ``k`` alone, in the schedule of the per-phase periods
    ``periods_s`` (``(n_phases,)`` s, switched as
    :func:`~carrynet.analysis.model.generation_schedule` says with ``tick_ns``): its packets
    are those of the whole run, so their slot waits continue from the earlier phases'
    generation times. None when the evaluation window misses the phase. What the oracle
    minimises and the steady state solves on, one phase at a time."""
    ch = phase_channels(cfg)[k]
    w0, w1 = cfg.window_s
    if min(ch.end_s, w1) <= max(ch.start_s, w0):
        return None
    starts = np.array([c.start_s for c in phase_channels(cfg)])
    sched = generation_schedule(to_ns(cfg.horizon_s), starts, periods_s, tick_ns)
    mask = phase_of(sched.gen_ns, starts) == k
    sub = dataclasses.replace(sched, gen_ns=sched.gen_ns[mask], period_s=sched.period_s[mask])
    return phase_result(cfg, ch, sub, periods_s[k], max(ch.start_s, w0), min(ch.end_s, w1), p95)


def evaluate(cfg: RunConfig, sched: Schedule, periods_s: list[float]) -> list[Result]:
    """The closed form of every phase the window overlaps, then the whole mission (last),
    for the schedule ``sched`` with per-phase periods ``periods_s``."""
    w0, w1 = cfg.window_s
    chans = phase_channels(cfg)
    starts = np.array([c.start_s for c in chans])
    ph = phase_of(sched.gen_ns, starts)
    phases = []
    for k, ch in enumerate(chans):
        mask = ph == k
        sub = dataclasses.replace(sched, gen_ns=sched.gen_ns[mask], period_s=sched.period_s[mask])
        res = phase_result(cfg, ch, sub, periods_s[k], max(ch.start_s, w0), min(ch.end_s, w1))
        if res is not None:
            phases.append(res)
    return [*phases, mission_result(cfg, phases, sched)]


def mission_result(cfg: RunConfig, phases: list[Result], sched: Schedule) -> Result:
    """The whole window: loss weighted by packets, delay statistics by transmitted packets
    (the 95th percentile of the mixture of the phases' laws), ``J_D`` by duration,
    ``J_rate`` as the time average of the schedule's ``T_f / T_s``."""
    w0, w1 = cfg.window_s
    m = cfg.metrics
    n = np.array([r.n_packets for r in phases], dtype=np.float64)
    tx = n * (1.0 - np.array([r.p_drop for r in phases]))
    dur = np.array([r.end_s - r.start_s for r in phases])
    sent = [(r.law, w) for r, w in zip(phases, tx, strict=True) if r.law is not None and w > 0]

    def by(weights: np.ndarray, key: str) -> float:
        vals = np.array([getattr(r, key) for r in phases])
        ok = weights > 0
        return float(np.dot(weights[ok], vals[ok]) / weights[ok].sum()) if ok.any() else math.nan

    loss, mean = by(n, "loss_rate"), by(tx, "mean_delay_s")
    p95 = (
        mixture_quantile([s[0] for s in sent], [s[1] / tx.sum() for s in sent], 0.95)
        if sent
        else math.nan
    )
    j_d = by(dur, "J_D")
    j_rate = m.w_rate * step_mean(sched.ts_time_s, cfg.frame_s / sched.ts_s, w0, w1)
    c_loss, c_delay = m.alpha * loss, m.beta * mean
    return Result(
        name="mission", start_s=w0, end_s=w1,
        period_s=step_mean(sched.ts_time_s, sched.ts_s, w0, w1), n_packets=int(n.sum()),
        p_drop=by(n, "p_drop"), p_erase=by(tx, "p_erase"), p_on_time=by(tx, "p_on_time"),
        loss_rate=loss, mean_delay_s=mean, p95_delay_s=p95, J_D=j_d, J_rate=j_rate,
        C_loss=c_loss, C_delay=c_delay, C_comm=c_loss + c_delay,
        J_combined=j_d + j_rate + c_loss + c_delay,
    )  # fmt: skip
