"""Are the followers' losses independent? The joint-loss statistics of per-(packet, receiver)
outcomes (docs/ns3-validation.md, "Independence of receivers").

The parametric channel gives every packet one fate that all followers share: if one follower
loses a packet, every follower does. Packet-level 802.11 (ns-3) decides each reception on its
own; losses from fading at one receiver are independent of the others', losses from a
collision with a frame every follower hears are shared. For each unordered pair of robots
``(i, j)`` over the packets that neither sent, with ``L_i`` the indicator that robot ``i`` did
not get the packet in time (erased, late or dropped: what ``loss_rate`` counts):

- ``p_i = P(L_i)``, ``p_j = P(L_j)``, ``p_both = P(L_i and L_j)``;
- ``independent = p_i p_j``: what ``p_both`` would be if the two lost independently;
- ``phi``: the correlation of the indicators, ``(p_both - p_i p_j) / sqrt(p_i (1 - p_i)
  p_j (1 - p_j))``: 0 for independent receivers, 1 for one shared fate (the parametric
  model, whenever ``0 < p < 1``); nan when a follower loses all or nothing;
- ``lift = p_both / (p_i p_j)``: 1 for independent receivers, ``1 / p`` for a shared fate
  of loss ``p``.

Pure numpy over the status codes of :class:`carrynet.net.packets.PacketLog` (``0`` delivered,
``SENDER = -1`` at the packet's sender), so that the report (which may not import the network)
uses it on stored packet logs too.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

#: Status code of the packet's own sender in ``rx_status`` (carrynet.net.packets.SENDER).
SENDER = -1
#: Status code of a packet delivered in time (carrynet.net.packets.DELIVERED).
DELIVERED = 0


@dataclass(frozen=True)
class PairLoss:
    """The joint loss of followers ``i`` and ``j`` over ``packets`` packets neither sent."""

    i: int
    j: int
    packets: int
    p_i: float
    p_j: float
    p_both: float

    @property
    def independent(self) -> float:
        """``p_i p_j``: ``p_both`` if the two lost independently."""
        return self.p_i * self.p_j

    @property
    def phi(self) -> float:
        """Correlation of the two loss indicators (nan when either is constant)."""
        var = self.p_i * (1.0 - self.p_i) * self.p_j * (1.0 - self.p_j)
        return (self.p_both - self.independent) / math.sqrt(var) if var > 0 else math.nan

    @property
    def lift(self) -> float:
        """``p_both / (p_i p_j)`` (nan when either never loses)."""
        return self.p_both / self.independent if self.independent > 0 else math.nan


def lost_matrix(rx_status: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(lost, follower)``, both ``(P, N)`` bool, of a status matrix ``(P, N)``: robot ``j``
    did not get packet ``p`` in time; robot ``j`` is not the sender of packet ``p``."""
    st = np.asarray(rx_status)
    follower = st != SENDER
    return follower & (st != DELIVERED), follower


def pair_losses(rx_status: np.ndarray, sel: np.ndarray | None = None) -> list[PairLoss]:
    """:class:`PairLoss` of every pair ``i < j`` of robots over the packets (rows of
    ``rx_status`` ``(P, N)``, those of the bool mask ``sel`` ``(P,)`` when given) that neither
    sent; a pair with no such packet is left out."""
    lost, follower = lost_matrix(rx_status)
    if sel is not None:
        lost, follower = lost[sel], follower[sel]
    out = []
    for i, j in itertools.combinations(range(lost.shape[1]), 2):
        both = follower[:, i] & follower[:, j]
        n = int(both.sum())
        if n == 0:
            continue
        li, lj = lost[both, i], lost[both, j]
        out.append(PairLoss(i, j, n, float(li.mean()), float(lj.mean()), float((li & lj).mean())))
    return out


@dataclass(frozen=True)
class JointLoss:
    """The pairs of :func:`pair_losses` summarised: their mean ``p_i`` (over both members),
    mean ``p_both``, mean ``p_i p_j`` and mean ``phi`` (over pairs where it is defined)."""

    pairs: int
    p_lost: float
    p_both: float
    independent: float
    phi: float

    @property
    def lift(self) -> float:
        return self.p_both / self.independent if self.independent > 0 else math.nan


def joint_loss(rx_status: np.ndarray, sel: np.ndarray | None = None) -> JointLoss:
    """The follower pairs' joint loss of one run (see :func:`pair_losses`); all nan without
    a pair."""
    pairs = pair_losses(rx_status, sel)
    if not pairs:
        return JointLoss(0, math.nan, math.nan, math.nan, math.nan)
    phis = [p.phi for p in pairs if not math.isnan(p.phi)]
    return JointLoss(
        pairs=len(pairs),
        p_lost=float(np.mean([(p.p_i + p.p_j) / 2.0 for p in pairs])),
        p_both=float(np.mean([p.p_both for p in pairs])),
        independent=float(np.mean([p.independent for p in pairs])),
        phi=float(np.mean(phis)) if phis else math.nan,
    )
