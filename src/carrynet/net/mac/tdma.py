"""TDMA, §III-C: the leader sends in its own slot of the frame.

Frame ``T_f = N * slot + guard``. Slot ``i`` (0-based robot index, the paper's slot ``i+1``) of
frame ``k`` starts at ``k T_f + i * slot``. A packet generated at ``t`` leaves at the start of
its sender's next slot at or after ``t`` (``D_sched``, eq. ``delay_model``), and the queueing
term ``D_q`` of eq. ``mdone`` follows ``D_base``. Times are integer nanoseconds so that "at or
after" is exact. Airtime: one slot per packet.
"""

from __future__ import annotations

from typing import NamedTuple

from numba import njit

from carrynet.config import RunConfig
from carrynet.net.channel import QUEUE_MODELS, queue_delay_s_nb
from carrynet.net.mac.base import MacBase, register_mac
from carrynet.net.packets import DELIVERED, TxContext
from carrynet.params import Params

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


class TdmaConsts(NamedTuple):
    """queue_model: 0 the paper's ``rho T_f / (1 - rho)``, 1 the textbook M/D/1 wait."""

    queue_model: int


@njit(cache=True)
def tdma_transmit(ctx: TxContext, c: TdmaConsts, draws):
    """Slot wait to the sender's next slot, then ``D_q`` at the period in force."""
    tx_ns = next_slot_ns_nb(ctx.t_ns, ctx.sender, ctx.slot_ns, ctx.frame_ns)
    access_s = (tx_ns - ctx.t_ns) * 1e-9
    post_s = queue_delay_s_nb(ctx.frame_s, ctx.period_s, c.queue_model)
    return tx_ns * 1e-9, access_s, post_s, DELIVERED


class Tdma(MacBase):
    """The paper's TDMA (S0, S1, S2): no parameters of its own; the slot grid is ``[frame]``."""

    compiled = tdma_transmit

    def constants(self, params: Params, cfg: RunConfig) -> TdmaConsts:
        return TdmaConsts(QUEUE_MODELS[cfg.channel.queue_model])


register_mac("tdma", Tdma())
