"""What ``carrynet optimize`` searches and for what: the parameters (``--param``), the
objectives (``--objective``) and the constraints (``--constraint``), read strictly from the
command line and checked against the scenario's configuration before any work.

- A parameter is any configuration field, a part's parameters included:
  ``sampling.params.kp=0.1:3.0`` (a range; float or int as the field is), ``leadership.t_rot_s
  =2:40:log`` (log scale), ``leadership.policy=random,round_robin,airtime_deficit``
  (categorical). Each value a trial can take is validated like ``--set``: the range's ends and
  every choice, in every combination with the other parameters' ends and choices (up to
  :data:`MAX_CHECKED` combinations), on the scenario with the command's overrides.
- An objective is a summary metric and a direction: ``J_combined:min``, ``jain:max``. A metric
  of the plant (:data:`PLANT_METRICS`) is refused in a communication-only optimisation.
- A constraint is ``metric<=value`` or ``metric>=value``: a trial that breaks it is not on the
  front (Optuna's constraint protocol: ``value <= 0`` is feasible).
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass
from typing import Any

from carrynet.errors import ConfigError
from carrynet.params import did_you_mean
from carrynet.scenarios import scenario_config
from carrynet.userinput import parse_value

#: The metrics of every run's summary (:func:`carrynet.metrics.comm_metrics` and the readings'
#: comm metrics), by name; what an objective or a constraint can name.
#: The Optuna samplers ``--sampler`` names (:mod:`carrynet.experiments.trials`).
SAMPLERS = ("tpe", "nsga2", "nsga3", "random")

COMM_METRICS = (
    "J_combined",
    "J_D",
    "J_rate",
    "C_comm",
    "C_loss",
    "C_delay",
    "loss_rate",
    "mean_delay_s",
    "p95_delay_s",
    "mean_ts_s",
    "mean_dhat_s",
    "jain",
    "gini",
    "cov",
    "leader_stints",
    "packets_attempted",
    "packets_delivered",
    "packets_erased",
    "packets_late",
    "packets_dropped",
    "J_combined_time_avg",
    "C_comm_time_avg",
    "C_delay_time_avg",
    "mean_delay_time_avg_s",
    "every_packet_late",
)
#: The metrics only a run with the plant has (:func:`carrynet.metrics.control_metrics`).
PLANT_METRICS = (
    "J_imb_mean",
    "J_imb_peak_mean",
    "J_imb_switch_area",
    "V_ss_mean",
    "V_ss_max",
    "V_peak_slope",
    "switch_lag_s",
    "V_ss_mean_received",
    "V_ss_max_received",
    "V_peak_slope_received",
)
DIRECTIONS = {"min": "minimize", "minimize": "minimize", "max": "maximize", "maximize": "maximize"}
#: At most this many combinations of the parameters' ends and choices are validated.
MAX_CHECKED = 4096


@dataclass(frozen=True)
class Param:
    """One searched field: ``kind`` ``"float"``, ``"int"`` or ``"categorical"``; a range
    ``[low, high]`` (``log`` scale or not) or ``choices``."""

    key: str
    kind: str
    low: float | int | None = None
    high: float | int | None = None
    log: bool = False
    choices: tuple[Any, ...] = ()

    @property
    def corners(self) -> tuple[Any, ...]:
        """The values validated: a range's two ends, or every choice."""
        return self.choices if self.kind == "categorical" else (self.low, self.high)

    def describe(self) -> str:
        """``"sampling.params.kp: float in [0.1, 3] (log)"``: one line of a plan."""
        if self.kind == "categorical":
            return f"{self.key}: one of {', '.join(map(str, self.choices))}"
        return f"{self.key}: {self.kind} in [{self.low:g}, {self.high:g}]" + (
            " (log)" if self.log else ""
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "key": self.key,
            "kind": self.kind,
            "low": self.low,
            "high": self.high,
            "log": self.log,
            "choices": list(self.choices),
        }


@dataclass(frozen=True)
class Objective:
    """A summary metric and its direction (``"minimize"`` or ``"maximize"``)."""

    metric: str
    direction: str

    @property
    def sign(self) -> float:
        """+1 to minimise, -1 to maximise: ``sign * value`` is minimised."""
        return 1.0 if self.direction == "minimize" else -1.0

    def label(self) -> str:
        return f"{self.metric} ({'min' if self.sign > 0 else 'max'})"


@dataclass(frozen=True)
class Constraint:
    """``metric <= bound`` (``op`` ``"<="``) or ``metric >= bound``."""

    metric: str
    op: str
    bound: float

    def violation(self, value: float) -> float:
        """Optuna's constraint value: ``<= 0`` when satisfied (nan: violated, 1)."""
        if not math.isfinite(value):
            return 1.0
        return value - self.bound if self.op == "<=" else self.bound - value

    def text(self) -> str:
        return f"{self.metric}{self.op}{self.bound:g}"


def _check_metric(name: str, what: str, comm_only: bool) -> None:
    if name in PLANT_METRICS:
        if comm_only:
            raise ConfigError(
                f"{what} {name}: a metric of the plant, not measured in a communication-only "
                "run (drop --comm-only)"
            )
        return
    if name not in COMM_METRICS:
        hint = did_you_mean(name, COMM_METRICS + PLANT_METRICS)
        raise ConfigError(
            f"{what} {name}: not a metric{hint}; metrics are {', '.join(COMM_METRICS)}, "
            f"and with the plant {', '.join(PLANT_METRICS)}"
        )


def parse_objectives(items: list[str] | None, comm_only: bool) -> tuple[Objective, ...]:
    """``["J_combined:min", "jain:max"]`` -> objectives; at least one, none twice."""
    if not items:
        raise ConfigError("optimize needs at least one --objective METRIC:min|max")
    out: list[Objective] = []
    for item in items:
        name, _, d = item.strip().rpartition(":")
        if not name or d not in DIRECTIONS:
            raise ConfigError(f"--objective expects METRIC:min or METRIC:max, got {item!r}")
        _check_metric(name, "--objective", comm_only)
        if any(o.metric == name for o in out):
            raise ConfigError(f"--objective {name} given twice; give it once")
        out.append(Objective(name, DIRECTIONS[d]))
    return tuple(out)


_CONSTRAINT = re.compile(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=)\s*(\S+)\s*")


def parse_constraints(items: list[str] | None, comm_only: bool) -> tuple[Constraint, ...]:
    """``["loss_rate<=0.2", "jain>=0.99"]`` -> constraints (the bound a finite number)."""
    out = []
    for item in items or []:
        m = _CONSTRAINT.fullmatch(item)
        if not m:
            raise ConfigError(f"--constraint expects METRIC<=VALUE or METRIC>=VALUE, got {item!r}")
        name, op, raw = m.groups()
        _check_metric(name, "--constraint", comm_only)
        bound = parse_value(raw, f"--constraint {name}")
        if (
            isinstance(bound, bool)
            or not isinstance(bound, (int, float))
            or not math.isfinite(bound)
        ):
            raise ConfigError(f"--constraint {item}: the bound must be a finite number")
        out.append(Constraint(name, op, float(bound)))
    return tuple(out)


def _resolved(cfg_dict: dict[str, Any], key: str) -> Any:
    """The value at dotted ``key`` in a configuration dict (``sampling.params.kp``)."""
    node: Any = cfg_dict
    for part in key.split("."):
        node = node[part]
    return node


def _number(raw: str, what: str) -> float | int:
    v = parse_value(raw, what)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{what}: {raw!r} is not a finite number")
    return v


def _parse_one(item: str) -> tuple[str, list[str], bool, bool]:
    """``key=lo:hi[:log]`` or ``key=a,b,...`` -> (key, parts, is_range, log)."""
    if "=" not in item:
        raise ConfigError(f"--param expects key=LOW:HIGH[:log] or key=A,B,..., got {item!r}")
    key, raw = (s.strip() for s in item.split("=", 1))
    if not key or not raw:
        raise ConfigError(f"--param expects key=LOW:HIGH[:log] or key=A,B,..., got {item!r}")
    if ":" in raw and not raw.startswith(('"', "'")):
        parts = raw.split(":")
        log = len(parts) == 3 and parts[2].strip() == "log"
        if len(parts) not in (2, 3) or (len(parts) == 3 and not log):
            raise ConfigError(f"--param {key}={raw}: a range is LOW:HIGH or LOW:HIGH:log")
        return key, parts[:2], True, log
    parts = raw.split(",")
    if len(parts) < 2:
        raise ConfigError(
            f"--param {key}={raw}: give a range LOW:HIGH or at least two choices A,B "
            f"(a fixed value is --set {key}={raw})"
        )
    if any(not p.strip() for p in parts):
        raise ConfigError(f"--param {key}={raw}: an empty choice between two commas")
    return key, parts, False, False


def parse_params(
    items: list[str] | None,
    scenario: str,
    *,
    profile: str = "nominal",
    n_robots: int = 4,
    overrides: dict[str, Any] | None = None,
) -> tuple[Param, ...]:
    """The ``--param`` items as parameters, each checked on ``scenario`` with ``overrides``:
    an unknown field, a range that is empty (``LOW == HIGH``) or inverted, a log range that
    is not positive, a range over a field that is not a number, a choice that the field does
    not allow, and a combination of values that the configuration refuses are each a one-line
    :class:`ConfigError`. The kind (float or int) is the field's, as the configuration
    resolves it."""
    if not items:
        raise ConfigError("optimize needs at least one --param key=LOW:HIGH or key=A,B,...")
    base = scenario_config(scenario, n_robots=n_robots, profile=profile, overrides=overrides)
    out: list[Param] = []
    for item in items:
        key, parts, is_range, log = _parse_one(item)
        if any(p.key == key for p in out):
            raise ConfigError(f"--param {key} given twice; give it once")
        if key in (overrides or {}):
            raise ConfigError(f"--param {key} is also given by --set; give it once")
        what = f"--param {key}"
        if not is_range:
            choices = tuple(parse_value(v, what) for v in parts)
            if len({repr(c) for c in choices}) != len(choices):
                raise ConfigError(f"{what}: a choice given twice")
            for c in choices:
                if not (c is None or isinstance(c, (bool, int, float, str))):
                    raise ConfigError(f"{what}: choice {c!r} is not a number or a name")
                _check_value(base, key, c, what)
            out.append(Param(key, "categorical", choices=choices))
            continue
        lo, hi = (_number(v, what) for v in parts)
        resolved = _check_value(base, key, lo, what)
        if isinstance(resolved, bool) or not isinstance(resolved, (int, float)):
            raise ConfigError(f"{what}: {key} is not a number; give its choices A,B,...")
        _check_value(base, key, hi, what)
        if not lo < hi:
            raise ConfigError(
                f"{what}={lo}:{hi}: the range is {'empty' if lo == hi else 'inverted'}; "
                "give LOW < HIGH"
            )
        if log and lo <= 0:
            raise ConfigError(f"{what}={lo}:{hi}:log: a log range needs LOW > 0")
        kind = "int" if isinstance(resolved, int) else "float"
        if kind == "int" and (lo != int(lo) or hi != int(hi)):
            raise ConfigError(f"{what}: {key} is an integer; give integer ends")
        cast = int if kind == "int" else float
        out.append(Param(key, kind, cast(lo), cast(hi), log))
    check_combinations(out, scenario, profile=profile, n_robots=n_robots, overrides=overrides)
    return tuple(out)


def _check_value(base: Any, key: str, value: Any, what: str) -> Any:
    try:
        cfg = base.with_overrides({key: value})
    except ConfigError as exc:
        raise ConfigError(f"{what}={value}: {exc}") from None
    try:
        return _resolved(cfg.to_dict(), key)
    except (KeyError, TypeError):
        raise ConfigError(f"{what}: {key} is not a field of the configuration") from None


def check_combinations(
    params: list[Param] | tuple[Param, ...],
    scenario: str,
    *,
    profile: str,
    n_robots: int,
    overrides: dict[str, Any] | None,
) -> None:
    """Every combination of the parameters' corners (:attr:`Param.corners`) resolves, up to
    :data:`MAX_CHECKED` of them; the first that does not is a ConfigError naming it."""
    combos = itertools.islice(itertools.product(*(p.corners for p in params)), MAX_CHECKED)
    for combo in combos:
        design = dict(zip((p.key for p in params), combo, strict=True))
        try:
            scenario_config(
                scenario,
                n_robots=n_robots,
                profile=profile,
                overrides={**(overrides or {}), **design},
            )
        except ConfigError as exc:
            shown = ", ".join(f"{k}={v}" for k, v in design.items())
            raise ConfigError(f"--param: the design {shown} is refused: {exc}") from None
