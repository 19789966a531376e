"""The compiled plants a caller keeps for reuse across runs (:class:`Plants`): building a
:class:`~carrynet.physics.plant.Plant` compiles its MuJoCo model (and, once per process, the
coupling callback), so a worker holds one ``Plants`` and passes it to every run.

MuJoCo is imported when the first plant is built, not with this module: a communication-only
run never builds one, so it never imports the simulator (docs/experiments.md, "Startup").
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from carrynet.config import RunConfig

if TYPE_CHECKING:
    from carrynet.physics.plant import Plant


class Plants:
    """Compiled plants kept for reuse across runs, keyed by what the model depends on (plant
    parameters, team size, mission). The caller holds it (for example one per worker)."""

    def __init__(self, max_size: int = 4) -> None:
        self.max_size = max_size
        self._plants: dict[tuple, Plant] = {}

    def get(self, cfg: RunConfig) -> Plant:
        """The plant of ``cfg``, built on first use (the oldest one dropped beyond
        ``max_size``)."""
        key = (cfg.plant, cfg.n_robots, cfg.mission)
        if key not in self._plants:
            from carrynet.physics.plant import Plant  # MuJoCo: only when a plant is built

            if len(self._plants) >= self.max_size:
                self._plants.pop(next(iter(self._plants)))
            self._plants[key] = Plant(cfg)
        return self._plants[key]
