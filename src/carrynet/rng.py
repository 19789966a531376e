"""Named random streams derived from one run seed (like ns-3's ``AssignStreams``).

Each part of the model draws from its own :class:`numpy.random.Generator`, keyed by a stable
name, so that two scenarios run with the same seed see the same channel draws (common random
numbers) and adding or changing one part never shifts another part's draws.
"""

from __future__ import annotations

import zlib

import numpy as np

#: Streams the built-in model uses; a user part may take any other name.
STREAMS = (
    "delay.exp", "delay.jitter", "erasure", "csma.busy", "csma.backoff", "leadership",
    "loss.gilbert_elliott", "mac.negotiation", "mac.clock",
)  # fmt: skip


def stream(seed: int, name: str) -> np.random.Generator:
    """The generator of stream ``name`` for run ``seed`` (independent of every other name)."""
    key = zlib.crc32(name.encode("utf-8"))
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(key,))))
