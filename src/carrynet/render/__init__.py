"""Offscreen video of one run: ``carrynet render S2 --seed 1 --out s2.mp4``.

It sits beside :mod:`carrynet.api`, not in the report: the report never simulates, this does.
:mod:`.video` runs the simulation and writes the frames (:mod:`.writers`); each frame
(:mod:`.frame`) is the MuJoCo scene (:mod:`.scene`: a camera following the payload, its path,
the packets on the air placed by :mod:`.markers`) over the strip of :mod:`.strip` (``T_s``,
``D̂``, the congested phase, command ages).
"""

from __future__ import annotations

import os

# must be set before mujoco is first imported
os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ["MUJOCO_GL"] == "osmesa":
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

from carrynet.render.video import render_video  # noqa: E402

__all__ = ["render_video"]
