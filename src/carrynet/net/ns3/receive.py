"""ns-3's receptions into the episode's per-receiver arrays, in one compiled pass per crossing.

The helper writes each reception ``(packet, robot, time_ns)`` through to numpy arrays that the
loop owns (``Episode::SetReceptionsOut``); :func:`take_receptions` turns the new ones into the
per-receiver outcome (delay, status, arrival time) and the entries of
:class:`~carrynet.net.ns3.plantloop.Availability` (what a robot can use from its arrival on),
with the arithmetic of the plain numpy form it replaces (tested in tests/test_ns3_speed.py).
"""

from __future__ import annotations

import numpy as np

from carrynet.net.lazyjit import njit
from carrynet.net.packets import DELIVERED, LATE


@njit(cache=True)
def take_receptions(packet, robot, t_ns, gen_ns, d_max_s, rx_delay, rx_status, rx_time_ns,
                    d_out, av_t, av_robot, av_gen, av_packet, count):  # fmt: skip
    """Receptions ``packet, robot, t_ns (K,)`` (int64) of packets generated at ``gen_ns``:
    ``rx_delay``, ``rx_status``, ``rx_time_ns (P, N)`` set at ``[packet, robot]`` (delay
    ``(t - gen) * 1e-9`` s, LATE beyond ``d_max_s`` else DELIVERED), each delay in ``d_out
    (K,)``, and a delivered one appended to the availability arrays from ``count`` on
    ``(gen_s + delay, robot, gen_s, packet)`` (the caller makes room for ``K``). Returns the
    new count."""
    for k in range(packet.shape[0]):
        j, i, t = packet[k], robot[k], t_ns[k]
        d = (t - gen_ns[j]) * 1e-9
        d_out[k] = d
        rx_delay[j, i] = d
        rx_time_ns[j, i] = t
        if d > d_max_s:
            rx_status[j, i] = LATE
        else:
            rx_status[j, i] = DELIVERED
            g = gen_ns[j] * 1e-9
            av_t[count], av_robot[count], av_gen[count], av_packet[count] = g + d, i, g, j
            count += 1
    return count


def take_receptions_plain(packet: np.ndarray, robot: np.ndarray, t_ns: np.ndarray,
                          gen_ns: np.ndarray, d_max_s: float, rx_delay: np.ndarray,
                          rx_status: np.ndarray, rx_time_ns: np.ndarray
                          ) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:  # fmt: skip
    """The numpy form :func:`take_receptions` replaced (the reference of its test): sets the
    per-receiver arrays and returns the delays and the availability entries
    ``(available_s, robot, gen_s, packet)`` of the delivered receptions."""
    d = (t_ns - gen_ns[packet]) * 1e-9
    rx_delay[packet, robot] = d
    rx_status[packet, robot] = np.where(d > d_max_s, LATE, DELIVERED)
    rx_time_ns[packet, robot] = t_ns
    ok = d <= d_max_s
    gen_s = gen_ns[packet[ok]] * 1e-9
    return d, (gen_s + d[ok], robot[ok], gen_s, packet[ok])
