"""CSMA with binary exponential backoff, the Baseline of §IV and [A7].

At backoff stage ``k = 0..n_bo`` the channel is sensed busy with probability ``p_busy``; a busy
stage waits ``U{0, ..., W0 2^k - 1} * tau_bo`` and tries again; a packet still finding the
channel busy at stage ``n_bo`` is dropped (never transmitted). Each packet backs off on its own
(no queue between the leader's packets).
"""

from __future__ import annotations

import math

from numba import njit


def access(
    busy_u, backoff_u, p_busy: float, w0: int, max_stages: int, backoff_slot_s: float
) -> tuple[float, bool]:
    """Access delay of one packet from its raw draws.

    busy_u, backoff_u: (max_stages + 1,) uniforms on [0, 1). Stage ``k`` is busy iff
    ``busy_u[k] < p_busy``; its wait is ``floor(backoff_u[k] * W0 2^k)`` backoff slots.
    Returns ``(access_delay_s, dropped)``; a dropped packet has delay ``nan``.
    """
    wait_slots = 0
    for k in range(max_stages + 1):
        if busy_u[k] >= p_busy:
            return wait_slots * backoff_slot_s, False
        wait_slots += int(math.floor(backoff_u[k] * (w0 * 2**k)))
    return math.nan, True


access_nb = njit(cache=True)(access)
