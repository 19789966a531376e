"""The co-simulation: the packet log drives each robot's copy of the command into the plant.

Coupling, explicit ([A4], [A12]): the leader applies the current ``u_d(t)``; every other robot
applies the ``u_d`` carried by the newest packet (by generation time) available to it: the
packets delivered to it (arrival ``<= t``, within the deadline) and the packets it sent itself
while it led. Before any packet a follower applies zero propulsion. A command available at
``t`` applies from the first physics step starting at or after ``t``.

Today the network does not read the plant, so the whole packet log is computed first and the
plant then runs in one pass. A policy that reads the plant (event-triggered sampling) would
alternate :func:`carrynet.network.simulate_network` and :meth:`Plant.simulate` over windows;
this module is the one place where that loop lives.
"""

from __future__ import annotations

import numpy as np

from carrynet import mission
from carrynet.config import RunConfig
from carrynet.network import PacketLog
from carrynet.network_kernel import DELIVERED, DROPPED


def newest_generation_s(log: PacketLog, robot: int, t_s: np.ndarray) -> np.ndarray:
    """Generation time of the newest packet available to ``robot`` at each ``t_s``
    (``-inf`` before any): delivered packets at their arrival, its own at generation."""
    delivered = log.status == DELIVERED
    own = (log.sender == robot) & (log.status != DROPPED)
    avail = np.concatenate(
        (log.gen_time_s[delivered] + log.delay_s[delivered], log.gen_time_s[own])
    )
    gen = np.concatenate((log.gen_time_s[delivered], log.gen_time_s[own]))
    order = np.argsort(avail, kind="stable")
    avail, newest = avail[order], np.maximum.accumulate(gen[order]) if gen.size else gen
    idx = np.searchsorted(avail, t_s, side="right") - 1
    out = np.full(t_s.shape, -np.inf)
    ok = idx >= 0
    out[ok] = newest[idx[ok]]
    return out


def robot_commands(
    log: PacketLog, cfg: RunConfig, t_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Command each robot applies at each time, and its age.

    Returns ``u (T, N, 2)`` (unit vectors or zero) and ``age_s (T, N)`` (``t - t_gen`` of the
    packet in use; 0 for the leader; inf before the first packet).
    """
    n = cfg.n_robots
    u = np.zeros(t_s.shape + (n, 2))
    age = np.zeros(t_s.shape + (n,))
    leader = log.leader_at(t_s)
    current = mission.command(t_s, cfg.mission)
    for i in range(n):  # per robot, vectorised over time (N is small, T is large)
        gen = newest_generation_s(log, i, t_s)
        has = np.isfinite(gen)
        u[has, i] = mission.command(gen[has], cfg.mission)
        age[:, i] = t_s - gen
        lead = leader == i
        u[lead, i] = current[lead]
        age[lead, i] = 0.0
    return u, age
