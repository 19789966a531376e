"""Leadership policies, §III-E and §V-G: who leads in each rotation epoch.

A policy maps ``(n_epochs, n_robots, config, rng)`` to the leader of each epoch of length
``t_rot_s`` (shape ``(n_epochs,)``, 0-based robot indices). Policies are registered by name in
:data:`LEADERSHIP_POLICIES`; the leader transmits in its own TDMA slot (slot ``leader + 1``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from carrynet.config import LeadershipConfig
from carrynet.errors import ConfigError

LeaderPolicy = Callable[[int, int, LeadershipConfig, np.random.Generator], np.ndarray]
LEADERSHIP_POLICIES: dict[str, LeaderPolicy] = {}


def register_leadership(name: str) -> Callable[[LeaderPolicy], LeaderPolicy]:
    """Decorator: make a policy available as ``leadership.policy = name``."""

    def deco(fn: LeaderPolicy) -> LeaderPolicy:
        LEADERSHIP_POLICIES[name] = fn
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
    try:
        policy = LEADERSHIP_POLICIES[cfg.policy]
    except KeyError:
        raise ConfigError(
            f"leadership.policy={cfg.policy!r} is not one of "
            f"{', '.join(sorted(LEADERSHIP_POLICIES))}"
        ) from None
    n_epochs = max(1, math.ceil(horizon_s / cfg.t_rot_s - 1e-12))
    leaders = np.asarray(policy(n_epochs, n_robots, cfg, rng), dtype=np.int64)
    if leaders.shape != (n_epochs,) or leaders.min() < 0 or leaders.max() >= n_robots:
        raise ConfigError(f"leadership policy {cfg.policy!r} returned an invalid schedule")
    return leaders
