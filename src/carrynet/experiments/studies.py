"""Studies beyond the paper, run with ``carrynet study NAME`` (``docs/experiments.md``).

Each study is a set of experiments (cells of one scenario over a swept setting, seeds shared so
that differences are paired), as data:

- ``burst``: Gilbert-Elliott erasure with mean burst 1, 2, 5 and 10 packets against Bernoulli at
  equal mean loss, for S0, S1, S2 (with the plant: loss, D_hat, T_s, J_imb, V);
- ``handover``: S2 with negotiated slot handover (``tdma_negotiated``) costing 0, 1, 2 and 5
  frames, against T_rot from 2.5 to 40 s (fairness and loss, comm-only);
- ``clock``: S0 with each robot's clock offset drawn with sigma from 0 to twice the guard
  (comm-only);
- ``oracle``: S0, S1 (FF+PI), S2 and the oracle schedule (``sampling.policy = "oracle"``) under
  both profiles (comm-only);
- ``fairness``: S2 (FF+PI) with the leadership policies ``random``, ``round_robin`` and
  ``airtime_deficit`` at N = 4 to 16, both profiles (Jain and leadership stints, comm-only);
- ``t_rot``: S2 (random rotation, nominal, N=4) at T_rot from 2.5 to 40 s, the paper's
  fairness-against-T_rot sweep with run-to-run spread (comm-only; run it with 20 seeds or more).
- ``handover_state``: S2 under the three readings of the controller state at a change of
  leader (``leadership.handover`` = shared, per_robot, reset) against S1 (comm-only);
- ``event``: plant-aware, event-triggered sampling (``sampling.policy = "event_triggered"``)
  against FF+PI (S1) and the fixed period (S0), with the plant.
- ``ns3``: S0, S1, S2 and Baseline under the paper's parametric profiles and under their ns-3
  counterparts (``nominal-ns3``, ``harsh-ns3``), and ``edge-ns3`` (range-limited, faded links)
  against ``nominal``, with the network's metrics per channel phase
  (``metrics.per_phase``: loss, delay, ``J_combined``, ``T_s`` as ``<metric>@<phase>``;
  comm-only; ``docs/ns3-validation.md``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from carrynet.config import HANDOVER_MODES
from carrynet.errors import ConfigError
from carrynet.experiments.definitions import Cell, Experiment, grid_experiment
from carrynet.names import check_name
from carrynet.ns3config import NS3_PROFILE_SETTINGS, ns3_profile

BURSTS = (1.0, 2.0, 5.0, 10.0)
HANDOVER_FRAMES = (0, 1, 2, 5)
T_ROT_S = (2.5, 5.0, 10.0, 20.0, 40.0)
FAIRNESS_N = (4, 6, 8, 10, 12, 14, 16)
FAIRNESS_POLICIES = ("random", "round_robin", "airtime_deficit")
#: Clock sigma as multiples of the guard interval (1 ms by default).
CLOCK_GUARDS = (0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0)


@dataclass(frozen=True)
class Study:
    """A named study: its experiments and whether it needs the plant."""

    name: str
    description: str
    experiments: Callable[[], list[Experiment]]
    plant: bool

    def __post_init__(self) -> None:
        check_name(self.name, "study")


def _burst() -> list[Experiment]:
    out = []
    for sc in ("S0", "S1", "S2"):
        cells = [Cell("bernoulli", sc, param="burst_packets", ref_cell="bernoulli")]
        for b in BURSTS:
            ov = (("channel.loss_model", "gilbert_elliott"),
                  ("channel.loss_params.burst_packets", b))  # fmt: skip
            cells.append(Cell(f"burst={b:g}", sc, param="burst_packets", param_value=b,
                              overrides=ov, ref_cell="bernoulli"))  # fmt: skip
        out.append(Experiment(f"burst_{sc}", f"{sc}: Gilbert-Elliott bursts", tuple(cells)))
    return out


def _handover() -> list[Experiment]:
    grid = {
        "mac.params.handover_frames": list(HANDOVER_FRAMES),
        "leadership.t_rot_s": list(T_ROT_S),
    }
    base = {"mac.name": "tdma_negotiated", "mac.params.p_collide": 0.1}
    return [grid_experiment("S2", grid, name="handover", base_overrides=base)]


def _clock() -> list[Experiment]:
    sigmas = [round(g * 0.001, 6) for g in CLOCK_GUARDS]
    return [grid_experiment("S0", {"mac.params.clock_sigma_s": sigmas}, name="clock")]


def _oracle() -> list[Experiment]:
    cells = []
    for profile in ("nominal", "harsh"):
        for name, sc, ov in (
            ("S0", "S0", ()),
            ("S1", "S1", ()),
            ("S2", "S2", ()),
            ("oracle", "S1", (("sampling.policy", "oracle"),)),
        ):
            cells.append(Cell(f"{name}/{profile}", sc, profile, overrides=ov,
                              ref_cell=f"S0/{profile}"))  # fmt: skip
    return [Experiment("oracle", "S0, S1, S2 and the oracle schedule", tuple(cells))]


def _fairness() -> list[Experiment]:
    cells = []
    for profile in ("nominal", "harsh"):
        for policy in FAIRNESS_POLICIES:
            for n in FAIRNESS_N:
                cells.append(Cell(f"{policy}/{profile}/N={n}", "S2", profile, n, param="n_robots",
                                  param_value=float(n),
                                  overrides=(("leadership.policy", policy),),
                                  ref_cell=f"round_robin/{profile}/N={n}"))  # fmt: skip
    return [Experiment("fairness", "leadership policies against team size (S2)", tuple(cells))]


def _t_rot() -> list[Experiment]:
    key = "leadership.t_rot_s"
    cells = tuple(
        Cell(
            f"{key}={v:g}",
            "S2",
            param=key,
            param_value=v,
            overrides=((key, v),),
            ref_cell=f"{key}=10",
        )  # fmt: skip
        for v in T_ROT_S
    )
    return [Experiment("t_rot", "S2's fairness against the rotation period", cells)]


def _handover_state() -> list[Experiment]:
    cells = [Cell("S1", "S1", ref_cell="S1")]
    for mode in HANDOVER_MODES:
        cells.append(Cell(f"S2/{mode}", "S2", param="leadership.handover",
                          overrides=(("leadership.handover", mode),), ref_cell="S1"))  # fmt: skip
    return [Experiment("handover_state", "S2 under each handover reading, against S1",
                       tuple(cells))]  # fmt: skip


def _event() -> list[Experiment]:
    cells = (
        Cell("S0", "S0", ref_cell="S1"),
        Cell("S1", "S1", ref_cell="S1"),
        Cell("event", "S1", overrides=(("sampling.policy", "event_triggered"),), ref_cell="S1"),
    )
    return [Experiment("event", "event-triggered sampling against FF+PI and fixed", cells)]


#: The scenarios and profiles of the ns-3 validation, and the ns-3 counterpart of a profile.
NS3_SCENARIOS = ("S0", "S1", "S2", "Baseline")
NS3_PROFILES = ("nominal", "harsh")
SIMULATORS = ("parametric", "ns3")
#: ns-3 profiles with their own radio, compared with the parametric profile whose windows they
#: share: ``edge`` (``edge-ns3``: range-limited, faded links; docs/ns3.md, "Profiles").
NS3_EXTRA_PROFILES = (("edge", "edge-ns3", "nominal"),)


def _ns3_overrides(ns3_profile_name: str | None) -> tuple[tuple[str, object], ...]:
    ov: tuple[tuple[str, object], ...] = (("metrics.per_phase", True),)
    if ns3_profile_name is None:
        return ov
    radio = NS3_PROFILE_SETTINGS.get(ns3_profile_name, {})
    return (
        ov
        + (("network.simulator", "ns3"),)
        + tuple((f"network.ns3.{k}", v) for k, v in radio.items())
    )


def _ns3() -> list[Experiment]:
    out = []
    for sc in NS3_SCENARIOS:
        cells = []
        for profile in NS3_PROFILES:
            for sim in SIMULATORS:
                prof = profile if sim == "parametric" else ns3_profile(profile)
                ov = _ns3_overrides(prof if sim == "ns3" else None)
                cells.append(Cell(f"{profile}/{sim}", sc, prof, overrides=ov,
                                  ref_cell=f"{profile}/parametric"))  # fmt: skip
        for label, prof, windows in NS3_EXTRA_PROFILES:
            cells.append(Cell(f"{label}/ns3", sc, prof, overrides=_ns3_overrides(prof),
                              ref_cell=f"{windows}/parametric"))  # fmt: skip
        out.append(Experiment(f"ns3_{sc}", f"{sc}: parametric channel against ns-3",
                              tuple(cells)))  # fmt: skip
    return out


STUDIES: dict[str, Study] = {
    s.name: s
    for s in (
        Study("burst", "bursty loss at equal mean loss (S0, S1, S2; plant)", _burst, True),
        Study("handover", "negotiated slot handover against T_rot (S2)", _handover, False),
        Study("clock", "clock offset against the guard interval (S0)", _clock, False),
        Study("oracle", "FF+PI against the oracle schedule (S0, S1, S2)", _oracle, False),
        Study("fairness", "leadership policies against team size (S2)", _fairness, False),
        Study("t_rot", "S2's fairness against T_rot, run to run (20+ seeds)", _t_rot, False),
        Study(
            "handover_state",
            "controller state at a change of leader (S2 vs S1)",
            _handover_state,
            False,
        ),  # fmt: skip
        Study("event", "event-triggered sampling vs FF+PI and fixed (plant)", _event, True),
        Study(
            "ns3", "the parametric channel against ns-3, per phase (S0-S2, Baseline)", _ns3, False
        ),  # fmt: skip
    )
}


def get_study(name: str) -> Study:
    try:
        return STUDIES[name]
    except KeyError:
        raise ConfigError(f"unknown study {name!r}; choose one of {', '.join(STUDIES)}") from None
