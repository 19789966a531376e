"""Named scenarios (the paper's Table ``tab:scenarios``), versioned.

A scenario is a set of overrides on the defaults. A named scenario never changes silently:
changed behaviour gets a new version (``S2@v2``) with a note, and the bare name points at the
newest version.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from carrynet.config import RunConfig, from_dict, merge_dicts
from carrynet.errors import ConfigError
from carrynet.userinput import load_toml


@dataclass(frozen=True)
class Scenario:
    name: str
    version: int
    description: str
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def key(self) -> str:
        return f"{self.name}@v{self.version}"


_ALL = [
    Scenario(
        "S0",
        1,
        "fixed T_s = 0.060 s, static leader (robot 0, the paper's robot 1), TDMA",
        {"mac.name": "tdma", "sampling.policy": "fixed", "leadership.policy": "static"},
    ),
    Scenario(
        "S1",
        1,
        "delay-aware FF+PI T_s, static leader, TDMA",
        {"mac.name": "tdma", "sampling.policy": "delay_aware", "leadership.policy": "static"},
    ),
    Scenario(
        "S2",
        1,
        "delay-aware FF+PI T_s, random leader every 10 s in its own slot, TDMA",
        {"mac.name": "tdma", "sampling.policy": "delay_aware", "leadership.policy": "random"},
    ),
    Scenario(
        "Baseline",
        1,
        "fixed T_s = 0.060 s, static leader, CSMA with exponential backoff",
        {"mac.name": "csma", "sampling.policy": "fixed", "leadership.policy": "static"},
    ),
    Scenario(
        "S2-RR",
        1,
        "S2 with deterministic round-robin rotation (the paper's proposed fix)",
        {"mac.name": "tdma", "sampling.policy": "delay_aware", "leadership.policy": "round_robin"},
    ),
    Scenario(
        "corridor",
        1,
        "S1 over ns-3 carrying the payload past three interfering nodes along the route's "
        "second leg (constant load; docs/ns3.md)",
        {
            "mac.name": "tdma",
            "sampling.policy": "delay_aware",
            "leadership.policy": "static",
            "network.simulator": "ns3",
            "channel.profile": "corridor-ns3",
            # low-power radios: the interference range (~3 m) is smaller than the 5 m loop
            "network.ns3.tx_power_dbm": -20.0,
            "network.ns3.interferer_tx_power_dbm": -20.0,
            "network.ns3.interferer_positions_m": [[6.5, 1.0], [6.5, 2.5], [6.5, 4.0]],
        },
    ),
]
SCENARIOS: dict[str, Scenario] = {}
for _s in _ALL:
    SCENARIOS[_s.key] = _s
    if _s.name not in SCENARIOS or SCENARIOS[_s.name].version < _s.version:
        SCENARIOS[_s.name] = _s
PAPER_SCENARIOS = ("S0", "S1", "S2", "Baseline")


def get_scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        names = sorted({s.name for s in SCENARIOS.values()})
        raise ConfigError(f"unknown scenario {name!r}; choose one of {', '.join(names)}") from None


def scenario_config(
    name: str,
    *,
    n_robots: int | None = None,
    profile: str | None = None,
    seed: int | None = None,
    overrides: dict[str, Any] | None = None,
    config_file: str | Path | None = None,
) -> RunConfig:
    """Resolve a scenario: defaults <- config file <- scenario <- explicit arguments <-
    overrides (later wins)."""
    sc = get_scenario(name)
    base = RunConfig().to_dict()
    if config_file is not None:
        data = load_toml(config_file)
        _check_file_scenario(data, sc, config_file)
        base = merge_dicts(base, data)
    cfg = from_dict(base).with_overrides(dict(sc.settings, scenario=sc.name))
    return apply_run_options(cfg, n_robots=n_robots, profile=profile, seed=seed,
                             overrides=overrides)  # fmt: skip


def _check_file_scenario(data: dict[str, Any], sc: Scenario, path: str | Path) -> None:
    """A config file must agree with the scenario being resolved, since the scenario's
    settings win: its ``scenario`` key must name it (as the file ``carrynet config show S2``
    writes does), and a setting the scenario fixes (``sampling.policy`` for S2) must have the
    scenario's value. Anything else is an error, never silently overridden."""
    if "scenario" in data:
        given = data["scenario"]
        if not (isinstance(given, str) and given in SCENARIOS and SCENARIOS[given] is sc):
            raise ConfigError(
                f"{path}: scenario = {given!r} conflicts with the scenario asked for, "
                f"{sc.name}; remove the key or make it {sc.name!r}"
            )
    for key, value in sc.settings.items():
        sec, name = key.split(".", 1)
        table = data.get(sec)
        if isinstance(table, dict) and name in table and table[name] != value:
            raise ConfigError(
                f"{path}: {key} = {table[name]!r} conflicts with scenario {sc.name}, which "
                f"sets {key} = {value!r}; remove it from the file, or override the scenario "
                f"with --set {key}=..."
            )


def apply_run_options(
    cfg: RunConfig,
    *,
    n_robots: int | None = None,
    profile: str | None = None,
    seed: int | None = None,
    overrides: dict[str, Any] | None = None,
) -> RunConfig:
    """``cfg`` with the team size, profile and seed given (those not None), then the dotted
    ``overrides``."""
    explicit: dict[str, Any] = {}
    if n_robots is not None:
        explicit["n_robots"] = n_robots
    if seed is not None:
        explicit["seed"] = seed
    if profile is not None:
        explicit["channel.profile"] = profile
    return cfg.with_overrides(explicit).with_overrides(overrides)
