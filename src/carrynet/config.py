"""Typed, frozen configuration of one carrynet run, with the paper's defaults.

Every parameter of the model is a field of one of the section dataclasses below; the defaults
are the paper's Table ``tab:sim-params`` and ``tab:channel-profile`` (see ``docs/model.md``).
A :class:`RunConfig` round-trips through plain dictionaries and TOML, and dotted overrides
(``sampling.kp=1.8``) are parsed against each field's declared type.

Validation is strict: an unknown key, a wrong type or an out-of-range value raises
:class:`ConfigError` whose message names the field, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_type_hints

import tomli_w

from carrynet.errors import ConfigError
from carrynet.profiles import PROFILES, Phase, profile_phases


def _f(
    default: Any,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    choices: tuple[str, ...] | None = None,
    doc: str = "",
) -> Any:
    """A dataclass field with its allowed range (closed unless ``lo_open``) or choices."""
    return field(
        default=default,
        metadata={"lo": lo, "hi": hi, "lo_open": lo_open, "choices": choices, "doc": doc},
    )


class _Section:
    """Shared validation for the frozen section dataclasses."""

    def __post_init__(self) -> None:
        hints = get_type_hints(type(self))
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            name = f"{getattr(self, '_section', '')}{f.name}"
            _check_value(name, value, hints[f.name], f.metadata)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


_TYPE_CHECKS: dict[Any, tuple[Any, str]] = {
    float: (_is_number, "a finite number"),
    int: (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    bool: (lambda v: isinstance(v, bool), "true or false"),
    str: (lambda v: isinstance(v, str), "a string"),
}


def _check_value(name: str, value: Any, tp: Any, meta: Any) -> None:
    if tp in _TYPE_CHECKS:
        ok, what = _TYPE_CHECKS[tp]
        if not ok(value):
            raise ConfigError(f"{name}: expected {what}, got {value!r}")
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (value <= lo if meta.get("lo_open") else value < lo):
        raise ConfigError(
            f"{name}={value!r} is out of range: allowed "
            f"{'(' if meta.get('lo_open') else '['}{lo}, {hi if hi is not None else 'inf'}]"
        )
    if hi is not None and value > hi:
        raise ConfigError(
            f"{name}={value!r} is out of range: allowed "
            f"{'(' if meta.get('lo_open') else '['}{lo}, {hi}]"
        )
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        raise ConfigError(f"{name}={value!r} is not one of {', '.join(choices)}")


@dataclass(frozen=True)
class MissionConfig(_Section):
    """The leader's piecewise-constant motion command, §III-B and [A5]."""

    _section = "mission."
    n_segments: int = _f(20, 1, 100000)
    segment_s: float = _f(10.0, 0.0, None, lo_open=True)

    @property
    def horizon_s(self) -> float:
        """Mission length: ``n_segments * segment_s`` (200 s by default)."""
        return self.n_segments * self.segment_s


@dataclass(frozen=True)
class PlantConfig(_Section):
    """MuJoCo plant parameters, DESIGN §1.1 ([A1]-[A3], [A10])."""

    _section = "plant."
    kp_n_per_m: float = _f(2.0e4, 0.0, None, doc="spring stiffness K_p")
    kd_n_s_per_m: float = _f(1.0e3, 0.0, None, doc="spring damping K_d")
    kprop_n: float = _f(120.0, 0.0, None, doc="total propulsion gain K_prop at N=4")
    kpsi_n_m_per_rad: float = _f(50.0, 0.0, None, doc="yaw stiffness K_psi")
    robot_mass_kg: float = _f(5.0, 0.0, None, lo_open=True, doc="[A2]")
    box_density_kg_m3: float = _f(200.0, 0.0, None, lo_open=True)
    box_side_m: float = _f(1.0, 0.0, None, lo_open=True, doc="[A1] footprint side at N=4")
    box_height_m: float = _f(0.1, 0.0, None, lo_open=True)
    attach_offset_m: float = _f(0.4, 0.0, None, lo_open=True, doc="|r_i^b| per axis at N=4")
    robot_spacing_m: float = _f(
        0.8, 0.0, None, lo_open=True, doc="chord between neighbouring robots for N > 4"
    )
    drag_n_s_per_m_kg: float = _f(6.0, 0.0, None, doc="[A3] linear drag per kg of mass")
    timestep_s: float = _f(0.001, 0.0, 0.1, lo_open=True)
    max_formation_error_m: float = _f(
        0.25, 0.0, None, lo_open=True, doc="divergence guard on |x_i - x_i^des|"
    )


@dataclass(frozen=True)
class TdmaConfig(_Section):
    """TDMA frame, §III-C eq. ``frame_duration``."""

    _section = "tdma."
    slot_s: float = _f(0.004, 0.0, None, lo_open=True)
    guard_s: float = _f(0.001, 0.0, None)

    def frame_s(self, n_robots: int) -> float:
        """Frame duration ``T_f = N * slot + guard`` (17 ms at N=4)."""
        return n_robots * self.slot_s + self.guard_s


@dataclass(frozen=True)
class CsmaConfig(_Section):
    """CSMA with binary exponential backoff, §IV and [A7]."""

    _section = "csma."
    p_busy: float = _f(0.30, 0.0, 1.0)
    backoff_slot_s: float = _f(0.002, 0.0, None, lo_open=True)
    max_stages: int = _f(5, 0, 16)
    w0: int = _f(2, 1, 1024)
    p_coll: float = _f(0.03, 0.0, 1.0)


@dataclass(frozen=True)
class ChannelConfig(_Section):
    """Delay, deadline and loss, §III-C; phases are data ([A6] for the delay feedback)."""

    _section = "channel."
    profile: str = _f("nominal", doc="preset name, or 'custom' with explicit phases")
    phases: tuple[Phase, ...] = ()
    p_loss: float = _f(0.05, 0.0, 1.0)
    d_max_s: float = _f(0.15, 0.0, None, lo_open=True)
    queue_model: str = _f("paper", choices=("paper", "md1"))

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.phases:
            if self.profile not in PROFILES:
                raise ConfigError(
                    f"channel.profile={self.profile!r} is not one of "
                    f"{', '.join(sorted(PROFILES))} (or give channel.phases)"
                )
            object.__setattr__(self, "phases", profile_phases(self.profile))
        starts = [p.start_s for p in self.phases]
        if starts[0] != 0.0 or any(b <= a for a, b in zip(starts, starts[1:], strict=False)):
            raise ConfigError(f"channel.phases: start_s must begin at 0 and increase, got {starts}")


@dataclass(frozen=True)
class SamplingConfig(_Section):
    """Sampling policy: fixed period or the delay-aware FF+PI controller, §III-D and [A8]."""

    _section = "sampling."
    policy: str = _f("fixed", doc="registered name: fixed, delay_aware, ...")
    t_fixed_s: float = _f(0.060, 0.0, None, lo_open=True)
    t_min_s: float = _f(0.022, 0.0, None, lo_open=True)
    t_max_s: float = _f(0.12, 0.0, None, lo_open=True)
    k_frames: int = _f(6, 1, 10000)
    alpha_l: float = _f(0.7, 0.0, 1.0)
    target_s: float = _f(0.06, 0.0, None, lo_open=True, doc="L* = D*")
    b_floor_s: float = _f(0.012, 0.0, None)
    eps_s: float = _f(0.001, 0.0, None, lo_open=True)
    kp: float = _f(1.2, 0.0, None)
    ki: float = _f(0.18, 0.0, None)
    gamma: float = _f(0.25, 0.0, 1.0)
    deadband_s: float = _f(0.005, 0.0, None)
    beta_up: float = _f(0.30, 0.0, 1.0)
    beta_down: float = _f(0.85, 0.0, 1.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.t_min_s > self.t_max_s:
            raise ConfigError(
                f"sampling.t_min_s={self.t_min_s} must not exceed sampling.t_max_s={self.t_max_s}"
            )


@dataclass(frozen=True)
class LeadershipConfig(_Section):
    """Who leads: static, random (the paper's S2, [A9]) or round_robin, §III-E."""

    _section = "leadership."
    policy: str = _f("static", doc="registered name: static, random, round_robin, ...")
    t_rot_s: float = _f(10.0, 0.0, None, lo_open=True)
    static_leader: int = _f(0, 0, 10000, doc="0-based index of the static leader (robot 1)")


@dataclass(frozen=True)
class MetricsConfig(_Section):
    """Weights of the objective and the evaluation window, §III-F."""

    _section = "metrics."
    w_d: float = _f(1.2, 0.0, None)
    w_rate: float = _f(0.08, 0.0, None)
    alpha: float = _f(0.15, 0.0, None)
    beta: float = _f(0.15, 0.0, None)
    d_star_s: float = _f(0.06, 0.0, None, lo_open=True)
    window_start_s: float = _f(0.0, 0.0, None)
    window_end_s: float = _f(-1.0, -1.0, None, doc="-1 means the end of the mission")
    ss_fraction: float = _f(0.3, 0.0, 0.99, doc="transient discarded before V_ss")


@dataclass(frozen=True)
class SimConfig(_Section):
    """Co-simulation output settings."""

    _section = "sim."
    trace_dt_s: float = _f(0.01, 0.0, None, lo_open=True)


SECTIONS: dict[str, type] = {
    "mission": MissionConfig,
    "plant": PlantConfig,
    "tdma": TdmaConfig,
    "csma": CsmaConfig,
    "channel": ChannelConfig,
    "sampling": SamplingConfig,
    "leadership": LeadershipConfig,
    "metrics": MetricsConfig,
    "sim": SimConfig,
}
_TOP_LEVEL = ("scenario", "n_robots", "seed", "mac")


@dataclass(frozen=True)
class RunConfig:
    """The full configuration of one run: scenario label, team size, seed and every section."""

    scenario: str = "custom"
    n_robots: int = 4
    seed: int = 0
    mac: str = "tdma"
    mission: MissionConfig = field(default_factory=MissionConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    tdma: TdmaConfig = field(default_factory=TdmaConfig)
    csma: CsmaConfig = field(default_factory=CsmaConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    leadership: LeadershipConfig = field(default_factory=LeadershipConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    sim: SimConfig = field(default_factory=SimConfig)

    def __post_init__(self) -> None:
        _check_value("n_robots", self.n_robots, int, {"lo": 2, "hi": 256})
        _check_value("seed", self.seed, int, {"lo": 0, "hi": 2**63 - 1})
        _check_value("mac", self.mac, str, {"choices": ("tdma", "csma")})
        _check_value("scenario", self.scenario, str, {})
        if self.leadership.static_leader >= self.n_robots:
            raise ConfigError(
                f"leadership.static_leader={self.leadership.static_leader} must be "
                f"below n_robots={self.n_robots}"
            )

    # ---- derived values -------------------------------------------------------------------
    @property
    def frame_s(self) -> float:
        """TDMA frame ``T_f`` for this team size."""
        return self.tdma.frame_s(self.n_robots)

    @property
    def horizon_s(self) -> float:
        return self.mission.horizon_s

    @property
    def window_s(self) -> tuple[float, float]:
        """Evaluation window ``[start, end)`` in seconds."""
        end = self.metrics.window_end_s
        return self.metrics.window_start_s, (self.horizon_s if end < 0 else end)

    # ---- conversions ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (phases as a list of tables), the TOML layout."""
        out: dict[str, Any] = {k: getattr(self, k) for k in _TOP_LEVEL}
        for name in SECTIONS:
            sec = dataclasses.asdict(getattr(self, name))
            if name == "channel":
                sec["phases"] = [dataclasses.asdict(p) for p in getattr(self, name).phases]
            out[name] = sec
        return out

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    def replace(self, **changes: Any) -> RunConfig:
        return dataclasses.replace(self, **changes)

    def with_overrides(self, overrides: dict[str, Any] | None) -> RunConfig:
        """Apply dotted overrides ``{"sampling.kp": 1.8, "n_robots": 8}`` and revalidate."""
        if not overrides:
            return self
        data = self.to_dict()
        for key, value in overrides.items():
            _set_dotted(data, key, value)
            if key == "channel.profile":
                data["channel"]["phases"] = []
        return from_dict(data)

    def with_phases(self, phases: list[Phase] | tuple[Phase, ...]) -> RunConfig:
        ch = dataclasses.replace(self.channel, profile="custom", phases=tuple(phases))
        return dataclasses.replace(self, channel=ch)


def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    if len(parts) == 1:
        if key not in _TOP_LEVEL:
            raise ConfigError(
                f"unknown setting {key!r}; top-level settings are "
                f"{', '.join(_TOP_LEVEL)}, sections are {', '.join(SECTIONS)}"
            )
        data[key] = value
        return
    if len(parts) != 2 or parts[0] not in SECTIONS:
        raise ConfigError(f"unknown setting {key!r}; sections are {', '.join(SECTIONS)}")
    sec, name = parts
    names = {f.name for f in dataclasses.fields(SECTIONS[sec])}
    if name not in names:
        raise ConfigError(f"unknown setting {key!r}; {sec} has {', '.join(sorted(names))}")
    data[sec][name] = value


def _coerce(name: str, value: Any, tp: Any) -> Any:
    """TOML integers are accepted where floats are expected; nothing else is coerced."""
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _section_from_dict(sec_name: str, data: Any) -> Any:
    cls = SECTIONS[sec_name]
    if not isinstance(data, dict):
        raise ConfigError(f"{sec_name}: expected a table, got {data!r}")
    hints = get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(
            f"unknown setting {sec_name}.{unknown[0]}; {sec_name} has {', '.join(sorted(known))}"
        )
    kwargs = {}
    for k, v in data.items():
        if sec_name == "channel" and k == "phases":
            kwargs[k] = _phases_from_list(v)
        else:
            kwargs[k] = _coerce(f"{sec_name}.{k}", v, hints[k])
    return cls(**kwargs)


def _phases_from_list(items: Any) -> tuple[Phase, ...]:
    if not isinstance(items, (list, tuple)):
        raise ConfigError(f"channel.phases: expected a list of tables, got {items!r}")
    out = []
    for i, item in enumerate(items):
        if isinstance(item, Phase):
            out.append(item)
            continue
        if not isinstance(item, dict):
            raise ConfigError(f"channel.phases[{i}]: expected a table, got {item!r}")
        known = {f.name for f in dataclasses.fields(Phase)}
        unknown = sorted(set(item) - known)
        if unknown:
            raise ConfigError(
                f"unknown setting channel.phases[{i}].{unknown[0]}; a phase has "
                f"{', '.join(sorted(known))}"
            )
        try:
            out.append(
                Phase(
                    **{
                        k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                        for k, v in item.items()
                    }
                )
            )
        except TypeError as exc:
            raise ConfigError(f"channel.phases[{i}]: {exc}") from None
    return tuple(out)


def from_dict(data: dict[str, Any]) -> RunConfig:
    """Build and validate a :class:`RunConfig` from a nested dict (missing keys take defaults)."""
    if not isinstance(data, dict):
        raise ConfigError(f"configuration must be a table, got {data!r}")
    unknown = sorted(set(data) - set(_TOP_LEVEL) - set(SECTIONS))
    if unknown:
        raise ConfigError(
            f"unknown setting {unknown[0]!r}; top-level settings are "
            f"{', '.join(_TOP_LEVEL)}, sections are {', '.join(SECTIONS)}"
        )
    kwargs: dict[str, Any] = {k: data[k] for k in _TOP_LEVEL if k in data}
    for sec in SECTIONS:
        if sec in data:
            kwargs[sec] = _section_from_dict(sec, data[sec])
    return RunConfig(**kwargs)


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file into a dict; a syntax error becomes a :class:`ConfigError`."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {p}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from None


def merge_dicts(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge ``extra`` into a copy of ``base`` (tables merge, other values replace)."""
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge_dicts(out[k], v)
        else:
            out[k] = v
    if "channel" in extra and "profile" in extra["channel"] and "phases" not in extra["channel"]:
        out["channel"] = dict(out["channel"], phases=[])
    return out


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``key=value`` from the command line; the value is read as a TOML value
    (``1.8``, ``5``, ``true``, ``"harsh"``) and falls back to a bare string."""
    if "=" not in text:
        raise ConfigError(f"--set expects key=value, got {text!r}")
    key, raw = text.split("=", 1)
    key, raw = key.strip(), raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value
