"""Leadership policies, §III-E and §V-G: who leads in each rotation epoch.

A policy maps ``(n_epochs, n_robots, config, rng)`` to the leader of each epoch of length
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

import numpy as np

from carrynet.config import LeadershipConfig
from carrynet.errors import ConfigError
from carrynet.params import Params
from carrynet.parts import lookup, registry

LeaderPolicy = Callable[[int, int, LeadershipConfig, np.random.Generator], np.ndarray]


def register_leadership(
    name: str, params: type[Params] | None = None
) -> Callable[[LeaderPolicy], LeaderPolicy]:
    """Decorator: make a policy function available as ``leadership.policy = name``, with its
    parameter dataclass ``params`` (none by default) as ``[leadership.params]``."""

    def deco(fn: LeaderPolicy) -> LeaderPolicy:
        registry("leadership").register(name, fn, params)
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
    """Leader of each epoch ``[e t_rot, (e+1) t_rot)`` covering the horizon: ``(n_epochs,)``."""
    policy = lookup("leadership", cfg.policy).impl
    n_epochs = max(1, math.ceil(horizon_s / cfg.t_rot_s - 1e-12))
    leaders = np.asarray(policy(n_epochs, n_robots, cfg, rng), dtype=np.int64)
    if leaders.shape != (n_epochs,) or leaders.min() < 0 or leaders.max() >= n_robots:
        raise ConfigError(f"leadership policy {cfg.policy!r} returned an invalid schedule")
    return leaders
