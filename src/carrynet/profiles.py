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
from carrynet.names import check_name, name_problem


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
        if isinstance(self.name, str) and self.name and name_problem(self.name):
            raise ConfigError(f"channel.phases.name={self.name!r} {name_problem(self.name)}")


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


#: Profiles a plugin replaced (``register_profile(..., replace=True)``); results say so.
REPLACED: set[str] = set()


def register_profile(
    name: str, phases: list[Phase] | tuple[Phase, ...], *, replace: bool = False
) -> None:
    """Make ``name`` usable as ``channel.profile`` (for example ``--profile name``). A name
    already registered is refused unless ``replace`` (then every result records it)."""
    check_name(name, "channel profile")
    if not phases:
        raise ConfigError(f"channel profile {name!r} needs at least one phase")
    if not all(isinstance(p, Phase) for p in phases):
        raise ConfigError(f"channel profile {name!r}: every phase must be a Phase")
    if name in PROFILES and tuple(phases) != PROFILES[name]:
        if not replace:
            raise ConfigError(
                f"channel profile {name!r} is already registered; register yours under another "
                "name, or say register_profile(..., replace=True) to replace it"
            )
        REPLACED.add(name)
    PROFILES[name] = tuple(phases)


def profile_phases(name: str) -> tuple[Phase, ...]:
    return PROFILES[name]
