"""The ``[network]`` section: which network simulator runs (``parametric``, the paper's channel,
or ``ns3``, packet-level IEEE 802.11 in ns-3) and the ns-3 options ``[network.ns3]`` with their
load phases ``[[network.ns3.phases]]``. Validated like every section: a wrong value raises
:class:`ConfigError` naming the field. ``docs/ns3.md`` gives every default and why.

The ns-3 profiles (``nominal-ns3``, ``harsh-ns3``) are load phases as data, like the channel
profiles of :mod:`carrynet.profiles`; they ship with the channel profile of the same name (the
paper's phase windows, which the per-phase tables split by).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
from dataclasses import dataclass
from typing import Any

from carrynet.errors import ConfigError
from carrynet.params import Params, coerce, did_you_mean
from carrynet.params import param as _f
from carrynet.profiles import PROFILES, register_profile

#: Wi-Fi standards and, per standard, the data rates (Mbit/s) with ns-3's WifiMode name and
#: the PHY's ChannelSettings ("" keeps the standard's default channel).
STANDARDS: dict[str, tuple[str, dict[float, str]]] = {
    "802.11a": (
        "",
        {r: f"OfdmRate{r:g}Mbps" for r in (6.0, 9.0, 12.0, 18.0, 24.0, 36.0, 48.0, 54.0)},
    ),
    "802.11g": (
        "",
        {r: f"ErpOfdmRate{r:g}Mbps" for r in (6.0, 9.0, 12.0, 18.0, 24.0, 36.0, 48.0, 54.0)},
    ),
    # HT, 20 MHz, long guard interval, one spatial stream: MCS 0-7
    "802.11n": (
        "{36, 20, BAND_5GHZ, 0}",
        dict(
            zip(
                (6.5, 13.0, 19.5, 26.0, 39.0, 52.0, 58.5, 65.0),
                (f"HtMcs{k}" for k in range(8)),
                strict=True,
            )
        ),  # fmt: skip
    ),
}
SIMULATORS = ("parametric", "ns3")
FADING = ("none", "nakagami")


@dataclass(frozen=True)
class Ns3Phase(Params):
    """One load phase, from ``start_s`` on: the first ``interferers`` interfering nodes offer
    ``load_mbps`` in total (split evenly, Poisson arrivals of ``interferer_payload_bytes``)."""

    _prefix = "network.ns3.phases."
    start_s: float = _f(0.0, 0.0, None)
    interferers: int = _f(0, 0, 64, doc="interfering nodes active in this phase")
    load_mbps: float = _f(0.0, 0.0, 1000.0, doc="total offered load of the active interferers")
    name: str = _f("", doc="label of the phase")


@dataclass(frozen=True)
class Ns3Options(Params):
    """``[network.ns3]``: the 802.11 PHY/MAC, propagation, payload and interferers of ns-3."""

    _prefix = "network.ns3."
    standard: str = _f("802.11a", choices=tuple(STANDARDS), doc="Wi-Fi standard")
    data_rate_mbps: float = _f(
        6.0, 0.0, None, lo_open=True,
        doc="PHY rate of every frame (ConstantRateWifiManager; broadcast has no rate control)",
    )  # fmt: skip
    tx_power_dbm: float = _f(16.0206, -30.0, 30.0, doc="robots' transmit power")
    interferer_tx_power_dbm: float = _f(16.0206, -30.0, 30.0, doc="interferers' transmit power")
    loss_exponent: float = _f(3.0, 1.0, 6.0, doc="log-distance path-loss exponent")
    reference_loss_db: float = _f(46.6777, 0.0, 200.0, doc="path loss at reference_distance_m")
    reference_distance_m: float = _f(1.0, 0.0, None, lo_open=True)
    fading: str = _f("none", choices=FADING, doc="none, or Nakagami-m fading on top")
    nakagami_m: float = _f(1.0, 0.5, 100.0, doc="Nakagami m (1: Rayleigh), with fading")
    payload_bytes: int = _f(64, 12, 1400, doc="UDP payload of a robot's packet")
    interferer_payload_bytes: int = _f(1500, 12, 2000, doc="UDP payload of an interferer frame")
    interferer_radius_m: float = _f(
        10.0, 0.0, None, lo_open=True,
        doc="interferers on a circle of this radius around the team's start (no positions)",
    )  # fmt: skip
    #: ((x, y), ...) of the interfering nodes, m; empty: on the circle above
    interferer_positions_m: tuple = ()
    mobility_dt_s: float = _f(
        0.1, 0.0, 0.1, lo_open=True, doc="robot positions pushed to ns-3 at least this often"
    )
    #: the load phases; empty: those of the ns-3 profile named by channel.profile
    phases: tuple = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "phases", _phases(self.phases))
        object.__setattr__(self, "interferer_positions_m", _positions(self.interferer_positions_m))
        super().__post_init__()
        rates = STANDARDS[self.standard][1]
        if self.data_rate_mbps not in rates:
            raise ConfigError(
                f"network.ns3.data_rate_mbps={self.data_rate_mbps!r} is not a rate of "
                f"{self.standard}: choose one of {', '.join(f'{r:g}' for r in rates)}"
            )

    @property
    def wifi_mode(self) -> str:
        """ns-3's WifiMode name of the data rate (``OfdmRate6Mbps``)."""
        return STANDARDS[self.standard][1][self.data_rate_mbps]

    @property
    def channel_settings(self) -> str:
        return STANDARDS[self.standard][0]

    def to_table(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["phases"] = [dataclasses.asdict(p) for p in self.phases]
        out["interferer_positions_m"] = [list(p) for p in self.interferer_positions_m]
        return out


def _phases(items: Any) -> tuple[Ns3Phase, ...]:
    if not isinstance(items, (list, tuple)):
        raise ConfigError(f"network.ns3.phases: expected a list of tables, got {items!r}")
    out = []
    for i, item in enumerate(items):
        prefix = f"network.ns3.phases[{i}]."
        phase = Ns3Phase.from_table(item, prefix)
        if out and phase.start_s <= out[-1].start_s:
            raise ConfigError(f"{prefix}start_s={phase.start_s} must exceed the phase before's")
        if not out and phase.start_s != 0.0:
            raise ConfigError(f"{prefix}start_s={phase.start_s}: the first phase starts at 0")
        out.append(phase)
    return tuple(out)


def _positions(items: Any) -> tuple[tuple[float, float], ...]:
    if not isinstance(items, (list, tuple)):
        raise ConfigError(
            f"network.ns3.interferer_positions_m: expected [[x, y], ...], got {items!r}"
        )
    out = []
    for i, p in enumerate(items):
        ok = isinstance(p, (list, tuple)) and len(p) == 2
        xy = [coerce(v, float) for v in p] if ok else []
        if not ok or not all(isinstance(v, float) and math.isfinite(v) for v in xy):
            raise ConfigError(
                f"network.ns3.interferer_positions_m[{i}]: expected [x, y] in m, got {p!r}"
            )
        out.append((xy[0], xy[1]))
    return tuple(out)


@dataclass(frozen=True)
class NetworkConfig(Params):
    """``[network]``: the simulator (``parametric`` by default, today's model) and, for
    ``ns3``, its options."""

    _prefix = "network."
    simulator: str = _f("parametric", choices=SIMULATORS, doc="parametric or ns3")
    ns3: Any = None

    def __post_init__(self) -> None:
        super().__post_init__()
        value = {} if self.ns3 is None else self.ns3
        if not isinstance(value, Ns3Options):
            if isinstance(value, dict):
                known = Ns3Options.field_names()
                unknown = sorted(set(value) - set(known))
                if unknown:
                    raise ConfigError(
                        f"unknown setting network.ns3.{unknown[0]}{did_you_mean(unknown[0], known)}"
                        f"; it has {', '.join(sorted(known))}"
                    )
            value = Ns3Options.from_table(value)
        object.__setattr__(self, "ns3", value)

    def to_table(self) -> dict[str, Any]:
        return {"simulator": self.simulator, "ns3": self.ns3.to_table()}


def _p(start: float, n: int, load: float, name: str) -> Ns3Phase:
    return Ns3Phase(start_s=start, interferers=n, load_mbps=load, name=name)


#: ns-3 load profiles by name (the channel profile of the same name holds its phase windows).
#: Values and their reasons: docs/ns3.md, "Profiles". At 802.11a 6 Mbit/s one 1500-byte
#: interferer frame holds the medium ~2.2 ms, so the broadcast medium saturates near 5.4 Mbit/s.
NS3_PROFILES: dict[str, tuple[Ns3Phase, ...]] = {
    "nominal-ns3": (
        _p(0.0, 2, 0.5, "good"),
        _p(60.0, 4, 4.5, "congested"),
        _p(120.0, 2, 0.5, "recovery"),
    ),
    "harsh-ns3": (
        _p(0.0, 2, 1.5, "good"),
        _p(60.0, 6, 6.0, "congested"),
        _p(120.0, 2, 1.5, "recovery"),
    ),
}
#: the parametric profile whose phase windows each ns-3 profile shares
NS3_PROFILE_WINDOWS = {"nominal-ns3": "nominal", "harsh-ns3": "harsh"}


def register_ns3_profile(
    name: str, phases: list[Ns3Phase] | tuple[Ns3Phase, ...], windows_from: str | None = None
) -> None:
    """Make ``name`` usable as ``channel.profile`` with ``network.simulator = "ns3"``: its load
    ``phases``, and as channel phases (the windows per-phase tables split by) those of the
    parametric profile ``windows_from``, or (None) one per load phase, named after it."""
    checked = _phases(list(phases))
    if not checked:
        raise ValueError("an ns-3 profile needs at least one phase")
    NS3_PROFILES[name] = checked
    if windows_from is not None:
        NS3_PROFILE_WINDOWS[name] = windows_from
    _register_windows(name)


def _register_windows(name: str) -> None:
    """The channel profile ``name`` of an ns-3 profile: its windows (see above)."""
    if name in NS3_PROFILE_WINDOWS:
        register_profile(name, PROFILES[NS3_PROFILE_WINDOWS[name]])
        return
    good = PROFILES["nominal"][0]  # any valid phase: ns-3 never reads its delay and loss
    register_profile(name, [dataclasses.replace(good, start_s=p.start_s, name=p.name or f"phase{i}")
                            for i, p in enumerate(NS3_PROFILES[name])])  # fmt: skip


#: 802.11a's receiver minimum input sensitivity at 6 Mbit/s, dBm (IEEE Std 802.11-2020,
#: Table 17-18); ns-3 detects no preamble below it (ThresholdPreambleDetectionModel's
#: MinimumRssi), so a frame that reaches a robot weaker than this is lost there.
SENSITIVITY_6MBPS_DBM = -82.0
#: The fade margin of the team's farthest link in ``edge-ns3`` (dB over the sensitivity): the
#: textbook 10 dB, which Rayleigh fading exceeds on 1 - exp(-0.1) = 9.5 % of frames.
EDGE_FADE_MARGIN_DB = 10.0
#: The farthest follower of the N = 4 team at rest: the diagonal of the 0.8 m square of
#: attach points (``carrynet.physics.model.geometry``), m.
EDGE_FARTHEST_M = 0.8 * math.sqrt(2.0)


def path_loss_db(distance_m: float, o: Ns3Options) -> float:
    """ns-3's ``LogDistancePropagationLossModel``: ``L0 + 10 n log10(d / d0)`` beyond the
    reference distance ``d0``, ``L0`` within it (ns-3 never extrapolates below ``d0``)."""
    d = max(distance_m, o.reference_distance_m)
    return o.reference_loss_db + 10.0 * o.loss_exponent * math.log10(d / o.reference_distance_m)


def rayleigh_loss(margin_db: float) -> float:
    """The share of frames lost under Rayleigh fading (Nakagami m = 1: exponential received
    power) on a link whose mean received power is ``margin_db`` over the sensitivity:
    ``P(power < mean 10^(-margin/10)) = 1 - exp(-10^(-margin/10))``."""
    return -math.expm1(-(10.0 ** (-margin_db / 10.0)))


def _edge_settings() -> dict[str, Any]:
    """``edge-ns3``'s radio: the robots' power puts the farthest follower's mean received power
    :data:`EDGE_FADE_MARGIN_DB` over the 802.11a sensitivity with ns-3's default propagation,
    and Rayleigh fading on every link (docs/ns3.md, "Profiles")."""
    o = Ns3Options()
    tx = SENSITIVITY_6MBPS_DBM + EDGE_FADE_MARGIN_DB + path_loss_db(EDGE_FARTHEST_M, o)
    return {"tx_power_dbm": round(tx, 4), "fading": "nakagami", "nakagami_m": 1.0}


#: ``edge-ns3``: nominal-ns3's interferers and loads with range-limited, faded robot links
#: (-23.71 dBm: 10 dB of fade margin at 1.131 m). Losses come from two 802.11 mechanisms:
#: fading at each follower on its own, and hidden terminals (the interferers, 10 m away, hear
#: the team at -100 dBm, under the sensitivity, so they do not defer to it), shared.
NS3_PROFILES["edge-ns3"] = NS3_PROFILES["nominal-ns3"]
NS3_PROFILE_WINDOWS["edge-ns3"] = "nominal"
#: The ``[network.ns3]`` settings an ns-3 profile is meant with (``carrynet study ns3``
#: applies them; from the command line ``--set network.ns3.<option>=<value>``).
NS3_PROFILE_SETTINGS: dict[str, dict[str, Any]] = {"edge-ns3": _edge_settings()}

#: The corridor (scenario ``corridor``, docs/ns3.md): a constant load from interferers placed
#: along one leg of the route; congestion comes from where the team is, not from when.
NS3_PROFILES["corridor-ns3"] = (_p(0.0, 3, 4.5, "constant"),)
for _name in NS3_PROFILES:
    _register_windows(_name)


def check_network(cfg: Any) -> None:
    """Refuse, before any work, a simulator that disagrees with the channel profile or the
    MAC, or ns-3 when it is not installed (docs/ns3.md); ``cfg`` a
    :class:`carrynet.config.RunConfig`. Called with the run's other
    checks once the configuration is complete (``check_comm_only``), not on every
    intermediate configuration. ConfigError."""
    profile, ns3 = cfg.channel.profile, cfg.network.simulator == "ns3"
    if not ns3 and profile in NS3_PROFILES:
        raise ConfigError(
            f"channel.profile={profile!r} is an ns-3 profile: set network.simulator=ns3 "
            f"(or use the parametric {NS3_PROFILE_WINDOWS[profile]!r})"
        )
    if not ns3:
        return
    if getattr(cfg.mac.part.impl, "ns3_release", None) is None:
        raise ConfigError(
            f"mac.name={cfg.mac.name!r} has no ns-3 form (network.simulator=ns3 runs MACs "
            "with an ns3_release, e.g. tdma, csma)"
        )
    if not cfg.network.ns3.phases and profile not in NS3_PROFILES:
        raise ConfigError(
            f"channel.profile={profile!r} has no ns-3 load phases: use "
            f"{' or '.join(sorted(NS3_PROFILES))}, or give [[network.ns3.phases]]"
        )
    most = max(p.interferers for p in cfg.ns3_phases)
    positions = cfg.network.ns3.interferer_positions_m
    if positions and len(positions) < most:
        raise ConfigError(
            f"network.ns3.interferer_positions_m has {len(positions)} positions but a "
            f"load phase activates {most} interferers"
        )
    if cfg.sim.trace_dt_s > cfg.network.ns3.mobility_dt_s:
        raise ConfigError(
            f"sim.trace_dt_s={cfg.sim.trace_dt_s} exceeds network.ns3.mobility_dt_s="
            f"{cfg.network.ns3.mobility_dt_s}: the plant moves the radios once per trace step"
        )
    if importlib.util.find_spec("ns3") is None:
        raise ConfigError(
            'network.simulator=ns3 needs ns-3, which is not installed: pip install -e ".[ns3]"'
        )


def ns3_profile(profile: str) -> str:
    """The ns-3 counterpart of a parametric profile: ``nominal`` -> ``nominal-ns3``."""
    return f"{profile}-ns3"
