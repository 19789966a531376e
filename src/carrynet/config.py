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
from dataclasses import dataclass, field
from typing import Any

import tomli_w

from carrynet import parts
from carrynet.errors import ConfigError
from carrynet.limits import check_sizes
from carrynet.ns3config import NS3_PROFILES, NetworkConfig, check_network
from carrynet.params import Params, check_value, coerce, did_you_mean
from carrynet.params import param as _f
from carrynet.profiles import PROFILES, Phase, profile_phases


class _Section(Params):
    """A configuration section: its ``_prefix`` is ``"<section>."``."""


class _PartSection(_Section, parts.PartHolder):
    """A section that names a registered part (field ``_name_field``) and holds its
    parameters (field ``_params_field``), resolved against the part's parameter class; the
    part itself is resolved once, when the section is built (:class:`carrynet.parts.PartHolder`).
    """

    def __post_init__(self) -> None:
        super().__post_init__()
        section, _, params_field = parts.CONFIG_KEYS[self._kind]
        part = self.resolve_part()
        value = getattr(self, params_field)
        if value is None:
            value = {}
        if isinstance(value, Params) and not isinstance(value, part.params):
            value = value.to_table()
        params = part.params.from_table(value, f"{section}.{params_field}.", part.label)
        object.__setattr__(self, params_field, params)


@dataclass(frozen=True)
class MissionConfig(_Section):
    """The leader's piecewise-constant motion command, §III-B and [A5]."""

    _prefix = "mission."
    n_segments: int = _f(20, 1, 100000)
    segment_s: float = _f(10.0, 0.0, None, lo_open=True)

    @property
    def horizon_s(self) -> float:
        """Mission length: ``n_segments * segment_s`` (200 s by default)."""
        return self.n_segments * self.segment_s


@dataclass(frozen=True)
class PlantConfig(_Section):
    """MuJoCo plant parameters, ``docs/model.md`` §6 ([A1]-[A3], [A10])."""

    _prefix = "plant."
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
    coupling: str = _f(
        "callback",
        choices=("callback", "actuators"),
        doc="how the robot-payload force law is applied: compiled passive callback (exact, "
        "fast) or MuJoCo site/refsite actuators (the original form)",
    )


@dataclass(frozen=True)
class FrameConfig(_Section):
    """The team's TDMA frame, §III-C eq. ``frame_duration``: the slot grid of the TDMA MAC, the
    controller's update interval (``k_frames`` frames) and the ``T_f`` of ``J_rate``."""

    _prefix = "frame."
    slot_s: float = _f(0.004, 0.0, None, lo_open=True)
    guard_s: float = _f(0.001, 0.0, None)

    def frame_s(self, n_robots: int) -> float:
        """Frame duration ``T_f = N * slot + guard`` (17 ms at N=4)."""
        return n_robots * self.slot_s + self.guard_s


@dataclass(frozen=True)
class MacConfig(_PartSection):
    """Medium access: a registered MAC (``tdma``, ``csma``, or a user's) and its parameters."""

    _prefix = "mac."
    _kind = "mac"
    name: str = _f("tdma", doc="registered MAC: tdma, csma, ...")
    params: Any = None


@dataclass(frozen=True)
class ChannelConfig(_PartSection):
    """Delay, deadline and loss, §III-C; phases are data ([A6] for the delay feedback)."""

    _prefix = "channel."
    _kind = "loss"
    profile: str = _f("nominal", doc="preset name, or 'custom' with explicit phases")
    #: None: the profile's phases; an empty tuple is refused (a channel needs a phase)
    phases: tuple[Phase, ...] | None = None
    p_loss: float = _f(0.05, 0.0, 1.0)
    d_max_s: float = _f(0.15, 0.0, None, lo_open=True)
    queue_model: str = _f(
        "paper", choices=("paper", "md1", "none"), doc="none: no D_q (a calibrated channel)"
    )
    loss_model: str = _f("bernoulli", doc="registered loss model: bernoulli, ...")
    loss_params: Any = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.phases is not None and len(self.phases) == 0:
            raise ConfigError(
                "channel.phases must hold at least one phase (leave it out to use the "
                f"phases of channel.profile={self.profile!r})"
            )
        if self.phases is None:
            if self.profile not in PROFILES:
                plain = sorted(set(PROFILES) - set(NS3_PROFILES))
                raise ConfigError(
                    f"channel.profile={self.profile!r} is not one of {', '.join(plain)} (or "
                    f"give channel.phases; with ns-3: {', '.join(sorted(NS3_PROFILES))})"
                )
            object.__setattr__(self, "phases", profile_phases(self.profile))
        starts = [p.start_s for p in self.phases]
        if starts[0] != 0.0 or any(b <= a for a, b in zip(starts, starts[1:], strict=False)):
            raise ConfigError(f"channel.phases: start_s must begin at 0 and increase, got {starts}")


@dataclass(frozen=True)
class SamplingConfig(_PartSection):
    """Sampling policy (``fixed``, ``delay_aware`` or a user's), §III-D and [A8], with the
    settings every policy shares; the policy's own gains are ``sampling.params``."""

    _prefix = "sampling."
    _kind = "sampling"
    policy: str = _f("fixed", doc="registered sampling policy: fixed, delay_aware, ...")
    t_fixed_s: float = _f(
        0.060, 0.0, None, lo_open=True, doc="T_fixed: the fixed period, every policy's first"
    )
    t_min_s: float = _f(0.022, 0.0, None, lo_open=True)
    t_max_s: float = _f(0.12, 0.0, None, lo_open=True)
    k_frames: int = _f(6, 1, 10000, doc="controller update every K frames")
    alpha_l: float = _f(0.7, 0.0, 1.0, doc="EWMA weight of the network's delay estimate D_hat")
    params: Any = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.t_min_s > self.t_max_s:
            raise ConfigError(
                f"sampling.t_min_s={self.t_min_s} must not exceed sampling.t_max_s={self.t_max_s}"
            )


#: ``leadership.handover``: what the sampling controller's state does when the leader changes
#: (docs/model.md §3); the index is the kernel's code.
HANDOVER_MODES = ("shared", "per_robot", "reset")


@dataclass(frozen=True)
class LeadershipConfig(_PartSection):
    """Who leads: static, random (the paper's S2, [A9]), round_robin or a user's, §III-E."""

    _prefix = "leadership."
    _kind = "leadership"
    policy: str = _f("static", doc="registered leadership policy: static, random, ...")
    t_rot_s: float = _f(10.0, 0.0, None, lo_open=True)
    static_leader: int = _f(0, 0, 10000, doc="0-based index of the static leader (robot 1)")
    handover: str = _f(
        "shared",
        choices=HANDOVER_MODES,
        doc="controller state (T_s, filter, integral, D_hat) at a change of leader: one state "
        "passed on (shared), one per robot frozen while it does not lead (per_robot), or the "
        "initial state for each new leader (reset)",
    )
    params: Any = None


@dataclass(frozen=True)
class MetricsConfig(_Section):
    """Weights of the objective and the evaluation window, §III-F."""

    _prefix = "metrics."
    w_d: float = _f(1.2, 0.0, None)
    w_rate: float = _f(0.08, 0.0, None)
    alpha: float = _f(0.15, 0.0, None)
    beta: float = _f(0.15, 0.0, None)
    d_star_s: float = _f(0.06, 0.0, None, lo_open=True)
    window_start_s: float = _f(0.0, 0.0, None)
    window_end_s: float = _f(-1.0, -1.0, None, doc="-1 means the end of the mission")
    ss_fraction: float = _f(0.3, 0.0, 0.99, doc="transient discarded before V_ss")
    switch_window_s: float = _f(
        1.0, 0.0, None, lo_open=True, doc="window after a direction switch of J_imb_switch_area"
    )
    per_phase: bool = _f(
        False, doc="also the network's metrics per channel phase, as <metric>@<phase>"
    )


@dataclass(frozen=True)
class SimConfig(_Section):
    """Co-simulation output settings."""

    _prefix = "sim."
    trace_dt_s: float = _f(0.01, 0.0, None, lo_open=True)


SECTIONS: dict[str, type[_Section]] = {
    "mission": MissionConfig,
    "plant": PlantConfig,
    "frame": FrameConfig,
    "mac": MacConfig,
    "channel": ChannelConfig,
    "sampling": SamplingConfig,
    "leadership": LeadershipConfig,
    "metrics": MetricsConfig,
    "sim": SimConfig,
    "network": NetworkConfig,
}
_TOP_LEVEL = ("scenario", "n_robots", "seed")
#: Tables inside a section (part parameters), by section.
_SUBTABLES = {sec: table for sec, _, table in parts.CONFIG_KEYS.values()}
_SUBTABLES["network"] = "ns3"  # network.ns3.<option>
#: Fields whose change invalidates a sibling (the part's parameters, the preset's phases).
_RESETS = {
    **{f"{sec}.{name}": f"{sec}.{table}" for sec, name, table in parts.CONFIG_KEYS.values()},
    "channel.profile": "channel.phases",
}


@dataclass(frozen=True)
class RunConfig:
    """The full configuration of one run: scenario label, team size, seed and every section."""

    scenario: str = "custom"
    n_robots: int = 4
    seed: int = 0
    mission: MissionConfig = field(default_factory=MissionConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    frame: FrameConfig = field(default_factory=FrameConfig)
    mac: MacConfig = field(default_factory=MacConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    leadership: LeadershipConfig = field(default_factory=LeadershipConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)

    def __post_init__(self) -> None:
        check_value("n_robots", self.n_robots, int, {"lo": 2, "hi": 256})
        check_value("seed", self.seed, int, {"lo": 0, "hi": 2**63 - 1})
        check_value("scenario", self.scenario, str, {})
        if self.leadership.static_leader >= self.n_robots:
            raise ConfigError(
                f"leadership.static_leader={self.leadership.static_leader} must be "
                f"below n_robots={self.n_robots}"
            )
        check_sizes(self)
        for section in (self.mac, self.channel, self.sampling, self.leadership):
            check = getattr(section.part.impl, "check_config", None)
            if check is not None:  # a part's own rules on the whole configuration
                check(getattr(section, parts.CONFIG_KEYS[section._kind][2]), self)

    def check_network(self) -> None:
        """Refuse, before any work, a simulator that disagrees with the channel profile or the
        MAC, or ns-3 when it is not installed (:func:`carrynet.ns3config.check_network`)."""
        check_network(self)

    @property
    def ns3_phases(self) -> tuple:
        """The ns-3 load phases in force: ``network.ns3.phases``, else the ns-3 profile's."""
        return self.network.ns3.phases or NS3_PROFILES[self.channel.profile]

    # ---- derived values -------------------------------------------------------------------
    @property
    def frame_s(self) -> float:
        """TDMA frame ``T_f`` for this team size."""
        return self.frame.frame_s(self.n_robots)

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
            if name == "network":  # left out at its default: the run keys of today's runs stay
                if self.network != NetworkConfig():
                    out[name] = self.network.to_table()
                continue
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
        """Apply dotted overrides ``{"sampling.params.kp": 1.8, "n_robots": 8}`` and
        revalidate. Naming another part (``sampling.policy``) or preset (``channel.profile``)
        drops the old part's parameters (the preset's phases) first, so that the part's
        parameters given in the same overrides apply to the new part; naming the part already
        there keeps them."""
        if not overrides:
            return self
        data = self.to_dict()
        data.setdefault("network", self.network.to_table())
        ordered = sorted(overrides.items(), key=lambda kv: kv[0] not in _RESETS)
        for key, value in ordered:
            sec_name, name = key.split(".", 1) if "." in key else ("", key)
            if key in _RESETS and data[sec_name].get(name) != value:  # another part
                sec, sub = _RESETS[key].split(".")
                data[sec][sub] = None if sub == "phases" else {}
            _set_dotted(data, key, value)
        return from_dict(data)

    def with_phases(self, phases: list[Phase] | tuple[Phase, ...]) -> RunConfig:
        ch = dataclasses.replace(self.channel, profile="custom", phases=tuple(phases))
        return dataclasses.replace(self, channel=ch)


def _section_names(sec: str) -> list[str]:
    return [f.name for f in dataclasses.fields(SECTIONS[sec])]


def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    parts_ = key.split(".")
    if len(parts_) == 1:
        if key in SECTIONS:
            raise ConfigError(
                f"{key!r} is a section, not a setting; set its fields one by one, e.g. "
                f"{key}.{_section_names(key)[0]}=..."
            )
        if key not in _TOP_LEVEL:
            hint = did_you_mean(key, [*_TOP_LEVEL, *SECTIONS])
            raise ConfigError(
                f"unknown setting {key!r}{hint}; top-level settings are "
                f"{', '.join(_TOP_LEVEL)}, sections are {', '.join(SECTIONS)}"
            )
        data[key] = value
        return
    sec = parts_[0]
    if sec not in SECTIONS:
        raise ConfigError(
            f"unknown setting {key!r}{did_you_mean(sec, SECTIONS)}; sections are "
            f"{', '.join(SECTIONS)}"
        )
    names = _section_names(sec)
    if len(parts_) == 3 and parts_[1] == _SUBTABLES.get(sec):
        table = data[sec].get(parts_[1]) or {}
        data[sec][parts_[1]] = dict(table, **{parts_[2]: value})
        return
    if len(parts_) != 2 or parts_[1] not in names:
        hint = did_you_mean(parts_[1], names) if len(parts_) == 2 else ""
        raise ConfigError(f"unknown setting {key!r}{hint}; {sec} has {', '.join(sorted(names))}")
    data[sec][parts_[1]] = value


def _section_from_dict(sec_name: str, data: Any) -> Any:
    cls = SECTIONS[sec_name]
    if not isinstance(data, dict):
        raise ConfigError(f"{sec_name}: expected a table, got {data!r}")
    if sec_name == "channel" and "phases" in data:
        if data["phases"] is None:  # dropped by a change of profile: the new profile's
            data = {k: v for k, v in data.items() if k != "phases"}
        else:
            data = dict(data, phases=_phases_from_list(data["phases"]))
    return cls.from_table(data)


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
        fields = dataclasses.fields(Phase)
        known = [f.name for f in fields]
        unknown = sorted(set(item) - set(known))
        if unknown:
            raise ConfigError(
                f"unknown setting channel.phases[{i}].{unknown[0]}"
                f"{did_you_mean(unknown[0], known)}; a phase has {', '.join(sorted(known))}"
            )
        required = [f.name for f in fields if f.default is dataclasses.MISSING]
        missing = [k for k in required if k not in item]
        if missing:
            raise ConfigError(
                f"channel.phases[{i}] is missing {', '.join(missing)}; a phase needs "
                f"{', '.join(required)} (and may have a name)"
            )
        if not isinstance(item.get("name", ""), str):
            raise ConfigError(f"channel.phases[{i}].name: expected a string, got {item['name']!r}")
        values = {k: (v if k == "name" else coerce(v, float)) for k, v in item.items()}
        try:
            out.append(Phase(**values))
        except ConfigError as exc:  # name the phase: channel.phases.x -> channel.phases[i].x
            raise ConfigError(
                str(exc).replace("channel.phases", f"channel.phases[{i}]", 1)
            ) from None
    return tuple(out)


def from_dict(data: dict[str, Any]) -> RunConfig:
    """Build and validate a :class:`RunConfig` from a nested dict (missing keys take defaults)."""
    if not isinstance(data, dict):
        raise ConfigError(f"configuration must be a table, got {data!r}")
    unknown = sorted(set(data) - set(_TOP_LEVEL) - set(SECTIONS))
    if unknown:
        hint = did_you_mean(unknown[0], [*_TOP_LEVEL, *SECTIONS])
        raise ConfigError(
            f"unknown setting {unknown[0]!r}{hint}; top-level settings are "
            f"{', '.join(_TOP_LEVEL)}, sections are {', '.join(SECTIONS)}"
        )
    kwargs: dict[str, Any] = {k: data[k] for k in _TOP_LEVEL if k in data}
    for sec in SECTIONS:
        if sec in data:
            kwargs[sec] = _section_from_dict(sec, data[sec])
    return RunConfig(**kwargs)


def merge_dicts(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge ``extra`` into a copy of ``base`` (tables merge, other values replace).
    Naming a part or preset in ``extra`` drops the parameters (phases) of ``base``: the
    part's table is the one ``extra`` gives, if any."""
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge_dicts(out[k], v)
        else:
            out[k] = v
    for key, dep in _RESETS.items():
        sec, name = key.split(".")
        sub = dep.split(".")[1]
        given = extra.get(sec)
        if isinstance(given, dict) and name in given:
            # the part's (preset's) own table only, never merged into the old part's
            fresh = given.get(sub, None if sub == "phases" else {})
            out[sec] = dict(out[sec], **{sub: fresh})
    return out
