"""A robot's motion command at a time, from the newest packet it holds: the direction of the
mission segment of that packet's generation time (of the time itself for the leader), and the
command's age (docs/model.md, the command a robot follows). The one form of this arithmetic
for the three places that fill commands: the plain loop's
:func:`carrynet.cosim.commands.robot_commands`, the compiled closed loop
(:mod:`carrynet.closedloop`) and the ns-3 plant loop (:mod:`carrynet.net.ns3.plantloop`).
"""

from __future__ import annotations

import numpy as np

from carrynet.net.lazyjit import njit


@njit(cache=True, inline="always")
def epoch_nb(t_s, t_rot_s, n_epochs):
    """The index of the leaders entry in force at ``t_s`` (of ``n_epochs``, each ``t_rot_s``
    long), clamped to the table: as :meth:`carrynet.net.packets.PacketLog.leader_at`."""
    return min(max(int(np.floor(t_s / t_rot_s + 1e-12)), 0), n_epochs - 1)


@njit(cache=True, inline="always")
def set_command_nb(u, k, i, t_s, lead, gen_s, segment_s, n_segments, directions):
    """Robot ``i``'s command at ``t_s`` into ``u[k, i]`` (``u (T, N, 2)``), with ``lead`` the
    leader then and ``gen_s`` the newest generation time it holds (-inf: none): the direction
    ``directions (4, 2)`` of the mission segment of ``gen_s`` (of ``t_s`` for the leader), left
    as it is when the robot holds no packet. Returns the command's age (s; inf with none)."""
    src = t_s if lead == i else gen_s
    if lead == i or np.isfinite(gen_s):
        seg = min(max(int(np.floor(src / segment_s)), 0), n_segments - 1)
        u[k, i, 0] = directions[seg % 4, 0]
        u[k, i, 1] = directions[seg % 4, 1]
    return 0.0 if lead == i else t_s - gen_s
