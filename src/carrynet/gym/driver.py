"""One episode being stepped, shared by the environments: the network's reference event loop
alone (communication only) or in the co-simulation's closed loop with the plant, both advanced
to a tick or to a time and paused there. With the plant the closed loop is compiled
(:class:`carrynet.closedloop.CompiledClosedLoop`) when every part has a compiled form, else
(or with ``reference``) the plain :class:`carrynet.cosim.ClosedLoop`; both give the same
numbers.

Over ns-3 (``network.simulator = "ns3"``, docs/ns3.md) the loop is
:class:`carrynet.net.ns3.loop.Ns3Loop`, the reference loop with ns-3 as its channel (robots at
their start positions for communication only; with the plant, the plain closed loop moves
them): the same numbers as ``carrynet run`` over ns-3. ns-3 runs one episode per process at a
time, so an episode holds it until :meth:`EpisodeRun.close` (the environments call it on
``reset`` and ``close``).
"""

from __future__ import annotations

from carrynet import closedloop
from carrynet.closedloop import CompiledClosedLoop
from carrynet.config import RunConfig
from carrynet.cosim import ClosedLoop, CoSimResult, Plants, PlantView, start_positions_m
from carrynet.net.episode import prepare
from carrynet.net.ns3.loop import Ns3Loop  # ns-3 itself loads on the first episode
from carrynet.net.packets import PacketLog
from carrynet.net.reference import ReferenceLoop


class EpisodeRun:
    """``cfg``'s episode, paused between calls. ``loop``: its event loop (the packet rows,
    the ``D_hat`` series, the policy's state: a :class:`ReferenceLoop`, or the compiled
    closed loop's network); ``closed``: the closed loop with the plant, or None for
    communication only. A plant divergence raises ``PlantDiverged``
    from the call that ran the window."""

    def __init__(self, cfg: RunConfig, *, comm_only: bool, plants: Plants | None,
                 reference: bool = False) -> None:  # fmt: skip
        self.cfg = cfg
        self.ep = prepare(cfg)
        self.closed: ClosedLoop | CompiledClosedLoop | None = None
        self.result: CoSimResult | None = None
        ns3 = cfg.network.simulator == "ns3"
        if comm_only:
            self.loop = _ns3_loop(self.ep) if ns3 else ReferenceLoop(self.ep)
            return
        plant = (plants or Plants(1)).get(cfg)
        if ns3:
            self.loop = _ns3_loop(self.ep)
            self.closed = ClosedLoop(cfg, plant, self.loop)
        elif not reference and closedloop.supported(self.ep, plant):
            self.closed = CompiledClosedLoop(cfg, plant, self.ep)
            self.loop = self.closed.loop
        else:
            self.loop = ReferenceLoop(self.ep)
            self.closed = ClosedLoop(cfg, plant, self.loop)

    @property
    def view(self) -> PlantView | None:
        """The plant as a tick now sees it (start of the open window), or None."""
        return None if self.closed is None else self.closed.open_view()

    def until_tick(self) -> int | None:
        """Advance to just before the sampling policy's next tick; its time (ns), or None
        when none is left before the horizon."""
        if self.closed is None:
            return self.loop.advance_to_tick()
        return self.closed.until_tick()

    def pass_tick(self, t_ns: int) -> None:
        """Run the tick at ``t_ns`` where :meth:`until_tick` stopped."""
        if self.closed is None:
            self.loop.advance(t_ns + 1)
        else:
            self.closed.pass_tick(t_ns)

    def until(self, t_ns: int) -> None:
        """Advance to ``t_ns`` (a window boundary with the plant): every packet generated
        before it."""
        if self.closed is None:
            self.loop.advance(t_ns)
        else:
            self.closed.until(t_ns)

    def finish(self) -> PacketLog:
        """Run to the horizon; the whole packet log (``result`` holds the plant's trace)."""
        if self.closed is None:
            self.result = CoSimResult(self.loop.finish())
        elif isinstance(self.closed, CompiledClosedLoop):
            log, trace, ages = self.closed.finish()
            self.result = CoSimResult(log, self.closed.plant, trace, ages)
        else:
            self.result = self.closed.finish()
        return self.result.log

    def close(self) -> None:
        """Free what the episode holds (ns-3's simulation); idempotent."""
        close = getattr(self.loop, "close", None)
        if close is not None:
            close()

    def samples(self, start: int) -> list[tuple[float, float, float]]:
        """``(time_s, J_imb, V)`` of the plant's trace samples from number ``start`` on."""
        return [] if self.closed is None else self.closed.samples[start:]


def _ns3_loop(ep) -> ReferenceLoop:
    """The episode's loop over ns-3, the robots at their start positions."""
    return Ns3Loop(ep, start_positions_m(ep.cfg))
