"""ns-3 as the network (``network.simulator = "ns3"``, docs/ns3.md): packet-level IEEE 802.11
in ns-3's Python wheel, co-simulated with the plant.

- :mod:`~carrynet.net.ns3.runtime`: ns-3 loaded once per process, C-level stderr to a log;
- :mod:`~carrynet.net.ns3.topology`: one episode's nodes, 802.11 options, seeds, interferers;
- :mod:`~carrynet.net.ns3.loop`: the episode driver, the reference loop over ns-3;
- :mod:`~carrynet.net.ns3.receive`: ns-3's receptions into the per-receiver arrays;
- ``helper.cc``: the C++ side (sends, receptions, interferers), compiled by cling.

:func:`simulate_ns3` runs one episode without the plant, robots at ``positions_m``.
"""

from __future__ import annotations

import numpy as np

from carrynet.config import RunConfig
from carrynet.net.episode import prepare
from carrynet.net.ns3.loop import Ns3Loop
from carrynet.net.packets import PacketLog


def simulate_ns3(cfg: RunConfig, positions_m: np.ndarray) -> PacketLog:
    """One communication-only ns-3 episode of ``cfg`` with the robots fixed at ``positions_m``
    ``(N, 2)`` m; the packet log with per-receiver outcomes."""
    return Ns3Loop(prepare(cfg), positions_m).finish()


__all__ = ["Ns3Loop", "simulate_ns3"]
