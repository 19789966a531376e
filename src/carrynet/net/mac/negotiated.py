"""TDMA with a negotiated slot handover (``mac.name = "tdma_negotiated"``).

At each leadership change (epoch ``e >= 1`` whose leader differs from epoch ``e - 1``'s, at
``t_h = e t_rot``) the new leader must first acquire its slot: it announces itself once per
frame from the first frame starting at or after ``t_h`` (frame ``k0 = ceil(t_h / T_f)``); each
announcement collides with probability ``p_collide`` and is repeated, and the leader needs
``handover_frames`` successful ones. With ``F`` failures (negative binomial, stream
``mac.negotiation``) the slot is acquired at the end of frame ``k0 + h + F - 1``:
``t_acq = (k0 + h + F) T_f``. A leader whose acquisition would complete at or after the end
of its tenure (the next change of leader, or the horizon) never acquires it (``t_acq = inf``).
The first leader and a leader that keeps the role need no negotiation (``t_acq = t_h``).

Packets the leader generates before ``t_acq``: ``while_acquiring = "defer"`` (default) sends
them in its first slot at or after ``t_acq`` (several deferred packets share it, as TDMA has no
queue between the leader's packets); ``"drop"`` drops them (never sent, no airtime). A packet
of a tenure that never acquires its slot is dropped in either mode. Announcements cost one slot
of airtime each, charged to the new leader (``charge_announcements``). The clock offset of
:mod:`carrynet.net.mac.tdma` applies to the data packets with the same parameters.

The MAC is not given the leader schedule, so :meth:`NegotiatedTdma.draws` rebuilds it from the
run's ``leadership`` stream (the same draws as the episode's) and puts the per-epoch
``t_acq`` in every row of its draws: ``(P, n_epochs [+ 2N])``, with the clock draws after it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from carrynet.config import RunConfig
from carrynet.net.channel import QUEUE_MODELS, queue_delay_s_nb
from carrynet.net.lazyjit import njit
from carrynet.net.leadership import leader_schedule
from carrynet.net.mac.base import MacBase, packet_airtime_s, register_mac
from carrynet.net.mac.tdma import TdmaParams, clock_draws, has_clock, slot_send, to_ns
from carrynet.net.packets import DROPPED, PacketLog, TxContext
from carrynet.params import param
from carrynet.rng import stream


@dataclass(frozen=True)
class NegotiatedParams(TdmaParams):
    """The cost of a handover, what happens to the new leader's packets meanwhile, and
    (inherited from TDMA) the clock error."""

    handover_frames: int = param(1, 0, 10**6, doc="successful announcement frames a new "
                                 "leader needs (0: today's TDMA)")  # fmt: skip
    p_collide: float = param(0.1, 0.0, 1.0, doc="probability an announcement collides (repeated)")
    while_acquiring: str = param(
        "defer", choices=("defer", "drop"), doc="the new leader's packets before t_acq"
    )
    charge_announcements: bool = param(True, doc="one slot of airtime per announcement frame")


def failed_announcements(params: NegotiatedParams, seed: int, n_epochs: int) -> np.ndarray:
    """``(n_epochs,)`` float: failed announcements ``F_e`` of a handover at each epoch's start,
    negative binomial (failures before ``handover_frames`` successes of probability
    ``1 - p_collide``), stream ``mac.negotiation``; ``inf`` when ``p_collide = 1``. Drawn for
    every epoch (used only where the leader changes), so the draws do not depend on the
    leader schedule."""
    h, p = params.handover_frames, params.p_collide
    if h == 0 or p == 0.0:
        return np.zeros(n_epochs)
    if p == 1.0:
        return np.full(n_epochs, np.inf)
    return stream(seed, "mac.negotiation").negative_binomial(h, 1.0 - p, n_epochs).astype(float)


class Handovers(NamedTuple):
    """Per epoch ``(n_epochs,)``: ``acq_ns`` (float ns: the tenure's acquisition time, its
    start when no negotiation, inf when never), ``k0`` (first announcement frame, int) and
    ``n_announce`` (announcement frames sent, capped at the tenure's end; 0 where the epoch
    starts no handover)."""

    acq_ns: np.ndarray
    k0: np.ndarray
    n_announce: np.ndarray


def handovers(params: NegotiatedParams, cfg: RunConfig, leaders: np.ndarray) -> Handovers:
    """The acquisition time of every tenure (maximal run of epochs with one leader) of the
    schedule ``leaders`` ``(n_epochs,)``, from :func:`failed_announcements`."""
    n_ep = leaders.shape[0]
    trot_ns, frame_ns = to_ns(cfg.leadership.t_rot_s), to_ns(cfg.frame_s)
    horizon_ns = to_ns(cfg.horizon_s)
    fails = failed_announcements(params, cfg.seed, n_ep)
    acq = np.zeros(n_ep)
    k0 = np.zeros(n_ep, dtype=np.int64)
    n_ann = np.zeros(n_ep, dtype=np.int64)
    starts = np.flatnonzero(np.r_[True, leaders[1:] != leaders[:-1]])
    ends = np.r_[starts[1:], n_ep]
    for e, e_end in zip(starts, ends, strict=True):
        t_h = int(e) * trot_ns
        acq[e:e_end] = t_h
        if e == 0 or params.handover_frames == 0:
            continue
        t_end = int(e_end) * trot_ns if e_end < n_ep else horizon_ns
        k0[e] = -(-t_h // frame_ns)
        n_frames = params.handover_frames + fails[e]  # float: inf when it never succeeds
        t_acq = (k0[e] + n_frames) * frame_ns
        acq[e:e_end] = t_acq if t_acq < t_end else np.inf
        last = -(-t_end // frame_ns)  # frames k < last start within the tenure
        n_ann[e] = int(min(n_frames, max(last - k0[e], 0)))
    return Handovers(acq, k0, n_ann)


class NegotiatedConsts(NamedTuple):
    """The TDMA constants (``queue_model`` a code of ``QUEUE_MODELS``), the epoch grid and the
    mode (``drop`` 1: drop while acquiring)."""

    queue_model: int
    clock: int
    guard_ns: int
    trot_ns: int
    n_epochs: int
    drop: int


@njit(cache=True)
def negotiated_transmit(ctx: TxContext, c: NegotiatedConsts, draws):
    """``draws = [t_acq (n_epochs, float ns), clock (2N, when c.clock)]``: TDMA from
    ``max(t, t_acq)`` of the packet's epoch, or dropped (see the module)."""
    acq = draws[min(ctx.t_ns // c.trot_ns, c.n_epochs - 1)]
    t_from = ctx.t_ns
    if ctx.t_ns < acq:
        if c.drop == 1 or math.isinf(acq):
            return np.nan, np.nan, 0.0, DROPPED
        t_from = int(acq)
    tx_s, access_s, status = slot_send(ctx.t_ns, t_from, ctx.sender, ctx.n_robots,
                                       ctx.slot_ns, ctx.frame_ns, c.clock, c.guard_ns, draws,
                                       c.n_epochs)  # fmt: skip
    post_s = queue_delay_s_nb(ctx.frame_s, ctx.period_s, c.queue_model)
    return tx_s, access_s, post_s, status


def _leaders(cfg: RunConfig) -> np.ndarray:
    """The run's leader schedule, rebuilt exactly as the episode draws it."""
    return leader_schedule(
        cfg.leadership, cfg.n_robots, cfg.horizon_s, stream(cfg.seed, "leadership")
    )


class NegotiatedTdma(MacBase):
    """TDMA in which a new leader first acquires its slot (module docstring)."""

    Params = NegotiatedParams
    compiled = negotiated_transmit

    def constants(self, params: NegotiatedParams, cfg: RunConfig) -> NegotiatedConsts:
        return NegotiatedConsts(
            queue_model=QUEUE_MODELS[cfg.channel.queue_model],
            clock=int(has_clock(params)),
            guard_ns=to_ns(cfg.frame.guard_s),
            trot_ns=to_ns(cfg.leadership.t_rot_s),
            n_epochs=_leaders(cfg).shape[0],
            drop=int(params.while_acquiring == "drop"),
        )

    def draws(self, params: NegotiatedParams, cfg: RunConfig, capacity: int) -> np.ndarray:
        """``(capacity, n_epochs [+ 2N])``, every row the per-epoch ``t_acq`` (ns) and the
        clock draws: ``8 (n_epochs + 2N) capacity`` bytes (1.5 MB for S2's 20 epochs)."""
        acq = handovers(params, cfg, _leaders(cfg)).acq_ns
        return np.tile(np.concatenate((acq, clock_draws(params, cfg))), (capacity, 1))

    def airtime_s(
        self, params: NegotiatedParams, cfg: RunConfig, log: PacketLog, selected: np.ndarray
    ) -> np.ndarray:
        """One slot per transmitted packet (``selected``), plus one slot per announcement
        frame starting in the evaluation window (``cfg.window_s``), charged to the new
        leader when ``charge_announcements``: ``(n_robots,)`` s."""
        air = packet_airtime_s(log, cfg.n_robots, selected, cfg.frame.slot_s)
        if not params.charge_announcements:
            return air
        ho = handovers(params, cfg, log.leaders)
        frame_ns = to_ns(cfg.frame_s)
        t0, t1 = cfg.window_s
        k_lo, k_hi = math.ceil(to_ns(t0) / frame_ns), math.ceil(to_ns(t1) / frame_ns)
        lo = np.maximum(ho.k0, k_lo)
        hi = np.minimum(ho.k0 + ho.n_announce, k_hi)
        n = np.where(ho.n_announce > 0, np.maximum(hi - lo, 0), 0)
        return air + np.bincount(log.leaders, weights=n, minlength=cfg.n_robots) * cfg.frame.slot_s


register_mac("tdma_negotiated", NegotiatedTdma())
