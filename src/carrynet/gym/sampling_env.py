"""``carrynet/SamplingPeriod-v0``: the agent is the leader's sampling controller.

One step is one controller update (every ``sampling.k_frames`` frames, ``K T_f`` = 0.102 s at
N=4); the action is the next period ``T_s``; the reward is minus the increment of
``J_combined`` over the step (plus optional plant terms). ``docs/gym.md`` documents the
spaces, the reward and the seeding; the numbers are those of the reference event loop with an
external sampling policy, so a seed gives the channel draws of ``carrynet run``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from carrynet.cosim import PlantDiverged, Plants
from carrynet.gym.base import CarrynetEnv, PlantTerms
from carrynet.gym.ledger import PARTS, Ledger, reward_of
from carrynet.gym.options import SamplingOptions, check_flag, period_of, sampling_options
from carrynet.net.channel import phase_index
from carrynet.net.mac.tdma import to_ns


def observation_names(opts: SamplingOptions) -> tuple[str, ...]:
    """Names of the observation's entries, in order."""
    names = ["dhat_s", "loss_recent", "ts_s", "segment_time_s"]
    if opts.observe_phase:
        names.append("phase")
    if not opts.comm_only:
        names += ["formation_error_m", "command_age_s"]
    return tuple(names)


def observation_space(opts: SamplingOptions) -> spaces.Box:
    """The documented ``Box`` (float64), bounds per entry of :func:`observation_names`."""
    cfg, s = opts.cfg, opts.cfg.sampling
    lo = [0.0, 0.0, min(s.t_min_s, s.t_fixed_s), 0.0]
    hi = [np.inf, 1.0, max(s.t_max_s, s.t_fixed_s), cfg.mission.segment_s]
    if opts.observe_phase:
        lo.append(0.0)
        hi.append(float(len(cfg.channel.phases) - 1))
    if not opts.comm_only:
        lo += [0.0, 0.0]
        hi += [10.0 * cfg.plant.max_formation_error_m, cfg.horizon_s]
    return spaces.Box(np.array(lo), np.array(hi), dtype=np.float64)


def action_space(opts: SamplingOptions) -> spaces.Space:
    """``Box([T_min], [T_max])`` float64 (s), or ``Discrete`` over ``opts.periods_s``."""
    if opts.action_type == "discrete":
        return spaces.Discrete(opts.periods_s.shape[0])
    s = opts.cfg.sampling
    return spaces.Box(np.array([s.t_min_s]), np.array([s.t_max_s]), dtype=np.float64)


class SamplingPeriodEnv(CarrynetEnv):
    """The leader's sampling period, decided every ``K`` frames.

    Options (all validated; ``ValueError`` names the field and the allowed values):
    ``scenario`` (a carrynet scenario; its sampling policy is replaced by the agent),
    ``profile``, ``n_robots``, ``comm_only`` (default True; False runs the MuJoCo plant in the
    closed loop), ``horizon_s`` (whole mission segments), ``action_type`` (``"continuous"`` or
    ``"discrete"``), ``observe_phase``, ``reward_weights`` (``J_D, J_rate, C_loss, C_delay,
    J_imb, V, diverged``), ``loss_window_s``, ``overrides`` (dotted settings, as ``--set``),
    ``plants`` (a :class:`carrynet.Plants` to reuse compiled plants), ``reference`` (with
    the plant: the plain closed loop even where the compiled one can run; the same numbers).
    """

    def __init__(self, scenario: str = "S1", *, profile: str | None = None,
                 n_robots: int | None = None, comm_only: bool = True,
                 horizon_s: float | None = None, action_type: str = "continuous",
                 observe_phase: bool = False, reward_weights: dict | None = None,
                 loss_window_s: float = 1.0, overrides: dict | None = None,
                 plants: Plants | None = None, render_mode: None = None,
                 reference: bool = False) -> None:  # fmt: skip
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r} is not one of None")
        self.opts = sampling_options(
            scenario, profile=profile, n_robots=n_robots, comm_only=comm_only,
            horizon_s=horizon_s, action_type=action_type, observe_phase=observe_phase,
            reward_weights=reward_weights, loss_window_s=loss_window_s, overrides=overrides,
        )  # fmt: skip
        check_flag("reference", reference)
        super().__init__(self.opts.cfg, self.opts.comm_only, plants, reference)
        self.observation_space = observation_space(self.opts)
        self.action_space = action_space(self.opts)
        self.observation_names = observation_names(self.opts)
        w = self.opts.weights
        self.part_weights = tuple(w[k] for k in PARTS)  # the reward weights in PARTS order
        self.loss_window_ns = to_ns(self.opts.loss_window_s)
        self.segment_ns = to_ns(self.opts.cfg.mission.segment_s)

    # ---- gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start seed ``seed`` and run to the first decision (``t = K T_f``)."""
        run = self._start(seed)
        self.ledger = Ledger(run.cfg, run.ep.initial_period_s, run.ep.capacity)
        self.plant_terms = PlantTerms(run)
        self._prev = (0.0, 0.0, 0.0, 0.0)
        self._prev_plant = (0.0, 0.0)
        self.pending_error = None  # a divergence before the first decision ends the first step
        try:
            self.t_ns = run.until_tick()
        except PlantDiverged as err:
            self.pending_error, self.t_ns = err, self.reached_ns()
        self.ledger.update(run.loop, self.t_ns)
        return self.observe(), self.step_info()

    def step(self, action: Any):
        """Apply ``action`` as the period from this tick on and run to the next decision (or
        the horizon). Returns ``(obs, reward, terminated, False, info)``."""
        run = self._check_running()
        period, clipped = period_of(action, self.opts)
        exc, t_next, t_end = self.pending_error, None, self.t_ns
        if exc is None:
            try:
                t_next, t_end = self._advance(run, period)
            except PlantDiverged as err:
                exc, t_next, t_end = err, None, self.reached_ns()
        self.t_ns = t_end
        self.ledger.update(run.loop, t_end)
        reward, parts = self.reward_terms(exc is not None)
        info = self.step_info(action_clipped=clipped, **parts)
        if t_next is None:
            self.end_info(info, exc)
        return self.observe(), reward, t_next is None, False, info

    def _advance(self, run, period: float) -> tuple[int | None, int]:
        """Run the tick with ``period`` and on to the next decision: ``(its time or None at
        the horizon, the time reached)`` in ns."""
        run.loop.sampling_state[0] = period
        run.pass_tick(self.t_ns)
        self.ledger.period_s = period
        t_next = run.until_tick()
        if t_next is None:
            run.finish()
            return None, to_ns(run.cfg.horizon_s)
        return t_next, t_next

    # ---- observation, reward, info ------------------------------------------------------------
    def reward_terms(self, diverged: bool) -> tuple[float, dict[str, float]]:
        now = self.ledger.objective()
        reward = reward_of(self._prev, now, self.part_weights)
        parts = {f"d{k}": b - a for k, a, b in zip(PARTS, self._prev, now, strict=True)}
        self._prev = now
        if not self._comm_only:
            w = self.opts.weights
            plant = self.plant_terms.totals()
            d_imb, d_v = plant[0] - self._prev_plant[0], plant[1] - self._prev_plant[1]
            reward -= w["J_imb"] * d_imb + w["V"] * d_v + (w["diverged"] if diverged else 0.0)
            parts.update(dJ_imb=d_imb, dV=d_v)
            self._prev_plant = plant
        return float(reward), parts

    def observe(self) -> np.ndarray:
        run, t_ns, cfg = self.run, self.t_ns, self.run.cfg
        dhat = run.loop.dhat
        obs = [
            0.0 if math.isnan(dhat) else dhat,
            self.ledger.recent_loss(t_ns, self.loss_window_ns),
            self.ledger.period_s,
            (t_ns % self.segment_ns) * 1e-9,
        ]
        if self.opts.observe_phase:
            obs.append(float(phase_index(t_ns * 1e-9, run.ep.phases.start_s)))
        if run.closed is not None:
            obs += _plant_observation(run, cfg)
        return np.array(obs, dtype=np.float64)

    def step_info(self, **extra: Any) -> dict[str, Any]:
        return {
            "t_s": self.t_ns * 1e-9,
            "dhat_s": self.run.loop.dhat,
            "period_s": self.ledger.period_s,
            "run_seed": self.run_seed,
            **extra,
        }


def _plant_observation(run, cfg) -> list[float]:
    """``[newest max formation error (m), max command age (s)]``, capped at the space's
    bounds (a diverged plant may be non-finite)."""
    view = run.closed.view if run.closed.view is not None else run.closed.open_view()
    cap = 10.0 * cfg.plant.max_formation_error_m
    err = float(np.max(view.formation_error_m))
    age = float(np.max(view.command_age_s))
    err = cap if not err <= cap else max(err, 0.0)
    age = cfg.horizon_s if not age <= cfg.horizon_s else max(age, 0.0)
    return [err, age]
