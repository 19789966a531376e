"""Plant-aware, event-triggered sampling (``sampling.policy = "event_triggered"``,
``docs/model.md`` §2, "Event-triggered sampling").

The leader sends when something happens rather than at a period set by the delay:

1. **command change**: at the first tick at or after each change of the mission command
   ``u_d(t)`` (with the default tick of one TDMA slot, 4 ms, exactly at the change);
2. **plant-side rules**, read from the co-simulation's :class:`~carrynet.cosim.PlantView`:
   some follower's command is older than ``age_threshold_s``, or some robot's formation error
   ``|x_i - x_i^des|`` exceeds ``error_threshold_m`` (either rule off at 0); a rule fires at
   most once every ``min_gap_s`` after the last packet;
3. **minimum rate**: the leader never stays silent longer than ``max_period_s`` (the period
   the loop schedules the next packet by, so that a silence ends with a periodic packet).

It ignores ``D_hat``. The view is the plant at the start of the 10 ms window that holds the
tick (command ages advanced to the tick); the leader is assumed to know it without delay or
loss (an idealised feedback, [A16]). The policy runs in the plain loop (it reads the plant and
triggers packets), so always with the plant; its ``T_s(t)`` series is the realised interval
between packets (docs/model.md §2).

The plain closed loop runs :func:`send_rule` (Python); the compiled one
(:mod:`carrynet.closedloop`) runs ``compiled_closed``, the same arithmetic as ``@njit``
functions reading the plant from the view array of :mod:`carrynet.net.view` (the tests check
that both loops give the same packets).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.net.lazyjit import njit
from carrynet.net.sampling import SamplingBase, register_sampling
from carrynet.net.view import command_ages_nb, formation_errors_nb
from carrynet.params import Params, param


@dataclass(frozen=True)
class EventParams(Params):
    """The triggers of event-triggered sampling (times in s, distances in m; 0 turns a
    plant-side rule off)."""

    tick_s: float = param(0.004, 0.0, None, lo_open=True, doc="interval of the trigger checks")
    max_period_s: float = param(
        0.12, 0.0, None, lo_open=True, doc="longest silence: the minimum rate is 1/max_period_s"
    )
    min_gap_s: float = param(
        0.024, 0.0, None, lo_open=True, doc="shortest interval after a packet a plant rule allows"
    )
    on_command_change: bool = param(True, doc="send at every change of the mission command")
    age_threshold_s: float = param(
        0.2, 0.0, None, doc="send when a follower's command is older than this (0: off)"
    )
    error_threshold_m: float = param(
        0.001, 0.0, None, doc="send when a robot's formation error exceeds this (0: off)"
    )


class EventConsts(NamedTuple):
    """The parameters as numbers, with the mission's segment length (s) and count."""

    tick_s: float
    max_period_s: float
    min_gap_s: float
    on_command_change: bool
    age_threshold_s: float
    error_threshold_m: float
    segment_s: float
    n_segments: int


def command_segment(t_s: float, segment_s: float, n_segments: int) -> int:
    """The mission segment whose command a packet generated at ``t_s`` carries: the same
    arithmetic as the co-simulation's commands (``floor(t / segment_s)``, clipped)."""
    return min(max(int(math.floor(t_s / segment_s)), 0), n_segments - 1)


def _max_plus(x: np.ndarray, add: float) -> float:
    """``max(x + add)`` over ``x (N,)`` (nan if any entry is nan, as ``np.max``)."""
    out = -math.inf
    for i in range(x.shape[0]):
        v = x[i] + add
        if v != v:
            return v
        if v > out:
            out = v
    return out


def rule_fires(t_s: float, view_time_s: float, ages_s: np.ndarray, errors_m: np.ndarray,
               c: EventConsts) -> bool:  # fmt: skip
    """True when a follower's command age at ``t_s`` (the view's ``ages_s (N,)``, advanced by
    the time since the view at ``view_time_s``) exceeds ``age_threshold_s``, or a robot's
    formation error (``errors_m (N,)``) exceeds ``error_threshold_m`` (a threshold of 0: that
    rule is off)."""
    if c.age_threshold_s > 0 and _max_plus(ages_s, t_s - view_time_s) > c.age_threshold_s:
        return True
    return c.error_threshold_m > 0 and _max_plus(errors_m, 0.0) > c.error_threshold_m


def send_rule(t_s: float, last_sent_s: float, c: EventConsts, view_time_s: float,
              ages_s: np.ndarray, errors_m: np.ndarray, has_view: bool) -> bool:  # fmt: skip
    """The policy's answer after the tick at ``t_s``: send at the first tick, at a command
    change, and when a plant rule fires at least ``min_gap_s`` after the last packet."""
    if not math.isfinite(last_sent_s):  # nothing sent yet
        return True
    if c.on_command_change and command_segment(t_s, c.segment_s, c.n_segments) != command_segment(
        last_sent_s, c.segment_s, c.n_segments
    ):
        return True
    if t_s - last_sent_s < c.min_gap_s - 1e-12:
        return False
    return has_view and rule_fires(t_s, view_time_s, ages_s, errors_m, c)


def plant_rule_fires(t_s: float, plant: Any, c: EventConsts) -> bool:
    """:func:`rule_fires` on a :class:`~carrynet.cosim.PlantView` (False without one)."""
    if plant is None:
        return False
    ages = np.asarray(plant.command_age_s, dtype=np.float64).ravel()
    errors = np.asarray(plant.formation_error_m, dtype=np.float64).ravel()
    return rule_fires(t_s, float(plant.time_s), ages, errors, c)


_max_plus_nb = njit(cache=True)(_max_plus)
command_segment_nb = njit(cache=True)(command_segment)


@njit(cache=True)
def _rule_fires_nb(t_s, view_time_s, ages_s, errors_m, c):
    if c.age_threshold_s > 0 and _max_plus_nb(ages_s, t_s - view_time_s) > c.age_threshold_s:
        return True
    return c.error_threshold_m > 0 and _max_plus_nb(errors_m, 0.0) > c.error_threshold_m


@njit(cache=True)
def event_tick_nb(t_s, dhat_s, state, c, view):
    """The compiled tick: the period in force, ``state[0]``."""
    return state[0]


@njit(cache=True)
def event_send_now_nb(t_s, last_sent_s, state, c, view):
    """:func:`send_rule` compiled, on the view array (:mod:`carrynet.net.view`)."""
    if not np.isfinite(last_sent_s):
        return True
    if c.on_command_change and command_segment_nb(
        t_s, c.segment_s, c.n_segments
    ) != command_segment_nb(last_sent_s, c.segment_s, c.n_segments):
        return True
    if t_s - last_sent_s < c.min_gap_s - 1e-12:
        return False
    return _rule_fires_nb(t_s, view[0], command_ages_nb(view), formation_errors_nb(view), c)


class EventTriggered(SamplingBase):
    """Send at command changes and when a plant-side rule fires, at least every
    ``max_period_s``."""

    Params = EventParams
    reads_plant = True
    triggers = True
    #: ``(tick, send_now)`` on the view array, for the compiled closed loop
    compiled_closed = (event_tick_nb, event_send_now_nb)

    def tick_s(self, params: EventParams, cfg: RunConfig) -> float:
        return params.tick_s

    def initial_period_s(self, params: EventParams, cfg: RunConfig) -> float:
        return params.max_period_s

    def min_period_s(self, params: EventParams, cfg: RunConfig) -> float:
        # an interval below min_gap_s ends only at a command change, one per segment of at
        # least min_gap_s (checked in constants): at most twice the packets of min_gap_s
        return params.min_gap_s / 2

    def constants(self, params: EventParams, cfg: RunConfig) -> EventConsts:
        if params.min_gap_s > params.max_period_s:
            raise ConfigError(
                f"sampling.params.min_gap_s={params.min_gap_s} must not exceed "
                f"sampling.params.max_period_s={params.max_period_s}"
            )
        if cfg.mission.segment_s < params.min_gap_s:
            raise ConfigError(
                f"sampling.params.min_gap_s={params.min_gap_s} must not exceed "
                f"mission.segment_s={cfg.mission.segment_s}"
            )
        return EventConsts(
            tick_s=params.tick_s,
            max_period_s=params.max_period_s,
            min_gap_s=params.min_gap_s,
            on_command_change=params.on_command_change,
            age_threshold_s=params.age_threshold_s,
            error_threshold_m=params.error_threshold_m,
            segment_s=cfg.mission.segment_s,
            n_segments=cfg.mission.n_segments,
        )

    def initial_state(self, params: EventParams, cfg: RunConfig) -> np.ndarray:
        return np.array([params.max_period_s])

    def tick(self, t_s, dhat_s, state, consts, plant=None) -> float:
        """The period in force is always ``max_period_s`` (``state[0]``)."""
        return float(state[0])

    def send_now(self, t_s, last_sent_s, state, consts, plant=None) -> bool:
        if plant is None:
            empty = np.zeros(0)
            return send_rule(t_s, last_sent_s, consts, 0.0, empty, empty, False)
        ages = np.asarray(plant.command_age_s, dtype=np.float64).ravel()
        errors = np.asarray(plant.formation_error_m, dtype=np.float64).ravel()
        return send_rule(t_s, last_sent_s, consts, float(plant.time_s), ages, errors, True)


register_sampling("event_triggered", EventTriggered())
