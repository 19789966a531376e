"""The communication layer: sample times -> packet log, DESIGN §1.2-1.6.

:func:`simulate_network` draws the run's channel randomness from its named streams, builds the
leader schedule and runs the episode: in the compiled kernel (:mod:`carrynet.network_kernel`)
when the sampling policy and MAC are built-in, otherwise in the plain event loop
(:mod:`carrynet.network_reference`), which accepts any registered policy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from carrynet import network_kernel as nk
from carrynet.channel import QUEUE_MODELS
from carrynet.config import RunConfig
from carrynet.leadership import leader_schedule
from carrynet.mac.tdma import to_ns
from carrynet.profiles import PhaseTable
from carrynet.rng import stream
from carrynet.sampling import DelayAwareFFPI, FixedPeriod, align_period_s, make_policy

STATUS_NAMES = ("delivered", "erased", "late", "dropped")


@dataclass(frozen=True)
class ChannelDraws:
    """Raw random draws of one run, indexed by packet number ``j`` (common random numbers:
    packet ``j`` of every scenario run with the same seed sees the same draws).

    exp_std, jitter_u, erase_u: ``(P,)``; busy_u, backoff_u: ``(P, max_stages + 1)``
    (``(P, 0)`` for TDMA).
    """

    exp_std: np.ndarray
    jitter_u: np.ndarray
    erase_u: np.ndarray
    busy_u: np.ndarray
    backoff_u: np.ndarray

    @classmethod
    def draw(cls, cfg: RunConfig, capacity: int) -> ChannelDraws:
        seed = cfg.seed
        stages = cfg.csma.max_stages + 1
        if cfg.mac == "csma":
            busy = stream(seed, "csma.busy").random((capacity, stages))
            backoff = stream(seed, "csma.backoff").random((capacity, stages))
        else:
            busy = backoff = np.zeros((capacity, 0))  # TDMA never reads them
        return cls(
            exp_std=stream(seed, "delay.exp").standard_exponential(capacity),
            jitter_u=stream(seed, "delay.jitter").random(capacity),
            erase_u=stream(seed, "erasure").random(capacity),
            busy_u=busy,
            backoff_u=backoff,
        )


@dataclass(frozen=True)
class PacketLog:
    """Everything the network did in one run.

    Per packet (shape ``(n_packets,)``): ``gen_time_s``, ``sender`` (0-based robot),
    ``tx_time_s`` (slot start / end of backoff; nan if dropped), ``delay_s`` (drawn end-to-end
    delay; nan if dropped), ``status`` (0 delivered, 1 erased, 2 late, 3 dropped).
    Series (step functions, value holds from its time on): ``ts_time_s, ts_s`` (the period in
    force), ``dhat_time_s, dhat_s`` (EWMA delay estimate after each arrival). ``leaders``:
    leader of each rotation epoch of ``t_rot_s``.
    """

    gen_time_s: np.ndarray
    sender: np.ndarray
    tx_time_s: np.ndarray
    delay_s: np.ndarray
    status: np.ndarray
    ts_time_s: np.ndarray
    ts_s: np.ndarray
    dhat_time_s: np.ndarray
    dhat_s: np.ndarray
    leaders: np.ndarray
    t_rot_s: float
    horizon_s: float

    @property
    def n_packets(self) -> int:
        return int(self.gen_time_s.shape[0])

    @property
    def arrival_time_s(self) -> np.ndarray:
        """Arrival time of each packet (nan if dropped; erased ones would have arrived then)."""
        return self.gen_time_s + self.delay_s

    def leader_at(self, t_s: np.ndarray) -> np.ndarray:
        """Leader at each time: shape as ``t_s``."""
        idx = np.floor(np.asarray(t_s) / self.t_rot_s + 1e-12).astype(np.int64)
        return self.leaders[np.clip(idx, 0, self.leaders.shape[0] - 1)]

    def to_frame(self) -> pd.DataFrame:
        """One row per packet, units in the column names."""
        return pd.DataFrame(
            {
                "packet": np.arange(self.n_packets),
                "gen_time_s": self.gen_time_s,
                "sender": self.sender,
                "tx_time_s": self.tx_time_s,
                "delay_s": self.delay_s,
                "arrival_time_s": self.arrival_time_s,
                "status": pd.Categorical.from_codes(self.status.astype(np.int64), STATUS_NAMES),
            }
        )


def packet_capacity(cfg: RunConfig, policy: object) -> int:
    """Upper bound on the packets of one run, from the shortest period the policy can use."""
    if isinstance(policy, FixedPeriod):
        min_period = cfg.sampling.t_fixed_s
    elif isinstance(policy, DelayAwareFFPI):
        s = cfg.sampling
        min_period = min(
            s.t_fixed_s, align_period_s(s.t_min_s, cfg.tdma.slot_s, s.t_min_s, s.t_max_s)
        )
    else:
        min_period = getattr(policy, "min_period_s", cfg.tdma.slot_s)
    return math.floor(cfg.horizon_s / min_period * (1 + 1e-9)) + 2


def phase_table(cfg: RunConfig) -> PhaseTable:
    p_coll = cfg.csma.p_coll if cfg.mac == "csma" else 0.0
    return PhaseTable.from_phases(cfg.channel.phases, cfg.channel.p_loss, p_coll)


def simulate_network(cfg: RunConfig, *, force_reference: bool = False) -> PacketLog:
    """Run the communication layer of ``cfg`` alone (no plant): the packet log."""
    policy = make_policy(cfg)
    cap = packet_capacity(cfg, policy)
    draws = ChannelDraws.draw(cfg, cap)
    leaders = leader_schedule(
        cfg.leadership, cfg.n_robots, cfg.horizon_s, stream(cfg.seed, "leadership")
    )
    builtin = type(policy) in (FixedPeriod, DelayAwareFFPI) and cfg.mac in ("tdma", "csma")
    if force_reference or not builtin:
        from carrynet.network_reference import run_reference

        return run_reference(cfg, policy, draws, leaders)
    return _run_kernel(cfg, policy, draws, leaders)


def _run_kernel(
    cfg: RunConfig, policy: object, draws: ChannelDraws, leaders: np.ndarray
) -> PacketLog:
    s = cfg.sampling
    adaptive = isinstance(policy, DelayAwareFFPI)
    ip = np.zeros(nk.I_LEN, np.int64)
    ip[nk.I_HORIZON_NS] = to_ns(cfg.horizon_s)
    ip[nk.I_FRAME_NS] = to_ns(cfg.frame_s)
    ip[nk.I_SLOT_NS] = to_ns(cfg.tdma.slot_s)
    ip[nk.I_TROT_NS] = to_ns(cfg.leadership.t_rot_s)
    ip[nk.I_MAC] = nk.MAC_TDMA if cfg.mac == "tdma" else nk.MAC_CSMA
    ip[nk.I_QUEUE] = QUEUE_MODELS[cfg.channel.queue_model]
    ip[nk.I_SAMPLING] = 1 if adaptive else 0
    ip[nk.I_TS0_NS] = to_ns(policy.initial_period_s())
    ip[nk.I_TICK_NS] = to_ns(policy.tick_s) if adaptive else 1
    ip[nk.I_W0] = cfg.csma.w0
    ip[nk.I_STAGES] = cfg.csma.max_stages
    fp = np.zeros(nk.F_LEN, np.float64)
    fp[nk.F_DMAX] = cfg.channel.d_max_s
    fp[nk.F_FRAME] = cfg.frame_s
    fp[nk.F_SLOT] = cfg.tdma.slot_s
    fp[nk.F_ALPHA] = s.alpha_l
    fp[nk.F_TFF] = policy.t_ff_s if adaptive else 0.0
    fp[nk.F_TICK] = policy.tick_s if adaptive else 0.0
    fp[nk.F_TARGET] = s.target_s
    fp[nk.F_DEADBAND] = s.deadband_s
    fp[nk.F_KP] = s.kp
    fp[nk.F_KI] = s.ki
    fp[nk.F_GAMMA] = s.gamma
    fp[nk.F_BUP] = s.beta_up
    fp[nk.F_BDOWN] = s.beta_down
    fp[nk.F_TMIN] = s.t_min_s
    fp[nk.F_TMAX] = s.t_max_s
    fp[nk.F_PBUSY] = cfg.csma.p_busy
    fp[nk.F_BOSLOT] = cfg.csma.backoff_slot_s
    fp[nk.F_TS0] = policy.initial_period_s()
    ph = phase_table(cfg)
    (n, gen_ns, sender, tx_s, delay_s, status, n_ts, ts_t, ts_v, n_dh, dh_t, dh_v) = nk.run_episode(
        ip,
        fp,
        ph.start_s,
        ph.jitter_lo_s,
        ph.jitter_hi_s,
        ph.exp_mean_s,
        ph.p_erase,
        leaders,
        draws.exp_std,
        draws.jitter_u,
        draws.erase_u,
        draws.busy_u,
        draws.backoff_u,
    )
    return PacketLog(
        gen_time_s=gen_ns[:n] * 1e-9,
        sender=sender[:n],
        tx_time_s=tx_s[:n],
        delay_s=delay_s[:n],
        status=status[:n],
        ts_time_s=ts_t[:n_ts],
        ts_s=ts_v[:n_ts],
        dhat_time_s=dh_t[:n_dh],
        dhat_s=dh_v[:n_dh],
        leaders=leaders,
        t_rot_s=cfg.leadership.t_rot_s,
        horizon_s=cfg.horizon_s,
    )
