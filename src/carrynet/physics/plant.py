"""The fast plant: open-loop MuJoCo episodes of the team under a per-step command sequence.

The only code outside :mod:`carrynet.physics.reference` that touches ``MjData``. The coupling
is chosen by ``plant.coupling`` (``docs/model.md`` section 6 has the equations and numbers):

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

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.mission import command
from carrynet.physics import callback
from carrynet.physics.episode import (
    PlantDiverged,
    PlantRun,
    PlantTrace,
    _ActuatorRun,
    _CallbackRun,
)
from carrynet.physics.model import ROBOT_DOF0, Geometry, build_model, geometry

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


def formation_error_m(geo: Geometry, qpos: np.ndarray) -> np.ndarray:
    """``|x_i - x_i^des|`` for qpos (k, 3 + 2N): (k, N) m (the guard's cheap form)."""
    psi = qpos[:, 2:3]
    c, s = np.cos(psi), np.sin(psi)
    rx, ry = geo.attach_b_m[:, 0], geo.attach_b_m[:, 1]
    dx = qpos[:, ROBOT_DOF0::2] - qpos[:, 0:1] - c * rx + s * ry
    dy = qpos[:, ROBOT_DOF0 + 1 :: 2] - qpos[:, 1:2] - s * rx - c * ry
    return np.sqrt(dx * dx + dy * dy)


def attachment_kinematics(
    geo: Geometry, qpos: np.ndarray, qvel: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World attachment points and their material velocities, vectorised.

    qpos, qvel: (..., 3 + 2N). Returns ``x_att = p_b + R(psi) r_i^b`` and
    ``v_att = v_b + psi_dot z x R(psi) r_i^b``, each (..., N, 2).
    """
    psi = qpos[..., 2]
    c, s = np.cos(psi)[..., None], np.sin(psi)[..., None]
    rx, ry = geo.attach_b_m[:, 0], geo.attach_b_m[:, 1]
    wx = c * rx - s * ry  # (..., N): R(psi) r_i^b
    wy = s * rx + c * ry
    x_att = np.stack([qpos[..., 0:1] + wx, qpos[..., 1:2] + wy], axis=-1)
    w = qvel[..., 2:3]
    v_att = np.stack([qvel[..., 0:1] - w * wy, qvel[..., 1:2] + w * wx], axis=-1)
    return x_att, v_att


def own_attachment(
    geo: Geometry, pose: np.ndarray, vel: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each robot's own attachment point and its velocity for a payload state per robot:
    pose ``(..., N, 3)`` (x, y, psi of the payload as robot ``i`` sees it) and vel ``(..., N, 3)``.
    Returns ``x_att, v_att`` ``(..., N, 2)``: robot ``i``'s entries of
    :func:`attachment_kinematics` for its own payload state, in O(N) instead of O(N^2)."""
    psi = pose[..., 2]
    c, s = np.cos(psi), np.sin(psi)
    rx, ry = geo.attach_b_m[:, 0], geo.attach_b_m[:, 1]
    wx = c * rx - s * ry
    wy = s * rx + c * ry
    x_att = np.stack([pose[..., 0] + wx, pose[..., 1] + wy], axis=-1)
    w = vel[..., 2]
    v_att = np.stack([vel[..., 0] - w * wy, vel[..., 1] + w * wx], axis=-1)
    return x_att, v_att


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
        self._nstate = mujoco.mj_stateSize(self.model, _FULL)
        off = state_offsets(self.model)
        nq, nv = self.model.nq, self.model.nv
        self._t_ix = off["time"]
        self._q_sl = slice(off["qpos"], off["qpos"] + nq)
        self._v_sl = slice(off["qvel"], off["qvel"] + nv)
        self._initial_state = np.zeros(self._nstate)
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
        if self.coupling == "callback":
            return _CallbackRun(self, self.stride(trace_dt_s))
        if self._rollout is None:
            self._rollout = mj_rollout.Rollout(nthread=0)
        return _ActuatorRun(self, self.stride(trace_dt_s))

    def _coupled(self, data: mujoco.MjData) -> contextlib.AbstractContextManager:
        """Context in which ``data`` (of :attr:`model`) feels the coupling forces."""
        if self.coupling != "callback":
            return contextlib.nullcontext()
        ctx = callback.Context(self.geometry, self.cfg.plant.max_formation_error_m, self.timestep_s)
        return callback.attached(data, ctx)

    def _diverged(self, t_s: float, what: str) -> PlantDiverged:
        """The one-line divergence error at time ``t_s``."""
        return PlantDiverged(f"plant diverged at t={t_s:.3f} s: {what}; {self._likely_cause()}")

    def _guard(self, states: np.ndarray, start: int) -> None:
        """Raise :class:`PlantDiverged` on the first bad state among the chunk's ``states``
        (k, nstate), the states after steps ``start .. start+k-1``."""
        k = states.shape[0]
        dt = self.timestep_s
        expect_t = (start + 1 + np.arange(k)) * dt
        q = states[:, self._q_sl]
        finite = np.isfinite(states).all(axis=1)
        # MuJoCo resets the data on a huge/NaN acceleration: time stops advancing then
        clock_ok = np.abs(states[:, self._t_ix] - expect_t) <= 1e-6 * dt + 1e-9 * expect_t
        with np.errstate(invalid="ignore", over="ignore"):
            err = formation_error_m(self.geometry, q)
        limit = self.cfg.plant.max_formation_error_m
        bad_err = ~(err <= limit).all(axis=1)
        bad = ~finite | ~clock_ok | bad_err
        if not bad.any():
            return
        i = int(np.argmax(bad))
        t_s = (start + 1 + i) * dt
        if finite[i] and clock_ok[i]:
            robot = int(np.argmax(err[i]))
            what = (
                f"robot {robot} formation error {err[i, robot]:.3g} m exceeds "
                f"plant.max_formation_error_m={limit:g}"
            )
        else:
            bad_rows = ~np.isfinite(q[i, ROBOT_DOF0:].reshape(-1, 2)).all(axis=1)
            robot = int(np.argmax(bad_rows)) if bad_rows.any() else int(np.argmax(err[i - 1]))
            what = f"state turned non-finite (MuJoCo instability) near robot {robot}"
        raise self._diverged(t_s, what)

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

    def _trace(self, samples: np.ndarray, force: np.ndarray, stride: int) -> PlantTrace:
        nr = self.n_robots
        t_count = samples.shape[0]
        q = samples[:, self._q_sl]
        v = samples[:, self._v_sl]
        robot_pos = q[:, ROBOT_DOF0:].reshape(t_count, nr, 2)
        robot_vel = v[:, ROBOT_DOF0:].reshape(t_count, nr, 2)
        x_att, v_att = attachment_kinematics(self.geometry, q, v)
        return PlantTrace(
            time_s=np.arange(t_count) * (stride * self.timestep_s),
            payload_pose=q[:, :3].copy(),
            payload_vel=v[:, :3].copy(),
            robot_pos_m=robot_pos.copy(),
            robot_vel_m_s=robot_vel.copy(),
            force_n=force,
            pos_err_m=robot_pos - x_att,
            vel_err_m_s=robot_vel - v_att,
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
    "attachment_kinematics",
    "formation_error_m",
    "delayed_commands",
    "mission_commands",
    "state_offsets",
]
