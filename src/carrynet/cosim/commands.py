"""Which command each robot applies, and how old it is ([A4], [A12]; docs/model.md §4).

The leader applies the current ``u_d(t)``; every other robot applies the ``u_d`` carried by the
newest packet (by generation time) available to it: the packets delivered to it (arrival
``<= t``, within the deadline) and the packets it sent itself while it led. Before any packet a
follower applies zero propulsion. A command available at ``t`` applies from the first physics
step starting at or after ``t``. :mod:`carrynet.closedloop` compiles the same arithmetic per
window.
"""

from __future__ import annotations

import numpy as np

from carrynet import mission
from carrynet.config import RunConfig
from carrynet.net.command import epoch_nb, set_command_nb
from carrynet.net.lazyjit import njit
from carrynet.net.packets import DELIVERED, DROPPED, PacketLog


def newest_generation_s(log: PacketLog, robot: int, t_s: np.ndarray) -> np.ndarray:
    """Generation time of the newest packet available to ``robot`` at each ``t_s``
    (``-inf`` before any): delivered packets at their arrival, its own at generation."""
    avail, gen = available_packets(log, robot)
    order = np.argsort(avail, kind="stable")
    avail, newest = avail[order], np.maximum.accumulate(gen[order]) if gen.size else gen
    idx = np.searchsorted(avail, t_s, side="right") - 1
    out = np.full(t_s.shape, -np.inf)
    ok = idx >= 0
    out[ok] = newest[idx[ok]]
    return out


def available_packets(log: PacketLog, robot: int) -> tuple[np.ndarray, np.ndarray]:
    """``(available_at_s, generated_s)`` of every packet ``robot`` can use: the delivered ones
    at arrival, its own (not dropped) at generation. With per-receiver outcomes, the packets
    delivered to ``robot`` itself at its own arrival times."""
    if log.rx_status is not None:
        delivered = log.rx_status[:, robot] == DELIVERED
        arrive = log.gen_time_s[delivered] + log.rx_delay_s[delivered, robot]
    else:
        delivered = log.status == DELIVERED
        arrive = log.gen_time_s[delivered] + log.delay_s[delivered]
    own = (log.sender == robot) & (log.status != DROPPED)
    avail = np.concatenate((arrive, log.gen_time_s[own]))
    return avail, np.concatenate((log.gen_time_s[delivered], log.gen_time_s[own]))


def robot_commands(
    log: PacketLog, cfg: RunConfig, t_s: np.ndarray, newest_before_s: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Command each robot applies at each time, and its age.

    t_s: (T,) sorted. ``newest_before_s`` (N,): generation time of each robot's newest packet
    available before ``t_s[0]`` (``-inf`` for none), when ``log`` holds only the packets that
    became available from ``t_s[0]`` on (the closed loop's windows).
    Returns ``u (T, N, 2)`` (unit vectors or zero) and ``age_s (T, N)`` (``t - t_gen`` of the
    packet in use; 0 for the leader; inf before the first packet).
    """
    n = cfg.n_robots
    avail, newest, offsets = [], [], [0]
    for i in range(n):  # per robot: availability times, sorted, and the newest generation
        a, g = available_packets(log, i)
        order = np.argsort(a, kind="stable")
        avail.append(a[order])
        newest.append(np.maximum.accumulate(g[order]) if g.size else g)
        offsets.append(offsets[-1] + a.size)
    before = np.full(n, -np.inf) if newest_before_s is None else np.asarray(newest_before_s)
    u = np.zeros(t_s.shape + (n, 2))
    age = np.zeros(t_s.shape + (n,))
    _fill_commands(
        np.asarray(t_s, dtype=np.float64), np.concatenate(avail), np.concatenate(newest),
        np.array(offsets), before.astype(np.float64), log.leaders, log.t_rot_s,
        cfg.mission.segment_s, cfg.mission.n_segments, mission.DIRECTIONS, u, age,
    )  # fmt: skip
    return u, age


@njit(cache=True)
def _fill_commands(t_s, avail, newest, offsets, before, leaders, t_rot_s, segment_s,
                   n_segments, directions, u, age):  # fmt: skip
    """The loop of :func:`robot_commands` over robots and times, in one pass: robot ``i``'s
    packets are ``avail[offsets[i]:offsets[i+1]]`` (sorted availability times) with the
    newest generation time so far ``newest[...]``; ``u`` (T, N, 2) and ``age`` (T, N) are
    filled in place. The same arithmetic as :func:`carrynet.mission.command` and
    :meth:`PacketLog.leader_at`."""
    n_epochs = leaders.shape[0]
    for i in range(before.shape[0]):
        p, end = offsets[i], offsets[i + 1]
        for k in range(t_s.shape[0]):
            t = t_s[k]
            while p < end and avail[p] <= t:
                p += 1
            gen = before[i]
            if p > offsets[i] and newest[p - 1] > gen:
                gen = newest[p - 1]
            lead = leaders[epoch_nb(t, t_rot_s, n_epochs)]
            age[k, i] = set_command_nb(u, k, i, t, lead, gen, segment_s, n_segments, directions)
