"""What the benches share: the floor (bare MuJoCo stepping of the bodies alone) and the timing
helpers, so that every ratio is taken against the same floor measured in the same run.

Imported by ``bench/plant.py``, ``bench/event.py`` and ``bench/scale.py`` (run as
``python bench/<name>.py``: this folder is then first on the path).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import mujoco
import numpy as np

from carrynet.config import RunConfig
from carrynet.physics.model import build_model


def best_of(repeat: int, fn: Callable[[], object]) -> float:
    """The best wall time (s) of ``repeat`` calls of ``fn``."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


class Stepper:
    """A model stepped by one bare ``mj_step(nstep)`` from its reset state, zero force."""

    def __init__(self, model: mujoco.MjModel, n_steps: int) -> None:
        self.model, self.data, self.n = model, mujoco.MjData(model), n_steps

    def __call__(self) -> None:
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_step(self.model, self.data, nstep=self.n)


def floor_model(cfg: RunConfig, visual: bool = False) -> mujoco.MjModel:
    """The floor: bodies, joints and damping only (``visual=True``: plus the light, geoms and
    sites of ``build_model(..., actuators=False)``)."""
    return build_model(cfg.plant, cfg.n_robots, actuators=False, visual=visual)


def interleaved(fns: dict[str, Callable[[], object]], repeat: int) -> dict[str, float]:
    """Best time of each function over ``repeat`` rounds that call every one of them once (so
    that a slow spell of the shared machine hits all of them alike)."""
    best = dict.fromkeys(fns, np.inf)
    for _ in range(repeat):
        for key, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            best[key] = min(best[key], time.perf_counter() - t0)
    return best
