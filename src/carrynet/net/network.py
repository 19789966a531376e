"""The communication layer's entry point: a configuration in, the packet log out.

:func:`simulate_network` prepares the episode (:mod:`carrynet.net.episode`) and runs it in the
compiled event loop (:mod:`carrynet.net.stepped`) when the registry records a compiled form for
every part, otherwise in the plain reference loop (:mod:`carrynet.net.reference`), whose
parts' helpers then run as plain Python too (:func:`carrynet.net.lazyjit.plain_calls`).

One exception, for a command that runs one short episode and exits (``carrynet run
--comm-only``, ``one_shot=True``): in a process that has not imported numba yet, an episode
of at most :data:`PLAIN_MAX_EVENTS` events (its packet bound plus its controller ticks) whose
loop runs only carrynet's own parts runs in the plain loop, since numba's start alone (about
1.5 s) costs more than the whole plain episode. The two loops give the same packet log, bit
for bit (tests/test_startup_loops.py checks it on every built-in scenario, profile and part,
and on the examples' plugins).
"""

from __future__ import annotations

import math

import numpy as np

from carrynet.config import RunConfig
from carrynet.errors import SimulationError
from carrynet.net import lazyjit
from carrynet.net.episode import Episode, prepare
from carrynet.net.packets import PacketLog
from carrynet.net.reference import run_reference

#: The most events (packet bound + controller ticks) of an episode that a one-shot run in a
#: process without numba runs in the plain loop. Measured on a 2-core machine (in-process
#: timing of :func:`run_plain`, 2026): the plain loop costs 3.5-12.5 us an event
#: (S0's 3,335 events 0.04 s, S1's 10,296 0.09 s), numba's import and first compiled call
#: 1.1-1.5 s CPU. At 50,000 events the plain loop takes at most about 0.6 s: below the
#: break-even (about 100,000 events) with room for a slower part.
PLAIN_MAX_EVENTS = 50_000


#: The view passed to an open-loop policy's ticks, which read none.
_NO_VIEW = np.zeros(1)


def run_compiled(ep: Episode) -> PacketLog:
    """One episode in the compiled event loop (every part of ``ep`` must have a compiled
    form), run to the horizon in one call."""
    from carrynet.net import stepped  # imports numba: only where the compiled loop runs
    from carrynet.net.stepped_run import SteppedLoop

    lazyjit.register_typeof()
    loop = SteppedLoop(ep, closed=False)
    stepped.finish(loop.kp, loop.a, _NO_VIEW)
    loop.check()
    return loop.log()


def simulate_network(
    cfg: RunConfig, *, force_reference: bool = False, one_shot: bool = False
) -> PacketLog:
    """Run the communication layer of ``cfg`` alone (no plant): the packet log. A policy
    that reads the plant needs the co-simulation (:mod:`carrynet.cosim`) instead, and so does
    ns-3 (``network.simulator = "ns3"``: the robots' positions drive it). ``one_shot``: see
    :func:`run_open_loop`."""
    if cfg.network.simulator != "parametric":
        raise SimulationError(
            f"network.simulator={cfg.network.simulator!r} runs through carrynet.cosim.cosimulate "
            "(or carrynet.run), which gives it the robots' positions"
        )
    return run_open_loop(prepare(cfg), force_reference=force_reference, one_shot=one_shot)


def episode_events(ep: Episode) -> int:
    """An upper bound of the events of ``ep`` that cost the plain loop: its packet bound
    (``ep.capacity``) plus its controller ticks."""
    tick_s = ep.tick_s
    ticks = math.floor(ep.cfg.horizon_s / tick_s) + 1 if tick_s else 0
    return ep.capacity + ticks


def _carrynet_module(name: str | None) -> bool:
    return name is not None and (name == "carrynet" or name.startswith("carrynet."))


def builtin_loop_parts(ep: Episode) -> bool:
    """True when every part that runs inside the event loop (MAC, loss model, sampling policy
    and a dynamic leadership policy) is carrynet's own code: its class and its compiled form
    defined in carrynet's modules. Those are tested equal in both loops; a plugin's part is
    held to it only by ``carrynet check-part`` (rule ``agrees``)."""
    runs = [ep.mac, ep.loss, ep.sampling] + ([ep.leadership] if ep.leadership else [])
    for r in runs:
        compiled = getattr(r.impl, "compiled", None)
        if not _carrynet_module(type(r.impl).__module__):
            return False
        if compiled is not None and not _carrynet_module(getattr(compiled, "__module__", None)):
            return False
    return True


def plain_is_cheaper(ep: Episode) -> bool:
    """True when a one-shot run of ``ep`` costs less in the plain loop than numba's start and
    gives the same log for sure: numba not imported yet in this process, at most
    :data:`PLAIN_MAX_EVENTS` events, and only carrynet's own parts in the loop
    (:func:`builtin_loop_parts`)."""
    return (
        not lazyjit.numba_loaded()
        and episode_events(ep) <= PLAIN_MAX_EVENTS
        and builtin_loop_parts(ep)
    )


def which_loop(ep: Episode, *, force_reference: bool = False, one_shot: bool = False) -> str:
    """``"compiled"`` or ``"plain"``: the loop :func:`run_open_loop` runs ``ep`` in."""
    if force_reference or not ep.compiled:
        return "plain"
    if one_shot and plain_is_cheaper(ep):
        return "plain"
    return "compiled"


def run_plain(ep: Episode) -> PacketLog:
    """One episode in the plain reference loop, every lazy ``@njit`` helper of the parts run
    as plain Python (:func:`carrynet.net.lazyjit.plain_calls`): no numba needed."""
    with lazyjit.plain_calls():
        return run_reference(ep)


def run_open_loop(
    ep: Episode, *, force_reference: bool = False, one_shot: bool = False
) -> PacketLog:
    """The packet log of a prepared episode whose parts do not read the plant: compiled when
    every part has a compiled form (and not ``force_reference``), else the plain loop.
    ``one_shot``: the caller runs this one episode and exits (``carrynet run``); then a short
    episode runs in the plain loop if numba is not imported yet (:func:`plain_is_cheaper`).
    Both loops give the same log."""
    if ep.reads_plant:
        raise SimulationError(
            f"{ep.sampling.part.label} reads the plant: run it with the plant (not comm-only)"
        )
    if which_loop(ep, force_reference=force_reference, one_shot=one_shot) == "plain":
        return run_plain(ep)
    return run_compiled(ep)
