"""CSMA with binary exponential backoff, the Baseline of §IV and [A7].

At backoff stage ``k = 0..n_bo`` the channel is sensed busy with probability ``p_busy``; a busy
stage waits ``U{0, ..., W0 2^k - 1} * tau_bo`` and tries again; a packet still finding the
channel busy at stage ``n_bo`` is dropped (never transmitted). Each packet backs off on its own
(no queue between the leader's packets, [A13]). A transmitted packet is lost to a collision
with probability ``p_coll``, independently of the channel, and uses ``airtime_s`` of airtime.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from carrynet.config import RunConfig
from carrynet.net.lazyjit import njit
from carrynet.net.mac.base import MacBase, packet_airtime_s, register_mac
from carrynet.net.packets import DELIVERED, DROPPED, PacketLog, TxContext
from carrynet.params import Params, param
from carrynet.rng import stream


def access(
    busy_u, backoff_u, p_busy: float, w0: int, max_stages: int, backoff_slot_s: float
) -> tuple[float, bool]:
    """Access delay of one packet from its raw draws.

    busy_u, backoff_u: (max_stages + 1,) uniforms on [0, 1). Stage ``k`` is busy iff
    ``busy_u[k] < p_busy``; its wait is ``floor(backoff_u[k] * W0 2^k)`` backoff slots.
    Returns ``(access_delay_s, dropped)``; a dropped packet has delay ``nan``.
    """
    wait_slots = 0
    for k in range(max_stages + 1):
        if busy_u[k] >= p_busy:
            return wait_slots * backoff_slot_s, False
        wait_slots += int(math.floor(backoff_u[k] * (w0 * 2**k)))
    return math.nan, True


access_nb = njit(cache=True)(access)


@dataclass(frozen=True)
class CsmaParams(Params):
    """[A7]: ``p_busy``, contention window ``w0``, ``max_stages`` (``n_bo``), backoff slot
    ``tau_bo``, collision probability ``p_coll`` and the airtime of one packet."""

    p_busy: float = param(0.30, 0.0, 1.0, doc="probability a backoff stage senses busy")
    backoff_slot_s: float = param(0.002, 0.0, None, lo_open=True, doc="tau_bo")
    max_stages: int = param(5, 0, 16, doc="n_bo: busy after stage n_bo means dropped")
    w0: int = param(2, 1, 1024, doc="contention window of stage 0")
    p_coll: float = param(0.03, 0.0, 1.0, doc="collision loss, independent of the channel")
    airtime_s: float = param(0.004, 0.0, None, doc="airtime of one packet (one TDMA slot)")


class CsmaConsts(NamedTuple):
    p_busy: float
    w0: int
    max_stages: int
    backoff_slot_s: float


@njit(cache=True)
def csma_transmit(ctx: TxContext, c: CsmaConsts, draws):
    """``draws = [busy_u (n_bo + 1), backoff_u (n_bo + 1)]``; transmission starts when the
    backoff ends."""
    k = c.max_stages + 1
    acc, dropped = access_nb(draws[:k], draws[k : 2 * k], c.p_busy, c.w0, c.max_stages,
                             c.backoff_slot_s)  # fmt: skip
    if dropped:
        return np.nan, np.nan, 0.0, DROPPED
    return ctx.t_ns * 1e-9 + acc, acc, 0.0, DELIVERED


class Csma(MacBase):
    """The Baseline's CSMA."""

    Params = CsmaParams
    compiled = csma_transmit

    def constants(self, params: CsmaParams, cfg: RunConfig) -> CsmaConsts:
        return CsmaConsts(params.p_busy, params.w0, params.max_stages, params.backoff_slot_s)

    def draws(self, params: CsmaParams, cfg: RunConfig, capacity: int) -> np.ndarray:
        """Streams ``csma.busy`` and ``csma.backoff``, ``(capacity, n_bo + 1)`` each."""
        stages = params.max_stages + 1
        busy = stream(cfg.seed, "csma.busy").random((capacity, stages))
        backoff = stream(cfg.seed, "csma.backoff").random((capacity, stages))
        return np.concatenate((busy, backoff), axis=1)

    def independent_loss(self, params: CsmaParams, cfg: RunConfig) -> float:
        return params.p_coll

    def airtime_s(
        self, params: CsmaParams, cfg: RunConfig, log: PacketLog, selected: np.ndarray
    ) -> np.ndarray:
        return packet_airtime_s(log, cfg.n_robots, selected, params.airtime_s)

    def ns3_release(self, ctx: TxContext, c: CsmaConsts, draws: np.ndarray) -> tuple[float, int]:
        """802.11 DCF alone: the packet goes to ns-3 when it is generated; carrier sense,
        backoff and collisions are ns-3's (this MAC's own parameters are not used)."""
        return ctx.t_ns * 1e-9, DELIVERED


register_mac("csma", Csma())
