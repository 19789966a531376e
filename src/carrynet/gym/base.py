"""What the two environments share: seeding (the reset seed is the run seed), the episode
driver, the plant's reward terms and the end of an episode on a plant divergence."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from carrynet.config import RunConfig
from carrynet.cosim import Plants, summarize
from carrynet.errors import SimulationError
from carrynet.gym.driver import EpisodeRun
from carrynet.net.mac.tdma import to_ns
from carrynet.net.packets import PacketLog

MAX_SEED = 2**63 - 1


class PlantTerms:
    """The plant's running reward terms: ``J_imb`` and ``V`` averaged over the trace samples
    of the evaluation window (their sums over an episode are the run's mean ``J_imb``,
    ``J_imb_mean``, and mean ``V``)."""

    def __init__(self, run: EpisodeRun) -> None:
        self.run = run
        w0, w1 = run.cfg.window_s
        self.w0, self.w1 = w0, w1
        if run.closed is None:
            self.n_window = 1
        else:
            t = run.closed.plant.sample_times_s(run.cfg.sim.trace_dt_s)
            self.n_window = max(1, int(np.sum((t >= w0) & (t < w1))))
        self.read = 0
        self.sum_imb = self.sum_v = 0.0

    def totals(self) -> tuple[float, float]:
        """``(J_imb, V)`` so far: sums over the samples read, over the window's count."""
        for t_s, j_imb, v in self.run.samples(self.read):
            if self.w0 <= t_s < self.w1:
                self.sum_imb += j_imb
                self.sum_v += v
            self.read += 1
        return self.sum_imb / self.n_window, self.sum_v / self.n_window


class CarrynetEnv(gymnasium.Env):
    """Base of the carrynet environments: ``reset(seed=s)`` runs seed ``s`` (the channel
    draws of ``carrynet run --seed s``); ``reset()`` without a seed draws the next run seed
    from the environment's generator, which ``reset(seed=s)`` seeds."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, cfg: RunConfig, comm_only: bool, plants: Plants | None,
                 reference: bool = False) -> None:  # fmt: skip
        self._cfg = cfg
        self._comm_only = comm_only
        self._reference = bool(reference)
        self._plants = None if comm_only else (plants or Plants(1))
        self.run: EpisodeRun | None = None
        self.run_seed: int | None = None
        self._ended = True
        self._closed = False

    def close(self) -> None:
        """Release the episode; :meth:`step` and :meth:`reset` raise afterwards."""
        self._closed = True
        if self.run is not None:
            self.run.close()
        self.run = None
        self._ended = True
        super().close()

    def _check_open(self) -> None:
        if getattr(self, "_closed", False):
            raise RuntimeError("the environment is closed: make a new one (gymnasium.make)")

    def _start(self, seed: int | None) -> EpisodeRun:
        """A new episode: seed ``seed``, or one drawn from ``np_random``."""
        self._check_open()
        super().reset(seed=seed)
        run_seed = seed if seed is not None else int(self.np_random.integers(0, MAX_SEED))
        self.run_seed = int(run_seed)
        if self.run is not None:
            self.run.close()  # ns-3: one episode per process at a time
            self.run = None
        self.run = EpisodeRun(self._cfg.replace(seed=self.run_seed), comm_only=self._comm_only,
                              plants=self._plants, reference=self._reference)  # fmt: skip
        self._ended = False
        return self.run

    def _check_running(self) -> EpisodeRun:
        self._check_open()
        if self.run is None or self._ended:
            raise RuntimeError("the episode has ended (or not begun): call reset() first")
        return self.run

    def reached_ns(self) -> int:
        """How far the network has run when a plant window failed: that window's end."""
        closed = self.run.closed
        return min(closed.window_end_ns, to_ns(self._cfg.horizon_s))

    def end_info(self, info: dict[str, Any], exc: SimulationError | None) -> None:
        """The reason the episode ended and, at the horizon, its summary metrics."""
        self._ended = True
        if exc is not None:
            info.update(termination="plant_diverged", reason=str(exc))
            return
        info["termination"] = "horizon"
        info["metrics"] = summarize(self.run.cfg, self.run.result)

    def packet_log(self) -> PacketLog:
        """The episode's packet log (so far, or whole once it has ended at the horizon)."""
        if self.run is None:
            raise RuntimeError("no episode yet: call reset() first")
        if self.run.result is not None:
            return self.run.result.log
        return self.run.loop.log()
