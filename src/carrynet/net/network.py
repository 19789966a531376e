"""The communication layer's entry point: a configuration in, the packet log out.

:func:`simulate_network` prepares the episode (:mod:`carrynet.net.episode`) and runs it in the
compiled event loop (:mod:`carrynet.net.stepped`) when the registry records a compiled form for
every part, otherwise in the plain reference loop (:mod:`carrynet.net.reference`).
"""

from __future__ import annotations

import numpy as np

from carrynet.config import RunConfig
from carrynet.errors import SimulationError
from carrynet.net import stepped
from carrynet.net.episode import Episode, prepare
from carrynet.net.packets import PacketLog
from carrynet.net.reference import run_reference
from carrynet.net.stepped_run import SteppedLoop

#: The view passed to an open-loop policy's ticks, which read none.
_NO_VIEW = np.zeros(1)


def run_compiled(ep: Episode) -> PacketLog:
    """One episode in the compiled event loop (every part of ``ep`` must have a compiled
    form), run to the horizon in one call."""
    loop = SteppedLoop(ep, closed=False)
    stepped.finish(loop.kp, loop.a, _NO_VIEW)
    loop.check()
    return loop.log()


def simulate_network(cfg: RunConfig, *, force_reference: bool = False) -> PacketLog:
    """Run the communication layer of ``cfg`` alone (no plant): the packet log. A policy
    that reads the plant needs the co-simulation (:mod:`carrynet.cosim`) instead, and so does
    ns-3 (``network.simulator = "ns3"``: the robots' positions drive it)."""
    if cfg.network.simulator != "parametric":
        raise SimulationError(
            f"network.simulator={cfg.network.simulator!r} runs through carrynet.cosim.cosimulate "
            "(or carrynet.run), which gives it the robots' positions"
        )
    return run_open_loop(prepare(cfg), force_reference=force_reference)


def run_open_loop(ep: Episode, *, force_reference: bool = False) -> PacketLog:
    """The packet log of a prepared episode whose parts do not read the plant: compiled when
    every part has a compiled form (and not ``force_reference``), else the plain loop."""
    if ep.reads_plant:
        raise SimulationError(
            f"{ep.sampling.part.label} reads the plant: run it with the plant (not comm-only)"
        )
    if force_reference or not ep.compiled:
        return run_reference(ep)
    return run_compiled(ep)
