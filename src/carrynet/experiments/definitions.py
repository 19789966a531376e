"""The paper's experiment set as data (docs/experiments.md, the paper's §V).

An :class:`Experiment` is a named tuple of :class:`Cell` s. A cell is one configuration
(scenario, profile, team size and overrides) that is run for seeds ``0..R-1``; every cell of an
experiment uses the same seeds (common random numbers), so the difference of a cell against
the experiment's reference cell is paired by seed.

Experiments:

- ``main``: S0, S1, S2, Baseline x profiles nominal, harsh (N=4); reference S0 of the same
  profile.
- ``scalability``: S2 and S2-RR at N = 4, 8, 12 (nominal); reference N=4 of the same scenario.
- ``sens_p_loss``, ``sens_t_rot``, ``sens_d_max``, ``sens_kp``: S2 (nominal, N=4) with one
  parameter varied; reference the default value.

The same configuration can appear in several experiments (S2 nominal N=4 is in all but one);
it has the same run key (:func:`carrynet.store.layout.run_key`) and runs once.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.names import check_name
from carrynet.scenarios import scenario_config

#: Seeds per cell when a study is not told (``--seeds``).
DEFAULT_SEEDS = 10


@dataclass(frozen=True)
class Cell:
    """One configuration of an experiment (run for every seed).

    ``param``/``param_value`` name the varied setting (``None``/nan for ``main``);
    ``overrides`` are dotted settings applied on top of the scenario; ``ref_cell`` is the name
    of the cell this one is compared with (paired by seed).
    """

    name: str
    scenario: str
    profile: str = "nominal"
    n_robots: int = 4
    param: str | None = None
    param_value: float = math.nan
    overrides: tuple[tuple[str, Any], ...] = ()
    ref_cell: str | None = None

    def config(self, seed: int, extra: dict[str, Any] | None = None) -> RunConfig:
        """The fully resolved configuration of this cell for ``seed``; ``extra`` overrides
        (e.g. a shortened mission) apply last."""
        cfg = scenario_config(
            self.scenario,
            n_robots=self.n_robots,
            profile=self.profile,
            seed=seed,
            overrides=dict(self.overrides),
        )
        return cfg.with_overrides(extra)


@dataclass(frozen=True)
class Experiment:
    """A named set of cells sharing seeds; ``cells[i].ref_cell`` names the comparison."""

    name: str
    description: str
    cells: tuple[Cell, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        check_name(self.name, "experiment")

    def cell(self, name: str) -> Cell:
        for c in self.cells:
            if c.name == name:
                return c
        raise KeyError(name)


def _main() -> Experiment:
    cells = []
    for profile in ("nominal", "harsh"):
        for sc in ("S0", "S1", "S2", "Baseline"):
            cells.append(Cell(f"{sc}/{profile}", sc, profile, 4, ref_cell=f"S0/{profile}"))
    return Experiment(
        "main", "S0, S1, S2, Baseline x nominal, harsh (N=4), Tables/Figs of §V", tuple(cells)
    )


def _scalability() -> Experiment:
    cells = [
        Cell(
            f"{sc}/N={n}",
            sc,
            "nominal",
            n,
            param="n_robots",
            param_value=float(n),
            ref_cell=f"{sc}/N=4",
        )
        for sc in ("S2", "S2-RR")
        for n in (4, 8, 12)
    ]
    return Experiment(
        "scalability", "S2 and S2-RR at N = 4, 8, 12 (nominal), §V scalability", tuple(cells)
    )


# (experiment name, dotted key, values, default value), the paper's §V sensitivity study
SENSITIVITY: tuple[tuple[str, str, tuple[float, ...], float], ...] = (
    ("sens_p_loss", "channel.p_loss", (0.02, 0.05, 0.10, 0.20), 0.05),
    ("sens_t_rot", "leadership.t_rot_s", (5.0, 10.0, 20.0, 40.0), 10.0),
    ("sens_d_max", "channel.d_max_s", (0.08, 0.15, 0.25, 0.40), 0.15),
    ("sens_kp", "sampling.params.kp", (0.6, 1.2, 1.8, 2.4), 1.2),
)


def sensitivity_experiment(
    name: str, key: str, values: tuple[float, ...], default: float, scenario: str = "S2"
) -> Experiment:
    """One-parameter sweep of ``scenario`` (nominal, N=4); reference = the default value."""
    if default not in values:
        raise ConfigError(f"{name}: default {default} is not among the values {values}")
    cells = tuple(
        Cell(
            f"{key}={v:g}",
            scenario,
            "nominal",
            4,
            param=key,
            param_value=float(v),
            overrides=((key, float(v)),),
            ref_cell=f"{key}={default:g}",
        )
        for v in values
    )
    return Experiment(name, f"sensitivity of {scenario} to {key} over {list(values)}", cells)


def paper_experiments() -> dict[str, Experiment]:
    """All experiments of the paper by name, in a stable order."""
    exps = [_main(), _scalability()]
    exps += [sensitivity_experiment(*s) for s in SENSITIVITY]
    return {e.name: e for e in exps}


EXPERIMENT_NAMES: tuple[str, ...] = tuple(paper_experiments())


def select_experiments(only: list[str] | None) -> list[Experiment]:
    """The experiments named in ``only`` (all when empty); an unknown name is a ConfigError.
    ``sensitivity`` selects the four sensitivity sweeps."""
    exps = paper_experiments()
    if not only:
        return list(exps.values())
    names: list[str] = []
    for n in only:
        if n == "sensitivity":
            names += [s[0] for s in SENSITIVITY]
        elif n in exps:
            names.append(n)
        else:
            raise ConfigError(
                f"unknown experiment {n!r}; choose from "
                f"{', '.join(EXPERIMENT_NAMES)} or sensitivity"
            )
    return [exps[n] for n in dict.fromkeys(names)]


def _fmt_value(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _value_key(v: Any) -> tuple[str, Any]:
    """What makes two grid values the same configuration: numbers by value (``1`` is
    ``1.0``), anything else by type and value."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return ("number", float(v))
    return (type(v).__name__, repr(v))


def _check_axis(key: str, values: list[Any]) -> None:
    """One axis of a grid: at least one value, no value twice (a cell given twice would count
    its seeds twice), no two values whose cell names would be the same."""
    if not values:
        raise ConfigError(f"--grid {key}: no values")
    seen: dict[tuple[str, Any], Any] = {}
    names: dict[str, Any] = {}
    for v in values:
        k = _value_key(v)
        if k in seen:
            both = f" ({seen[k]!r} and {v!r})" if repr(seen[k]) != repr(v) else ""
            raise ConfigError(
                f"--grid {key}: value {_fmt_value(v)} given twice{both}; "
                "each value must appear once"
            )
        seen[k] = v
        label = _fmt_value(v)
        if label in names:
            raise ConfigError(
                f"--grid {key}: values {names[label]!r} and {v!r} both name the cell "
                f"{key}={label}; use values that differ in 6 significant digits"
            )
        names[label] = v


def grid_experiment(
    scenario: str,
    grid: dict[str, list[Any]],
    *,
    profile: str = "nominal",
    n_robots: int = 4,
    name: str = "sweep",
    base_overrides: dict[str, Any] | None = None,
) -> Experiment:
    """Full cartesian grid over ``grid`` (dotted key -> values) of ``scenario``.

    Cell names are ``key=value,key=value`` in grid order; the reference cell is the first
    (the first value of every axis). ``param`` is the keys joined by ``,``; ``param_value`` is
    the value when there is one numeric axis, else nan. ``base_overrides`` apply to every
    cell before the grid values.
    """
    if not grid:
        raise ConfigError("sweep needs at least one --grid key=v1,v2,...")
    keys = list(grid)
    for k in keys:
        _check_axis(k, grid[k])
        if k in (base_overrides or {}):  # the grid's values would silently replace it
            raise ConfigError(f"{k} is given by --set and by --grid; give it once")
    combos = list(itertools.product(*(grid[k] for k in keys)))
    base = tuple((base_overrides or {}).items())
    cells = []
    ref = None
    for combo in combos:
        cname = ",".join(f"{k}={_fmt_value(v)}" for k, v in zip(keys, combo, strict=True))
        ref = ref or cname
        pv = math.nan
        if len(keys) == 1 and isinstance(combo[0], (int, float)) and not isinstance(combo[0], bool):
            pv = float(combo[0])
        cells.append(
            Cell(
                cname,
                scenario,
                profile,
                n_robots,
                param=",".join(keys),
                param_value=pv,
                overrides=base + tuple(zip(keys, combo, strict=True)),
                ref_cell=ref,
            )
        )
    return Experiment(name, f"grid sweep of {scenario} over {', '.join(keys)}", tuple(cells))
