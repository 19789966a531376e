"""What the environments share before a run: the configuration resolved from a scenario and
the options, validated; the sampling policy part the environment drives; the action rule.

The environment decides the sampling period through a sampling policy part of its own,
``gym_external`` (``gym_external_plant`` with the plant): a plain-Python policy that ticks
every ``sampling.k_frames`` frames like FF+PI and returns ``state[0]``, which the environment
writes just before each tick (with the plant, its compiled form runs in the compiled closed
loop, :mod:`carrynet.closedloop`). So the network runs exactly as for any other policy, in the
reference event loop, and a seed gives the channel draws of ``carrynet run`` with that seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from carrynet.config import RunConfig
from carrynet.net.mac.tdma import to_ns
from carrynet.net.sampling import SamplingBase, align_period_s, register_sampling
from carrynet.scenarios import scenario_config

ACTION_TYPES = ("continuous", "discrete")
#: Reward weights of the sampling environment, by the increment they weigh.
SAMPLING_WEIGHTS = {"J_D": 1.0, "J_rate": 1.0, "C_loss": 1.0, "C_delay": 1.0,
                    "J_imb": 0.0, "V": 0.0, "diverged": 1.0}  # fmt: skip
PLANT_WEIGHTS = ("J_imb", "V")
#: Reward weights of the leadership environment.
LEADERSHIP_WEIGHTS = {"unfairness": 1.0, "loss": 1.0, "diverged": 1.0}


class ExternalPeriod(SamplingBase):
    """The period the environment set: ``state[0]`` (s), written before each tick; ticks
    every ``k_frames`` frames; starts at ``sampling.t_fixed_s``. Plain Python."""

    compiled = None
    reads_plant = False

    def tick_s(self, params: Any, cfg: RunConfig) -> float:
        return cfg.sampling.k_frames * cfg.frame_s

    def tick(self, t_s, dhat_s, state, consts, plant=None) -> float:
        return float(state[0])


@njit(cache=True)
def external_tick_nb(t_s, dhat_s, state, c, view):
    """The compiled tick of :class:`ExternalPeriodPlant`: ``state[0]``."""
    return state[0]


@njit(cache=True)
def never_send_nb(t_s, last_sent_s, state, c, view):
    """It never asks to send now."""
    return False


class ExternalPeriodPlant(ExternalPeriod):
    """:class:`ExternalPeriod` in the closed loop (the environment reads the plant); its
    ``compiled_closed`` form runs in the compiled closed loop (:mod:`carrynet.closedloop`)."""

    reads_plant = True
    compiled_closed = (external_tick_nb, never_send_nb)


register_sampling("gym_external", ExternalPeriod())
register_sampling("gym_external_plant", ExternalPeriodPlant())


def check_choice(name: str, value: Any, allowed: tuple) -> None:
    """``ValueError`` naming ``name`` and the allowed values unless ``value`` is one."""
    if not isinstance(value, type(allowed[0])) or value not in allowed:
        raise ValueError(f"{name}={value!r} is not one of {', '.join(map(str, allowed))}")


def check_weights(given: dict[str, float] | None, defaults: dict[str, float],
                  comm_only: bool) -> dict[str, float]:  # fmt: skip
    """The defaults updated by ``given``; unknown names, non-finite values and plant terms
    without the plant are refused."""
    out = dict(defaults)
    for key, value in (given or {}).items():
        if key not in defaults:
            raise ValueError(
                f"reward_weights[{key!r}] is not a reward term; allowed: {', '.join(defaults)}"
            )
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            raise ValueError(f"reward_weights[{key!r}]={value!r}: expected a finite number")
        if comm_only and key in PLANT_WEIGHTS and value != 0:
            raise ValueError(f"reward_weights[{key!r}] needs the plant: use comm_only=False")
        out[key] = float(value)
    return out


def check_flag(name: str, value: Any) -> None:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}={value!r}: expected True or False")


def resolve_config(scenario: str, *, profile: str | None, n_robots: int | None,
                   horizon_s: float | None, overrides: dict[str, Any] | None,
                   sampling_policy: str | None) -> RunConfig:  # fmt: skip
    """The scenario's configuration (seed 0) with the options; ``sampling_policy`` (when
    given) replaces the scenario's. ``horizon_s`` must be a whole number of mission segments.
    Unknown scenarios, profiles and settings raise ``ValueError`` (``ConfigError``) naming
    the field and the allowed values."""
    ov = dict(overrides or {})
    if sampling_policy is not None and "sampling.policy" in ov:
        raise ValueError("overrides['sampling.policy']: the environment sets the sampling policy")
    cfg = scenario_config(scenario, n_robots=n_robots, profile=profile, seed=0, overrides=ov)
    extra: dict[str, Any] = {}
    if horizon_s is not None:
        seg = cfg.mission.segment_s
        ok = isinstance(horizon_s, (int, float)) and not isinstance(horizon_s, bool)
        k = round(horizon_s / seg) if ok and math.isfinite(horizon_s) else 0
        if k < 1 or abs(k * seg - horizon_s) > 1e-9 * max(1.0, horizon_s):
            raise ValueError(
                f"horizon_s={horizon_s!r} must be a whole number of mission segments of "
                f"{seg:g} s (mission.segment_s): allowed {seg:g}, {2 * seg:g}, {3 * seg:g}, ..."
            )
        extra["mission.n_segments"] = int(k)
    if sampling_policy is not None:
        extra["sampling.policy"] = sampling_policy
    cfg = cfg.with_overrides(extra)
    cfg.check_network()  # the simulator, its profile and MAC, ns-3 installed: before any work
    return cfg


@dataclass(frozen=True)
class SamplingOptions:
    """The sampling environment's resolved options. ``cfg``: the run configuration (seed 0;
    each episode replaces the seed); ``periods_s``: the periods of the discrete actions."""

    cfg: RunConfig
    comm_only: bool
    action_type: str
    observe_phase: bool
    weights: dict[str, float]
    loss_window_s: float
    periods_s: np.ndarray

    @property
    def tick_ns(self) -> int:
        """Interval between decisions (``k_frames`` frames) in ns."""
        return to_ns(self.cfg.sampling.k_frames * self.cfg.frame_s)


def sampling_options(scenario: str = "S1", *, profile: str | None = None,
                     n_robots: int | None = None, comm_only: bool = True,
                     horizon_s: float | None = None, action_type: str = "continuous",
                     observe_phase: bool = False, reward_weights: dict | None = None,
                     loss_window_s: float = 1.0, overrides: dict | None = None
                     ) -> SamplingOptions:  # fmt: skip
    """Validate the options of ``carrynet/SamplingPeriod-v0`` (see ``docs/gym.md``)."""
    check_flag("comm_only", comm_only)
    check_flag("observe_phase", observe_phase)
    check_choice("action_type", action_type, ACTION_TYPES)
    check_window(loss_window_s)
    policy = "gym_external" if comm_only else "gym_external_plant"
    cfg = resolve_config(scenario, profile=profile, n_robots=n_robots, horizon_s=horizon_s,
                         overrides=overrides, sampling_policy=policy)  # fmt: skip
    if cfg.sampling.k_frames * cfg.frame_s >= cfg.horizon_s:
        raise ValueError(
            f"horizon_s={cfg.horizon_s:g} must exceed one decision interval "
            f"(sampling.k_frames x T_f = {cfg.sampling.k_frames * cfg.frame_s:g} s)"
        )
    return SamplingOptions(
        cfg=cfg,
        comm_only=bool(comm_only),
        action_type=action_type,
        observe_phase=bool(observe_phase),
        weights=check_weights(reward_weights, SAMPLING_WEIGHTS, bool(comm_only)),
        loss_window_s=float(loss_window_s),
        periods_s=slot_periods_s(cfg),
    )


def check_window(loss_window_s: Any) -> None:
    ok = isinstance(loss_window_s, (int, float)) and not isinstance(loss_window_s, bool)
    if not (ok and math.isfinite(loss_window_s) and loss_window_s > 0):
        raise ValueError(f"loss_window_s={loss_window_s!r} is out of range: allowed (0, inf)")


def slot_periods_s(cfg: RunConfig) -> np.ndarray:
    """Every period the controller's rounding can give: ``(n,)`` s, whole slots within
    ``[T_min, T_max]`` (0.024, 0.028, ..., 0.120 s with 4 ms slots)."""
    s, slot = cfg.sampling, cfg.frame.slot_s
    lo = align_period_s(s.t_min_s, slot, s.t_min_s, s.t_max_s)
    hi = align_period_s(s.t_max_s, slot, s.t_min_s, s.t_max_s)
    ks = range(round(lo / slot), round(hi / slot) + 1)
    return np.unique([align_period_s(k * slot, slot, s.t_min_s, s.t_max_s) for k in ks])


def align_periods_s(p: np.ndarray, slot_s: float, t_min_s: float, t_max_s: float) -> np.ndarray:
    """:func:`carrynet.net.sampling.align_period_s` element-wise, with the same arithmetic
    (so the same values): ``(B,)`` s -> ``(B,)`` s."""
    p = np.minimum(np.maximum(p, t_min_s), t_max_s)
    k = np.ceil(p / slot_s - 1e-9)
    k = np.where(k * slot_s > t_max_s + 1e-12, k - 1, k)
    return np.maximum(k, 1) * slot_s


def period_of(action: Any, opts: SamplingOptions) -> tuple[float, bool]:
    """The period (s) of one action and whether it was clipped. Continuous: a finite number
    (shape () or (1,)), clipped to ``[T_min, T_max]`` and rounded up to whole slots as the
    controller rounds (:func:`align_period_s`); discrete: an integer index into
    ``opts.periods_s``. Anything else raises ``ValueError``."""
    s = opts.cfg.sampling
    if opts.action_type == "discrete":
        a = np.asarray(action)
        n = opts.periods_s.shape[0]
        if a.shape != () or a.dtype.kind not in "iu" or not 0 <= int(a) < n:
            raise ValueError(f"action={action!r}: expected an integer in [0, {n - 1}]")
        return float(opts.periods_s[int(a)]), False
    a = np.asarray(action)
    a = a.astype(np.float64) if a.dtype.kind in "iuf" else np.array([np.nan, np.nan])
    if a.shape not in ((), (1,)) or not np.isfinite(a).all():
        raise ValueError(f"action={action!r}: expected one finite period in seconds, shape (1,)")
    p = float(a.reshape(()))
    period = align_period_s(p, opts.cfg.frame.slot_s, s.t_min_s, s.t_max_s)
    return period, not s.t_min_s <= p <= s.t_max_s


def vector_seeds(seed: int | list[int | None] | None, n: int) -> list[int | None]:
    """The reset seed of each of ``n`` environments: ``seed + i``, or ``seed[i]`` (ValueError
    unless ``n`` of them), or None for all."""
    if seed is None:
        return [None] * n
    if isinstance(seed, int):
        return [seed + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"seed: expected {n} seeds, got {len(seeds)}")
    return seeds
