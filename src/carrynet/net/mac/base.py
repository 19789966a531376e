"""The MAC interface: it turns a generation time and a sender into a transmission time, an
access delay, the delay term after access, a drop or a loss, and it charges airtime.

A MAC is an object registered by name with :func:`register_mac` (``mac.name = "..."`` in the
configuration). It declares a frozen parameter dataclass ``Params`` (``[mac.params]``) and
implements the methods of :class:`Mac`. A MAC whose ``compiled`` attribute is an ``@njit``
function of the ``transmit`` signature runs in the compiled kernel; one whose ``compiled`` is
``None`` runs in the plain reference loop, through its Python :meth:`Mac.transmit`. The
registry records which, at registration. ``docs/extending.md`` walks through a complete MAC.

Status codes a MAC returns: :data:`~carrynet.net.packets.DELIVERED` (transmitted; the channel
then decides erasure and deadline), :data:`~carrynet.net.packets.ERASED` (transmitted but
lost to the MAC itself, for example a collision) and
:data:`~carrynet.net.packets.DROPPED` (never transmitted: no airtime, no delay).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np

from carrynet.config import RunConfig
from carrynet.net.compiled import NoConstants, python_form
from carrynet.net.packets import DROPPED, PacketLog, TxContext
from carrynet.params import NoParams, Params
from carrynet.parts import Part, registry

#: ``(tx_s, access_s, post_s, status)`` of one packet.
TxResult = tuple[float, float, float, int]


@runtime_checkable
class Mac(Protocol):
    """What the network asks of a MAC (all times in seconds unless ``_ns``)."""

    Params: ClassVar[type[Params]]
    #: ``@njit transmit(ctx, consts, draws) -> TxResult`` for the compiled kernel, or None.
    compiled: ClassVar[Callable[..., TxResult] | None]

    def constants(self, params: Params, cfg: RunConfig) -> NamedTuple:
        """The numbers ``transmit`` reads, built once per run from the parameters."""
        ...

    def draws(self, params: Params, cfg: RunConfig, capacity: int) -> np.ndarray:
        """The MAC's own random draws for ``capacity`` packets, ``(capacity, K)`` float64,
        from its own named streams of ``cfg.seed`` (``carrynet.rng.stream``); ``K`` may be 0."""
        ...

    def transmit(self, ctx: TxContext, consts: NamedTuple, draws: np.ndarray) -> TxResult:
        """One packet: ``tx_s`` (start of transmission, nan if dropped), ``access_s`` (delay
        before ``D_base``), ``post_s`` (delay term after it) and the status code. The end-to-end
        delay is ``(access_s + D_base) + post_s``."""
        ...

    def independent_loss(self, params: Params, cfg: RunConfig) -> float:
        """A loss probability independent of the channel's, combined with each phase's as
        ``1 - (1 - p_phase)(1 - p)`` (0 for none)."""
        ...

    def airtime_s(
        self, params: Params, cfg: RunConfig, log: PacketLog, selected: np.ndarray
    ) -> np.ndarray:
        """Airtime charged to each robot ``(n_robots,)`` s for the packets ``selected``
        (a boolean mask over the log's packets)."""
        ...


class MacBase:
    """Defaults for a MAC: no parameters, no constants, no draws, no independent loss, one
    frame slot of airtime per transmitted packet, and the Python ``transmit`` taken from the
    compiled function when there is one."""

    Params: ClassVar[type[Params]] = NoParams
    compiled: ClassVar[Callable[..., TxResult] | None] = None
    #: The MAC's ns-3 form (``network.simulator = "ns3"``, docs/ns3.md): a method
    #: ``ns3_release(ctx, consts, draws) -> (release_s, status)`` giving the time the
    #: application hands the packet to ns-3's 802.11 (``status`` DELIVERED), or DROPPED /
    #: ERASED for a packet it never sends. None: the MAC has no ns-3 form and is refused.
    ns3_release: ClassVar[Callable[..., tuple[float, int]] | None] = None

    def constants(self, params: Params, cfg: RunConfig) -> NamedTuple:
        return NoConstants()

    def draws(self, params: Params, cfg: RunConfig, capacity: int) -> np.ndarray:
        return np.zeros((capacity, 0))

    def transmit(self, ctx: TxContext, consts: NamedTuple, draws: np.ndarray) -> TxResult:
        if self.compiled is None:
            raise NotImplementedError(f"{type(self).__name__} must implement transmit")
        return python_form(type(self).compiled)(ctx, consts, draws)

    def independent_loss(self, params: Params, cfg: RunConfig) -> float:
        return 0.0

    def airtime_s(
        self, params: Params, cfg: RunConfig, log: PacketLog, selected: np.ndarray
    ) -> np.ndarray:
        return packet_airtime_s(log, cfg.n_robots, selected, cfg.frame.slot_s)


def packet_airtime_s(
    log: PacketLog, n_robots: int, selected: np.ndarray, per_packet_s: float
) -> np.ndarray:
    """``per_packet_s`` for every selected packet that was transmitted (not dropped), summed
    per sender: ``(n_robots,)`` s."""
    sel = selected & (log.status != DROPPED)
    return np.bincount(log.sender[sel], minlength=n_robots).astype(np.float64) * per_packet_s


def register_mac(name: str, mac: Any) -> Part:
    """Make ``mac`` (an object with the :class:`Mac` methods) available as
    ``mac.name = name``; its ``Params`` become ``[mac.params]``."""
    missing = [
        m for m in ("constants", "draws", "transmit", "independent_loss", "airtime_s")
        if not callable(getattr(mac, m, None))
    ]  # fmt: skip
    if missing:
        raise TypeError(f"MAC {name!r} lacks {', '.join(missing)} (derive from MacBase)")
    return registry("mac").register(name, mac)
