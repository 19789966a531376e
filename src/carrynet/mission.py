"""The leader's motion command ``u_d(t)``: 20 segments of 10 s, directions x, y, -x, -y, ...

§III-B of the paper and [A5]: the unit vectors ``(+1,0), (0,+1), (-1,0), (0,-1)`` repeat, so the
payload traces squares and stays near the origin.
"""

from __future__ import annotations

import numpy as np

from carrynet.config import MissionConfig

DIRECTIONS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])


def segment_index(t_s: np.ndarray | float, mission: MissionConfig) -> np.ndarray:
    """Segment of each time, clipped to the last segment; shape as ``t_s``."""
    k = np.floor(np.asarray(t_s, dtype=np.float64) / mission.segment_s).astype(np.int64)
    return np.clip(k, 0, mission.n_segments - 1)


def command(t_s: np.ndarray | float, mission: MissionConfig) -> np.ndarray:
    """``u_d(t)``: shape ``t_s.shape + (2,)``, unit vectors (dimensionless)."""
    return DIRECTIONS[segment_index(t_s, mission) % 4]
