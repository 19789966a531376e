"""TDMA, §III-C: the leader sends in its own slot of the frame, optionally with clock offsets.

Frame ``T_f = N * slot + guard``. Slot ``i`` (0-based robot index, the paper's slot ``i+1``) of
frame ``k`` starts at ``k T_f + i * slot``. A packet generated at ``t`` leaves at the start of
its sender's next slot at or after ``t`` (``D_sched``, eq. ``delay_model``), and the queueing
term ``D_q`` of eq. ``mdone`` follows ``D_base``. Times are integer nanoseconds so that "at or
after" is exact. Airtime: one slot per packet.

Clock offset (``[mac.params] clock_sigma_s, clock_drift_ppm_sigma``, both 0 by default, which
is the paper's exact schedule): robot ``i`` starts its slot ``s`` (nominal, on the grid above)
at ``s + delta_i(s)``, ``delta_i(t) = o_i + d_i t``, with ``o_i ~ N(0, sigma)`` and
``d_i ~ N(0, sigma_d) ppm`` drawn once per run (stream ``mac.clock``). The packet takes the
first slot whose actual start is at or after its generation time, and is erased iff
``|delta_i| > T_g / 2`` at that slot (docs/model.md, "Negotiated slot handover and clock
offset"). The code here is shared with :mod:`carrynet.net.mac.negotiated`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from carrynet.config import RunConfig
from carrynet.net.channel import QUEUE_MODELS, queue_delay_s_nb
from carrynet.net.lazyjit import njit
from carrynet.net.mac.base import MacBase, register_mac
from carrynet.net.packets import DELIVERED, ERASED, TxContext
from carrynet.params import Params, param
from carrynet.rng import stream

NS_PER_S = 1_000_000_000


def to_ns(t_s: float) -> int:
    """Seconds to integer nanoseconds (rounded)."""
    return int(round(t_s * NS_PER_S))


def slot_start_ns(frame_k: int, slot_i: int, slot_ns: int, frame_ns: int) -> int:
    """Start of slot ``slot_i`` (0-based) in frame ``frame_k``."""
    return frame_k * frame_ns + slot_i * slot_ns


def next_slot_ns(t_ns: int, slot_i: int, slot_ns: int, frame_ns: int) -> int:
    """Start of the first slot ``slot_i`` at or after ``t_ns``:
    ``k = ceil((t - i*slot) / T_f)``, ``t_tx = k T_f + i*slot``."""
    offset = slot_i * slot_ns
    k = -((offset - t_ns) // frame_ns)  # ceil division for integers
    return k * frame_ns + offset


next_slot_ns_nb = njit(cache=True)(next_slot_ns)


@dataclass(frozen=True)
class TdmaParams(Params):
    """Per-robot clock error against the frame, drawn once per run (0, 0: the exact grid)."""

    clock_sigma_s: float = param(0.0, 0.0, None, doc="std of each robot's clock offset o_i, s")
    clock_drift_ppm_sigma: float = param(
        0.0, 0.0, 1000.0, doc="std of each robot's clock drift d_i, ppm (offset o_i + d_i t)"
    )


def has_clock(params: TdmaParams) -> bool:
    """True when the clock error is on (either standard deviation above 0)."""
    return params.clock_sigma_s > 0 or params.clock_drift_ppm_sigma > 0


def clock_draws(params: TdmaParams, cfg: RunConfig) -> np.ndarray:
    """``(2N,)``: offsets ``o_i`` in ns, then drifts ``d_i`` (dimensionless, ppm * 1e-6), from
    one ``(2, N)`` standard normal draw of stream ``mac.clock`` (so changing a sigma only
    rescales the same draws). Empty ``(0,)`` when the clock error is off (nothing drawn)."""
    if not has_clock(params):
        return np.zeros(0)
    z = stream(cfg.seed, "mac.clock").standard_normal((2, cfg.n_robots))
    return np.concatenate((z[0] * params.clock_sigma_s * NS_PER_S,
                           z[1] * params.clock_drift_ppm_sigma * 1e-6))  # fmt: skip


@njit(cache=True)
def clock_slot(t_ns, sender, n_robots, slot_ns, frame_ns, guard_ns, row, base):
    """The sender's first slot whose actual start ``s + o + d s`` (``o, d`` at
    ``row[base + sender]``, ``row[base + n_robots + sender]``) is at or after ``t_ns``.
    Returns ``(tx_ns, erased)``: the actual start (float ns) and ``2 |o + d s| > T_g``."""
    o = row[base + sender]
    d = row[base + n_robots + sender]
    s = next_slot_ns_nb(int(math.ceil((t_ns - o) / (1.0 + d))), sender, slot_ns, frame_ns)
    delta = o + d * s
    if s + delta < t_ns:  # rounding: never leave before the packet exists
        s += frame_ns
        delta = o + d * s
    return s + delta, 2.0 * abs(delta) > guard_ns


@njit(cache=True)
def slot_send(t_ns, t_from_ns, sender, n_robots, slot_ns, frame_ns, clock, guard_ns, row,
              base):  # fmt: skip
    """Send a packet generated at ``t_ns`` in the sender's first slot at or after
    ``t_from_ns`` (``>= t_ns``); ``clock`` 0: the exact grid (today's TDMA, integer ns),
    1: the clock offsets in ``row`` from column ``base``. Returns ``(tx_s, access_s, status)``."""
    if clock == 0:
        tx_ns = next_slot_ns_nb(t_from_ns, sender, slot_ns, frame_ns)
        return tx_ns * 1e-9, (tx_ns - t_ns) * 1e-9, DELIVERED
    tx_f, erased = clock_slot(t_from_ns, sender, n_robots, slot_ns, frame_ns, guard_ns, row,
                              base)  # fmt: skip
    return tx_f * 1e-9, (tx_f - t_ns) * 1e-9, ERASED if erased else DELIVERED


class TdmaConsts(NamedTuple):
    """queue_model: 0 the paper's ``rho T_f / (1 - rho)``, 1 the textbook M/D/1 wait, 2 none
    (``QUEUE_MODELS``); clock: 1 when the clock error is on; guard_ns: ``T_g`` in ns."""

    queue_model: int
    clock: int
    guard_ns: int


@njit(cache=True)
def tdma_transmit(ctx: TxContext, c: TdmaConsts, draws):
    """Slot wait to the sender's next slot, then ``D_q`` at the period in force.
    ``draws``: ``(2N,)`` clock offsets (ns) and drifts when ``c.clock``, else empty."""
    tx_s, access_s, status = slot_send(ctx.t_ns, ctx.t_ns, ctx.sender, ctx.n_robots,
                                       ctx.slot_ns, ctx.frame_ns, c.clock, c.guard_ns, draws,
                                       0)  # fmt: skip
    post_s = queue_delay_s_nb(ctx.frame_s, ctx.period_s, c.queue_model)
    return tx_s, access_s, post_s, status


def tdma_consts(params: TdmaParams, cfg: RunConfig) -> TdmaConsts:
    """The constants TDMA and the negotiated TDMA share."""
    return TdmaConsts(
        QUEUE_MODELS[cfg.channel.queue_model], int(has_clock(params)), to_ns(cfg.frame.guard_s)
    )


class Tdma(MacBase):
    """The paper's TDMA (S0, S1, S2); the slot grid is ``[frame]``, the optional clock error
    ``[mac.params]``."""

    Params = TdmaParams
    compiled = tdma_transmit

    def constants(self, params: TdmaParams, cfg: RunConfig) -> TdmaConsts:
        return tdma_consts(params, cfg)

    def draws(self, params: TdmaParams, cfg: RunConfig, capacity: int) -> np.ndarray:
        """Every row holds the run's ``(2N,)`` clock draws (``(capacity, 0)`` when off)."""
        return np.tile(clock_draws(params, cfg), (capacity, 1))

    def ns3_release(self, ctx: TxContext, c: TdmaConsts, draws: np.ndarray) -> tuple[float, int]:
        """Application-level TDMA over 802.11 broadcast: the packet goes to ns-3 at the start
        of its sender's next slot (today's slot wait, clock offsets included); channel access
        inside the slot is 802.11's. No ``D_q`` term: the queue is ns-3's."""
        tx_s, _, status = slot_send(ctx.t_ns, ctx.t_ns, ctx.sender, ctx.n_robots, ctx.slot_ns,
                                    ctx.frame_ns, c.clock, c.guard_ns, draws, 0)  # fmt: skip
        return float(tx_s), int(status)


register_mac("tdma", Tdma())
