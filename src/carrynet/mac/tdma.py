"""TDMA slot schedule, §III-C and DESIGN §1.2.

Frame ``T_f = N * slot + guard``. Slot ``i`` (0-based robot index, the paper's slot ``i+1``) of
frame ``k`` starts at ``k T_f + i * slot``. A packet generated at ``t`` leaves at the start of
its sender's next slot at or after ``t``. Times are integer nanoseconds so that "at or after"
is exact.
"""

from __future__ import annotations

from numba import njit

NS_PER_S = 1_000_000_000


def to_ns(t_s: float) -> int:
    """Seconds to integer nanoseconds (rounded)."""
    return int(round(t_s * NS_PER_S))


def slot_start_ns(frame_k: int, slot_i: int, slot_ns: int, frame_ns: int) -> int:
    """Start of slot ``slot_i`` (0-based) in frame ``frame_k``."""
    return frame_k * frame_ns + slot_i * slot_ns


def next_slot_ns(t_ns: int, slot_i: int, slot_ns: int, frame_ns: int) -> int:
    """Start of the first slot ``slot_i`` at or after ``t_ns``:
    ``k = ceil((t - i*slot) / T_f)``, ``t_tx = k T_f + i*slot``."""
    offset = slot_i * slot_ns
    k = -((offset - t_ns) // frame_ns)  # ceil division for integers
    return k * frame_ns + offset


next_slot_ns_nb = njit(cache=True)(next_slot_ns)
