"""One run of the network, prepared: its parts resolved from the registry, their constants,
states and random draws, the leader schedule (or the dynamic leadership policy) and the phase
table. Both event loops (the
compiled kernel and the plain reference loop) start from an :class:`Episode`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.net.channel import PhaseTable
from carrynet.net.leadership import is_dynamic, leader_schedule
from carrynet.net.mac.tdma import to_ns
from carrynet.net.packets import ChannelDraws
from carrynet.net.rules import check_constants
from carrynet.params import Params
from carrynet.parts import Part
from carrynet.rng import stream


@dataclass(frozen=True)
class PartRun:
    """A part as one run uses it: the registry entry, its parameters, constants, initial
    state ``(S,)`` and draws ``(P, K)``."""

    part: Part
    params: Params
    consts: NamedTuple
    state: np.ndarray
    draws: np.ndarray

    @property
    def impl(self) -> Any:
        return self.part.impl


@dataclass(frozen=True)
class Episode:
    """Everything one network episode needs, drawn from ``cfg.seed``."""

    cfg: RunConfig
    mac: PartRun
    loss: PartRun
    sampling: PartRun
    capacity: int
    draws: ChannelDraws
    leaders: np.ndarray
    phases: PhaseTable
    #: A dynamic leadership policy as the run uses it (None: a schedule policy, whose
    #: ``leaders`` were drawn before the run). With one, ``leaders`` ``(n_frames,)`` starts
    #: undecided (-1) and each event loop fills its own copy frame by frame.
    leadership: PartRun | None = None

    @property
    def compiled(self) -> bool:
        """True when every part has a compiled form, none reads the plant and the sampling
        policy does not trigger packets."""
        return (
            self.mac.part.compiled
            and self.loss.part.compiled
            and self.sampling.part.compiled
            and (self.leadership is None or self.leadership.part.compiled)
            and not self.reads_plant
            and not self.triggers
        )

    @property
    def epoch_ns(self) -> int:
        """Length of one entry of ``leaders``: ``t_rot`` for a schedule policy, the TDMA frame
        for a dynamic one."""
        cfg = self.cfg
        return to_ns(cfg.frame_s if self.leadership is not None else cfg.leadership.t_rot_s)

    @property
    def epoch_s(self) -> float:
        """:attr:`epoch_ns` in seconds as the packet log carries it (``t_rot_s`` itself for a
        schedule policy)."""
        if self.leadership is None:
            return self.cfg.leadership.t_rot_s
        return self.epoch_ns * 1e-9

    @property
    def reads_plant(self) -> bool:
        return bool(getattr(self.sampling.impl, "reads_plant", False))

    @property
    def triggers(self) -> bool:
        """True when the sampling policy may ask a tick to send now (plain loop only)."""
        return bool(getattr(self.sampling.impl, "triggers", False))

    @property
    def tick_s(self) -> float | None:
        return self.sampling.impl.tick_s(self.sampling.params, self.cfg)

    @property
    def initial_period_s(self) -> float:
        return self.sampling.impl.initial_period_s(self.sampling.params, self.cfg)


def packet_capacity(cfg: RunConfig, min_period_s: float) -> int:
    """Upper bound on the packets of one run, from the shortest period the policy can use."""
    return math.floor(cfg.horizon_s / min_period_s * (1 + 1e-9)) + 2


def prepare(cfg: RunConfig) -> Episode:
    """Resolve the parts of ``cfg`` and draw the run's randomness."""
    samp = cfg.sampling.part
    s_params = cfg.sampling.params
    capacity = packet_capacity(cfg, samp.impl.min_period_s(s_params, cfg))

    def part_run(part: Part, params: Params, with_state: bool) -> PartRun:
        impl = part.impl
        consts = impl.constants(params, cfg)
        check_constants(part, consts)  # a plain tuple: a ConfigError naming the rule
        state = impl.initial_state(params, cfg) if with_state else np.zeros(1)
        draws = impl.draws(params, cfg, capacity) if hasattr(impl, "draws") else None
        draws = np.zeros((capacity, 0)) if draws is None else draws
        return PartRun(
            part=part,
            params=params,
            consts=consts,
            state=np.ascontiguousarray(state, dtype=np.float64),
            draws=np.ascontiguousarray(draws, dtype=np.float64),
        )

    mac = part_run(cfg.mac.part, cfg.mac.params, with_state=False)
    loss = part_run(cfg.channel.part, cfg.channel.loss_params, with_state=True)
    sampling = part_run(samp, s_params, with_state=True)
    lead_part = cfg.leadership.part
    leadership = None
    if is_dynamic(lead_part):
        leadership = part_run(lead_part, cfg.leadership.params, with_state=True)
        leaders = np.full(-(-to_ns(cfg.horizon_s) // to_ns(cfg.frame_s)), -1, dtype=np.int64)
    else:
        leaders = leader_schedule(
            cfg.leadership, cfg.n_robots, cfg.horizon_s, stream(cfg.seed, "leadership")
        )
    p_mac = mac.impl.independent_loss(mac.params, cfg)
    phases = PhaseTable.from_phases(cfg.channel.phases, cfg.channel.p_loss, p_mac)
    if hasattr(loss.impl, "check"):  # a loss model may refuse phases it cannot produce
        loss.impl.check(loss.params, phases.p_erase)
    return Episode(
        cfg=cfg,
        mac=mac,
        loss=loss,
        sampling=sampling,
        capacity=capacity,
        draws=ChannelDraws.draw(cfg.seed, capacity),
        leaders=leaders,
        phases=phases,
        leadership=leadership,
    )


def check_comm_only(cfg: RunConfig, comm_only: bool) -> None:
    """Refuse, before any work, a communication-only run (``comm_only``) of a sampling policy
    that reads the plant (``reads_plant``): it needs the co-simulation. ConfigError. Also
    the network checks of :meth:`RunConfig.check_network` (simulator, profile, MAC)."""
    cfg.check_network()
    part = cfg.sampling.part
    if comm_only and getattr(part.impl, "reads_plant", False):
        raise ConfigError(
            f"sampling.policy={cfg.sampling.policy!r} reads the plant: it cannot run "
            "communication-only (drop --comm-only)"
        )
