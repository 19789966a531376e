"""Leadership policies, §III-E and §V-G: who leads, and when the role is handed over.

Two kinds of policy, told apart by what is registered (:func:`is_dynamic`):

- a **schedule** policy (a function, registered with :func:`register_leadership`) fixes the
  leader of every rotation epoch before the episode;
- a **dynamic** policy (an object with the :class:`DynamicLeadership` methods, registered with
  :func:`register_dynamic_leadership`) decides during the run, from the airtime each robot has
  spent so far ([A14], ``docs/model.md``): the network consults it at the first packet
  generation of every TDMA frame, so handovers fall on frame boundaries, and the run's
  ``leaders`` array then holds one entry per frame.

A schedule policy maps ``(n_epochs, n_robots, config, rng)`` to the leader of each epoch of length
``t_rot_s`` (shape ``(n_epochs,)``, 0-based robot indices); ``config`` is the
:class:`~carrynet.config.LeadershipConfig`, whose ``params`` are the policy's own parameters
(``[leadership.params]``, the dataclass given to :func:`register_leadership`). Policies are
registered by name with :func:`register_leadership`, built-ins included; the leader transmits in
its own TDMA slot (slot ``leader + 1``). The schedule is drawn before the episode from the
``leadership`` stream, so both event loops use the same one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np

from carrynet.config import LeadershipConfig, RunConfig
from carrynet.errors import ConfigError
from carrynet.net.compiled import NoConstants, python_form
from carrynet.net.lazyjit import njit
from carrynet.params import NoParams, Params, param
from carrynet.parts import Part, registry

LeaderPolicy = Callable[[int, int, LeadershipConfig, np.random.Generator], np.ndarray]


def register_leadership(
    name: str, params: type[Params] | None = None, *, replace: bool = False
) -> Callable[[LeaderPolicy], LeaderPolicy]:
    """Decorator: make a policy function available as ``leadership.policy = name``, with its
    parameter dataclass ``params`` (none by default) as ``[leadership.params]``; ``replace``:
    see :func:`carrynet.net.mac.register_mac`."""

    def deco(fn: LeaderPolicy) -> LeaderPolicy:
        registry("leadership").register(name, fn, params, replace=replace)
        return fn

    return deco


@register_leadership("static")
def static(
    n_epochs: int, n_robots: int, cfg: LeadershipConfig, rng: np.random.Generator
) -> np.ndarray:
    """Robot ``static_leader`` (robot 1 of the paper) leads throughout (S0, S1, Baseline)."""
    return np.full(n_epochs, cfg.static_leader, dtype=np.int64)


@register_leadership("random")
def random_leader(
    n_epochs: int, n_robots: int, cfg: LeadershipConfig, rng: np.random.Generator
) -> np.ndarray:
    """The paper's S2: every epoch a leader drawn uniformly from all N robots ([A9]); the
    first epoch is drawn too."""
    return rng.integers(0, n_robots, size=n_epochs, dtype=np.int64)


@register_leadership("round_robin")
def round_robin(
    n_epochs: int, n_robots: int, cfg: LeadershipConfig, rng: np.random.Generator
) -> np.ndarray:
    """The paper's proposed fix (§VI): ``static_leader``, then the next robot, cyclically."""
    return (cfg.static_leader + np.arange(n_epochs, dtype=np.int64)) % n_robots


def leader_schedule(
    cfg: LeadershipConfig, n_robots: int, horizon_s: float, rng: np.random.Generator
) -> np.ndarray:
    """Leader of each epoch ``[e t_rot, (e+1) t_rot)`` covering the horizon: ``(n_epochs,)``.
    A dynamic policy has no such schedule (a :class:`ConfigError` says so)."""
    part = cfg.part
    if is_dynamic(part):
        raise ConfigError(
            f"{part.label} decides during the run and has no schedule drawn in advance "
            "(MAC 'tdma_negotiated' and the gym environments need one)"
        )
    policy = part.impl
    n_epochs = max(1, math.ceil(horizon_s / cfg.t_rot_s - 1e-12))
    leaders = np.asarray(policy(n_epochs, n_robots, cfg, rng), dtype=np.int64)
    if leaders.shape != (n_epochs,) or leaders.min() < 0 or leaders.max() >= n_robots:
        raise ConfigError(f"leadership policy {cfg.policy!r} returned an invalid schedule")
    return leaders


# ---- dynamic policies ------------------------------------------------------------------------
@runtime_checkable
class DynamicLeadership(Protocol):
    """What the network asks of a dynamic leadership policy (times in s).

    At the first packet generation of each frame the network calls ``decide(t_s, leader,
    airtime_s, window_start_s, window_end_s, state, consts)`` with the frame's start ``t_s``,
    the current leader, each robot's airtime so far ``(N,)`` (one slot per transmitted packet
    generated inside the evaluation window, the charge of :func:`~carrynet.metrics.airtime_s`)
    and the window; the returned robot leads from that frame on. ``state`` is the policy's
    float64 array for the run (``initial_state``), ``consts`` the NamedTuple it built from its
    parameters (``constants``); ``compiled`` is the ``@njit`` form of ``decide`` for the
    compiled kernel (None: the run uses the plain loop).
    """

    Params: ClassVar[type[Params]]
    compiled: ClassVar[Callable[..., int] | None]

    def constants(self, params: Params, cfg: RunConfig) -> NamedTuple: ...

    def initial_state(self, params: Params, cfg: RunConfig) -> np.ndarray: ...

    def decide(self, t_s: float, leader: int, airtime_s: np.ndarray, window_start_s: float,
               window_end_s: float, state: np.ndarray, consts: NamedTuple) -> int: ...  # fmt: skip


class DynamicBase:
    """Defaults: no parameters or constants, a one-element state, Python ``decide`` taken from
    the compiled function."""

    Params: ClassVar[type[Params]] = NoParams
    compiled: ClassVar[Callable[..., int] | None] = None

    def constants(self, params: Params, cfg: RunConfig) -> NamedTuple:
        return NoConstants()

    def initial_state(self, params: Params, cfg: RunConfig) -> np.ndarray:
        return np.zeros(1)

    def decide(self, t_s, leader, airtime_s, window_start_s, window_end_s, state, consts) -> int:
        if self.compiled is None:
            raise NotImplementedError(f"{type(self).__name__} must implement decide")
        fn = python_form(type(self).compiled)
        return int(fn(t_s, leader, airtime_s, window_start_s, window_end_s, state, consts))


def register_dynamic_leadership(name: str, policy: Any, *, replace: bool = False) -> Part:
    """Make ``policy`` (an object with the :class:`DynamicLeadership` methods, usually derived
    from :class:`DynamicBase`) available as ``leadership.policy = name``; ``replace``: see
    :func:`carrynet.net.mac.register_mac`."""
    return registry("leadership").register(name, policy, replace=replace)


def is_dynamic(part: Part) -> bool:
    """True when the registered leadership ``part`` decides during the run."""
    return isinstance(part.impl, DynamicLeadership)


@njit(cache=True)
def keep_leader(t_s, leader, airtime_s, window_start_s, window_end_s, state, c):
    """The kernel's stand-in for a schedule policy: never called for a decision."""
    return leader


@dataclass(frozen=True)
class DeficitParams(Params):
    """``airtime_deficit``: the stint budget (0: twice the stints of a fixed rotation of
    ``leadership.t_rot_s`` over the evaluation window, 40 over 200 s at 10 s)."""

    max_stints: int = param(0, 0, 1_000_000, doc="most leadership stints; 0: 2 x window / t_rot")


class DeficitConsts(NamedTuple):
    """Robots ``N`` and passes ``m`` (each robot's share is reached in ``m`` steps, ``m N``
    stints in all)."""

    n_robots: int
    passes: int


def deficit_passes(params: DeficitParams, cfg: RunConfig) -> int:
    """``m = max(1, floor(budget / N))`` with the budget ``max_stints`` (default
    ``2 ceil(window / t_rot)``): one pass (``N`` stints) at least, even on a smaller budget."""
    t0, t1 = cfg.window_s
    budget = params.max_stints or 2 * max(1, math.ceil((t1 - t0) / cfg.leadership.t_rot_s - 1e-9))
    return max(1, budget // cfg.n_robots)


@njit(cache=True)
def deficit_decide(t_s, leader, airtime_s, window_start_s, window_end_s, state, c):
    """Deficit round robin by airtime ([A14]). ``state = [k]``: the current stint's index.

    The team's airtime over the window is projected from the mean rate so far,
    ``A = sum(a) (t1 - t0) / (t - t0)``; stint ``k`` (pass ``p = k // N``) ends once the leader's
    airtime reaches ``(p + 1) / m`` of its share ``A / N``, and the robot with the least airtime
    (the furthest below its share; ties: the first after the leader, cyclically) leads next,
    unless the leader still has the least. Stint ``m N - 1``, the last, runs to the end, so a
    run has at most ``m N`` stints. Outside the window and before any airtime nothing changes.
    """
    n = c.n_robots
    if t_s >= window_end_s:
        return leader
    elapsed_s = t_s - window_start_s
    total_s = 0.0
    for i in range(n):
        total_s += airtime_s[i]
    if elapsed_s <= 0.0 or total_s <= 0.0:
        return leader
    share_s = total_s * (window_end_s - window_start_s) / elapsed_s / n
    k = np.int64(state[0])
    last = c.passes * n - 1
    while k < last and airtime_s[leader] >= share_s * (k // n + 1) / c.passes:
        k += 1
        cand = (leader + 1) % n
        for d in range(2, n):
            i = (leader + d) % n
            if airtime_s[i] < airtime_s[cand]:
                cand = i
        if airtime_s[cand] < airtime_s[leader]:
            leader = cand
    state[0] = k
    return leader


class AirtimeDeficit(DynamicBase):
    """Hand the role over by airtime, not by the clock ([A14])."""

    Params = DeficitParams
    compiled = deficit_decide

    def constants(self, params: DeficitParams, cfg: RunConfig) -> DeficitConsts:
        return DeficitConsts(n_robots=cfg.n_robots, passes=deficit_passes(params, cfg))


register_dynamic_leadership("airtime_deficit", AirtimeDeficit())
