"""Channel profiles as data: a list of phases, each active from its ``start_s`` on.

The paper's Table ``tab:channel-profile`` ships as the presets ``nominal`` and ``harsh``. A
user adds a profile with :func:`register_profile` or writes ``[[channel.phases]]`` tables in a
TOML file. The phase of a packet is the one active at its generation time (``docs/model.md``,
"Delay, loss and channel phases").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from carrynet.errors import ConfigError


@dataclass(frozen=True)
class Phase:
    """One channel phase: ``D_base = Exp(mean exp_mean_s) + U[jitter_lo_s, jitter_hi_s]``
    and an erasure probability ``min(1, p_loss + extra_loss)``."""

    start_s: float
    jitter_lo_s: float
    jitter_hi_s: float
    exp_mean_s: float
    extra_loss: float
    name: str = ""

    def __post_init__(self) -> None:
        for attr in ("start_s", "jitter_lo_s", "jitter_hi_s", "exp_mean_s", "extra_loss"):
            v = getattr(self, attr)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"channel.phases.{attr}: expected a finite number, got {v!r}")
            if v < 0:
                raise ConfigError(f"channel.phases.{attr}={v!r} is out of range: allowed [0, inf]")
        if self.jitter_hi_s < self.jitter_lo_s:
            raise ConfigError(
                f"channel.phases: jitter_hi_s={self.jitter_hi_s} is below "
                f"jitter_lo_s={self.jitter_lo_s}"
            )
        if self.extra_loss > 1:
            raise ConfigError(
                f"channel.phases.extra_loss={self.extra_loss} is out of range: allowed [0, 1]"
            )


PROFILES: dict[str, tuple[Phase, ...]] = {
    "nominal": (
        Phase(0.0, 0.00, 0.02, 0.015, 0.00, "good"),
        Phase(60.0, 0.04, 0.10, 0.040, 0.20, "congested"),
        Phase(120.0, 0.00, 0.02, 0.015, 0.02, "recovery"),
    ),
    "harsh": (
        Phase(0.0, 0.02, 0.06, 0.030, 0.05, "good"),
        Phase(60.0, 0.08, 0.20, 0.080, 0.35, "congested"),
        Phase(120.0, 0.02, 0.06, 0.030, 0.10, "recovery"),
    ),
}


def register_profile(name: str, phases: list[Phase] | tuple[Phase, ...]) -> None:
    """Make ``name`` usable as ``channel.profile`` (for example ``--profile name``)."""
    if not phases:
        raise ValueError("a profile needs at least one phase")
    PROFILES[name] = tuple(phases)


def profile_phases(name: str) -> tuple[Phase, ...]:
    return PROFILES[name]
