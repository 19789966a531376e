"""The fast plant: open-loop MuJoCo episodes of the team under a per-step command sequence.

With the episodes it starts (:mod:`carrynet.physics.episode` and one module per coupling:
:mod:`~carrynet.physics.callback_run`, :mod:`~carrynet.physics.actuator_run`), the only code
outside :mod:`carrynet.physics.reference` that touches ``MjData``. The coupling is chosen by
``plant.coupling`` (``docs/model.md`` section 6 has the equations and numbers):

- ``"callback"`` (default): bodies, joints and drag only; the exact force law, the propulsion,
  the trace samples and the divergence guard are evaluated by a compiled ``mjcb_passive``
  callback (:mod:`carrynet.physics.callback`), so a whole call of :meth:`PlantRun.step` is one
  ``mj_step(m, d, nstep)`` with no Python per step;
- ``"actuators"``: the original form, all coupling forces as MuJoCo-native site/refsite
  actuators (see :mod:`carrynet.physics.model`); a whole chunk of physics steps runs inside
  ``mujoco.rollout`` and every ``stride``-th state is kept.

Both apply the same law to the same state; they agree to rounding (about 1e-14 m over 200 s).

Timing convention: step ``k`` covers ``[k dt, (k+1) dt)``; command ``u_steps[k]`` is applied
during it. Trace sample ``j`` is the state at ``t_j = j * stride * dt`` together with the force
``F_i`` acting during the step that starts there (computed from that state and
``u_steps[j * stride]``). Samples cover ``[0, horizon)``: ``T = ceil(n_steps / stride)``.
"""

from __future__ import annotations

import contextlib
from typing import NamedTuple

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.mission import command
from carrynet.physics import callback
from carrynet.physics.actuator_run import ActuatorRun
from carrynet.physics.callback_run import CallbackRun
from carrynet.physics.episode import PlantRun
from carrynet.physics.geometry import (
    attachment_kinematics,
    formation_error_m,
    geometry,
    own_attachment,
)
from carrynet.physics.model import build_model
from carrynet.physics.trace import PlantDiverged, PlantTrace

_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS


def state_offsets(model: mujoco.MjModel, spec: int = _FULL) -> dict[str, int]:
    """Offsets of ``time``, ``qpos`` and ``qvel`` inside a state vector of ``spec``.

    The state layout concatenates the components of ``spec`` in increasing bit order, so the
    offset of a component is the size of the components with lower bits.
    """
    out = {}
    for name, bit in (
        ("time", mujoco.mjtState.mjSTATE_TIME),
        ("qpos", mujoco.mjtState.mjSTATE_QPOS),
        ("qvel", mujoco.mjtState.mjSTATE_QVEL),
    ):
        lower = int(spec) & (int(bit) - 1)
        out[name] = mujoco.mj_stateSize(model, lower) if lower else 0
    return out


class StateLayout(NamedTuple):
    """Where the parts of a model's ``mjSTATE_FULLPHYSICS`` state vector sit: its length
    ``size``, the index of ``time`` and the slices of ``qpos`` and ``qvel``."""

    size: int
    time: int
    qpos: slice
    qvel: slice

    @classmethod
    def of(cls, model: mujoco.MjModel) -> StateLayout:
        """The layout of ``model``'s full-physics state (:func:`state_offsets`)."""
        off = state_offsets(model)
        q0, v0 = off["qpos"], off["qvel"]
        size = mujoco.mj_stateSize(model, _FULL)
        return cls(size, off["time"], slice(q0, q0 + model.nq), slice(v0, v0 + model.nv))


class Plant:
    """The team plant for one configuration; build once, simulate many episodes.

    Not thread-safe (one ``MjData``); use one ``Plant`` per thread or process. Picklable.
    With ``plant.coupling = "callback"`` each episode has its own ``MjData`` and the process-wide
    ``mjcb_passive`` is set only while an episode steps (see :mod:`carrynet.physics.callback`).
    """

    def __init__(self, cfg: RunConfig, *, chunk_s: float = 2.0) -> None:
        self.cfg = cfg
        self.n_robots = cfg.n_robots
        self.geometry = geometry(cfg.plant, cfg.n_robots)
        self.coupling = cfg.plant.coupling
        if self.coupling == "callback":
            callback.passive()  # compiles the callback (once per process) on a probe model
        # the callback needs neither sites nor geoms: only bodies, joints and damping
        visual = self.coupling != "callback"
        self.model = build_model(cfg.plant, cfg.n_robots, visual=visual)
        self.timestep_s = float(self.model.opt.timestep)
        self.n_steps = int(round(cfg.horizon_s / self.timestep_s))
        self.chunk_s = chunk_s
        self._data = mujoco.MjData(self.model)
        #: where time, qpos and qvel sit in a full-physics state vector of :attr:`model`
        self.state_layout = StateLayout.of(self.model)
        self._initial_state = np.zeros(self.state_layout.size)
        mujoco.mj_resetData(self.model, self._data)
        mujoco.mj_getState(self.model, self._data, self._initial_state, _FULL)
        self._rollout: mj_rollout.Rollout | None = None

    # ---- pickling: the rollout thread-pool handle is rebuilt on demand ------------------------
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_rollout"] = None
        state["_data"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._data = mujoco.MjData(self.model)

    # ---- queries ------------------------------------------------------------------------------
    @property
    def initial_state(self) -> np.ndarray:
        """(nstate,) ``mjSTATE_FULLPHYSICS`` vector at t = 0 (robots at x_i^des, at rest)."""
        return self._initial_state.copy()

    def stride(self, trace_dt_s: float | None = None) -> int:
        """Physics steps per trace sample (``trace_dt_s`` must be a multiple of the timestep)."""
        trace_dt = self.cfg.sim.trace_dt_s if trace_dt_s is None else trace_dt_s
        ratio = trace_dt / self.timestep_s
        stride = int(round(ratio))
        if stride < 1 or abs(ratio - stride) > 1e-6 * max(1.0, ratio):
            raise ConfigError(
                f"trace_dt_s={trace_dt} must be a positive multiple of timestep_s={self.timestep_s}"
            )
        return stride

    def sample_times_s(self, trace_dt_s: float | None = None) -> np.ndarray:
        """(T,) times of the trace samples, ``j * stride * dt`` for ``j*stride < n_steps``."""
        return np.arange(0, self.n_steps, self.stride(trace_dt_s)) * self.timestep_s

    # ---- simulation ---------------------------------------------------------------------------
    def simulate(self, u_steps: np.ndarray, trace_dt_s: float | None = None) -> PlantTrace:
        """Run one episode from the initial state.

        u_steps: (n_steps, N, 2) unit-direction command of each robot during each physics step
        (step k covers [k dt, (k+1) dt)); robot i's propulsion force is
        ``prop_per_robot_n * u_steps[k, i]``. Returns a :class:`PlantTrace` sampled every
        ``trace_dt_s`` (default ``cfg.sim.trace_dt_s``), first sample at t = 0.

        Raises :class:`PlantDiverged` at the first step whose state is non-finite or where any
        robot's ``|x_i - x_i^des|`` exceeds ``plant.max_formation_error_m``.
        """
        n, nr = self.n_steps, self.n_robots
        u = np.asarray(u_steps, dtype=np.float64)
        if u.shape != (n, nr, 2):
            raise ValueError(f"u_steps must have shape {(n, nr, 2)}, got {u.shape}")
        run = self.start(trace_dt_s)
        run.step(u)
        return run.finish()

    def start(self, trace_dt_s: float | None = None) -> PlantRun:
        """An episode from the initial state, to be advanced with :meth:`PlantRun.step`."""
        run = CallbackRun if self.coupling == "callback" else ActuatorRun
        return run(self, self.stride(trace_dt_s))

    def rollout(
        self, state0: np.ndarray, ctrl: np.ndarray, state: np.ndarray, sensordata: np.ndarray
    ) -> None:
        """``mujoco.rollout`` of ``k = ctrl.shape[1]`` steps of :attr:`model` from ``state0``
        (1, nstate) under ``ctrl`` (1, k, nu), on the plant's own ``MjData`` (hence one
        episode at a time): fills ``state`` (1, k, nstate) and ``sensordata`` (1, k,
        nsensordata). The thread-pool handle is built on first use and kept."""
        if self._rollout is None:
            self._rollout = mj_rollout.Rollout(nthread=0)
        self._rollout.rollout(
            [self.model], [self._data], state0, ctrl, state=state, sensordata=sensordata,
            nstep=ctrl.shape[1], skip_checks=True,
        )  # fmt: skip

    def _coupled(self, data: mujoco.MjData) -> contextlib.AbstractContextManager:
        """Context in which ``data`` (of :attr:`model`) feels the coupling forces."""
        if self.coupling != "callback":
            return contextlib.nullcontext()
        ctx = callback.Context(self.geometry, self.cfg.plant.max_formation_error_m, self.timestep_s)
        return callback.attached(data, ctx)

    def diverged(self, t_s: float, what: str) -> PlantDiverged:
        """The one-line divergence error at time ``t_s`` (``what`` went wrong), with the likely
        cause: what a run raises when its guard fires."""
        return PlantDiverged(f"plant diverged at t={t_s:.3f} s: {what}; {self._likely_cause()}")

    def _likely_cause(self) -> str:
        """Linearise one step at the initial state: an unstable step means the timestep."""
        m, d = self.model, mujoco.MjData(self.model)
        a = np.zeros((2 * m.nv + m.na, 2 * m.nv + m.na))
        with self._coupled(d):
            mujoco.mj_forward(m, d)
            mujoco.mjd_transitionFD(m, d, 1e-7, 1, a, None, None, None)
        rho = float(np.max(np.abs(np.linalg.eigvals(a))))
        if rho > 1.0 + 1e-6:
            return (
                f"likely cause: timestep_s={self.timestep_s:g} is too large for the "
                f"spring-damper gains (one Euler step amplifies by {rho:.3g}; use 1e-3)"
            )
        return (
            "likely cause: the propulsion or command is too strong for the grasp spring "
            "(check plant.kprop_n, plant.kp_n_per_m and u_steps)"
        )


def mission_commands(cfg: RunConfig, timestep_s: float | None = None) -> np.ndarray:
    """(n_steps, N, 2): every robot applies the mission's ``u_d(k dt)`` (no network)."""
    dt = cfg.plant.timestep_s if timestep_s is None else timestep_s
    n = int(round(cfg.horizon_s / dt))
    ud = command(np.arange(n) * dt, cfg.mission)
    return np.repeat(ud[:, None, :], cfg.n_robots, axis=1)


def delayed_commands(u_steps: np.ndarray, robot: int, lag_steps: int) -> np.ndarray:
    """Copy of ``u_steps`` (n_steps, N, 2) where ``robot`` applies the command ``lag_steps``
    steps late (zero propulsion before its first command), like a follower on a stale packet."""
    out = np.array(u_steps, dtype=np.float64, copy=True)
    if lag_steps > 0:
        out[lag_steps:, robot] = u_steps[:-lag_steps, robot]
        out[:lag_steps, robot] = 0.0
    return out


__all__ = [
    "Plant",
    "PlantDiverged",
    "PlantRun",
    "PlantTrace",
    "StateLayout",
    "attachment_kinematics",
    "formation_error_m",
    "delayed_commands",
    "mission_commands",
    "own_attachment",
    "state_offsets",
]
