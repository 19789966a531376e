"""One plant episode in progress: :class:`PlantRun`, the part every coupling shares (the
checks of a step, MuJoCo's warnings, the end of the episode). One subclass per coupling:
:class:`carrynet.physics.actuator_run.ActuatorRun` and
:class:`carrynet.physics.callback_run.CallbackRun`.

:meth:`carrynet.physics.plant.Plant.start` makes the run of the plant's coupling; the timing
convention is that module's. A run reads its plant through the plant's public attributes only
(``model``, ``n_steps``, ``timestep_s``, ``state_layout``, :meth:`~Plant.diverged`, ...).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from carrynet.physics.trace import PlantDiverged, PlantTrace

if TYPE_CHECKING:
    from carrynet.physics.plant import Plant


@contextlib.contextmanager
def captured_mujoco_warnings() -> Iterator[list[str]]:
    """Collect MuJoCo warnings instead of printing them and appending to ``MUJOCO_LOG.TXT`` in
    the working directory (its default). Process-global while active; restores the previous
    handler."""
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)


class PlantRun:
    """One episode in progress: :meth:`step` advances it by the next commands, :meth:`finish`
    returns its :class:`PlantTrace`. Every call except the last must cover a whole number of
    trace samples. (``Plant.start`` returns the subclass of the plant's coupling, which
    implements ``_advance(u)``, the stepping itself, and ``_trace()``, the trace at the end.)
    """

    def __init__(self, plant: Plant, stride: int) -> None:
        self.plant = plant
        self.stride = stride
        self.steps_done = 0
        self._warnings: list[str] = []

    @property
    def qpos(self) -> np.ndarray:
        """(3 + 2N,) the current positions (payload x, y, yaw, then robot x, y)."""
        raise NotImplementedError

    @property
    def qvel(self) -> np.ndarray:
        """(3 + 2N,) the current velocities, in the layout of :attr:`qpos`."""
        raise NotImplementedError

    def step(self, u: np.ndarray) -> None:
        """Advance by ``u.shape[0]`` physics steps; u: (k, N, 2) unit-direction commands."""
        if self.steps_done % self.stride:
            raise ValueError("PlantRun.step: the previous call ended between trace samples")
        if self.steps_done + u.shape[0] > self.plant.n_steps:
            raise ValueError("PlantRun.step: commands beyond the mission's horizon")
        if u.shape[0] == 0:
            return
        with captured_mujoco_warnings() as warnings:
            self._advance(u)
        self._warnings.extend(warnings)

    def _advance(self, u: np.ndarray) -> None:
        raise NotImplementedError

    def _trace(self) -> PlantTrace:
        raise NotImplementedError

    def finish(self) -> PlantTrace:
        """The trace of the whole episode (all steps must have run)."""
        if self.steps_done != self.plant.n_steps:
            raise ValueError(
                f"PlantRun.finish after {self.steps_done} of {self.plant.n_steps} steps"
            )
        if self._warnings:  # the guard did not fire, yet MuJoCo reported trouble
            raise PlantDiverged(f"plant diverged: MuJoCo warning: {self._warnings[0]}")
        return self._trace()
