"""Where each packet is drawn at time ``t``: a pure function of the packet log and the robots'
positions, so that it can be checked by hand (no MuJoCo here).

A broadcast packet of the leader (``PacketLog.sender``) is one marker per other robot, drawn
while it is on the air, ``t_gen <= t < t_gen + D`` (``D = PacketLog.delay_s``, the end-to-end
delay from generation, so a marker leaves when the packet was generated and reaches the robot
when it arrives). At fraction ``f = (t - t_gen) / D`` of its flight the marker is at
``p_s + f (p_r - p_s)`` in the plane (sender and receiver where they are at ``t``), lifted on
an arc ``z_m + 4 arc_m f (1 - f)`` so that it passes over the payload. Its colour is the
packet's fate: delivered, late (arrived after the deadline) or erased (it would have arrived
then; no robot used it). Dropped packets never went on the air and are not drawn.
"""

from __future__ import annotations

import numpy as np

from carrynet.net.packets import DELIVERED, DROPPED, ERASED, LATE, PacketLog

#: Colour of a packet marker by status code (RGBA in [0, 1]).
STATUS_RGBA: dict[int, tuple[float, float, float, float]] = {
    DELIVERED: (0.10, 0.70, 0.25, 1.0),
    LATE: (1.00, 0.88, 0.00, 1.0),
    ERASED: (0.85, 0.10, 0.10, 1.0),
}
#: The legend's order and words.
LEGEND: tuple[tuple[int, str], ...] = ((DELIVERED, "delivered"), (LATE, "late"), (ERASED, "erased"))


def in_flight(log: PacketLog, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(packet indices (K,), flight fraction (K,) in [0, 1))`` of the packets on the air at
    ``t_s``: transmitted (not dropped) and ``t_gen <= t_s < t_gen + delay``."""
    gen, delay = log.gen_time_s, log.delay_s
    on_air = log.status != DROPPED
    with np.errstate(invalid="ignore"):
        on_air &= (gen <= t_s) & (t_s < gen + delay) & (delay > 0)
    idx = np.flatnonzero(on_air)
    return idx, (t_s - gen[idx]) / delay[idx]


def packet_markers(
    log: PacketLog, t_s: float, robot_xy_m: np.ndarray, z_m: float, arc_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The markers at ``t_s``: ``(position (M, 3) in m, rgba (M, 4), receiver (M,))``, one per
    packet on the air and robot other than its sender. ``robot_xy_m``: (N, 2) robot positions
    at ``t_s``."""
    idx, frac = in_flight(log, t_s)
    n = robot_xy_m.shape[0]
    p = np.repeat(idx, n)
    f = np.repeat(frac, n)
    r = np.tile(np.arange(n), idx.size)
    sender = log.sender[p].astype(np.int64)
    keep = r != sender
    p, f, r, sender = p[keep], f[keep], r[keep], sender[keep]
    src = robot_xy_m[sender]
    xy = src + f[:, None] * (robot_xy_m[r] - src)
    pos = np.column_stack([xy, z_m + 4.0 * arc_m * f * (1.0 - f)])
    rgba = np.array([STATUS_RGBA[int(s)] for s in log.status[p]]).reshape(-1, 4)
    return pos, rgba, r


def arc_points(src_xy_m: np.ndarray, dst_xy_m: np.ndarray, z_m: float, arc_m: float, k: int):
    """``k + 1`` points (k+1, 3) of the arc a marker follows from ``src_xy_m`` to ``dst_xy_m``
    (both (2,)), at fractions ``0, 1/k, ..., 1``."""
    f = np.linspace(0.0, 1.0, k + 1)
    xy = src_xy_m + f[:, None] * (dst_xy_m - src_xy_m)
    return np.column_stack([xy, z_m + 4.0 * arc_m * f * (1.0 - f)])


def fates_so_far(log: PacketLog, t_s: float, since_s: float = -np.inf) -> dict[int, int]:
    """How many packets generated at or after ``since_s`` (the clip's start) have reached their
    fate by ``t_s`` (arrival ``<= t_s``), per status code of :data:`LEGEND`."""
    with np.errstate(invalid="ignore"):
        done = (log.gen_time_s + log.delay_s <= t_s) & (log.gen_time_s >= since_s - 1e-12)
    return {code: int(np.count_nonzero(done & (log.status == code))) for code, _ in LEGEND}
