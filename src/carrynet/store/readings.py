"""Alternative readings of the paper, as data (docs/model.md §5, "Readings"; docs/report.md).

Where the paper's text admits more than one reading, carrynet implements one (its default,
docs/model.md) and keeps the others as :class:`Reading` s, so that the report can say which
claims change verdict under each. A reading follows from a sentence of the paper, quoted in
``sentence``; none is fitted to the paper's numbers. It is one of two kinds:

- a **column** reading substitutes summary metrics: every run computes the alternative metric
  beside the default one (``C_comm_time_avg`` beside ``C_comm``), and the report evaluates the
  claims on ``metric -> columns[metric]``;
- an **override** reading is a different simulation: ``carrynet reproduce`` runs the affected
  ``experiments`` again with ``overrides`` applied to their cells of ``scenarios`` (all cells
  when empty), with the same seeds, into the sub-store ``DIR/readings/<name>/``
  (:func:`reading_dir`); the other cells' runs are taken from the main store unchanged.

Readings are registered by name (:func:`register_reading`); :func:`readings` lists them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from carrynet.errors import ConfigError
from carrynet.names import check_name

READINGS_DIR = "readings"


@dataclass(frozen=True)
class Reading:
    """One alternative reading of the paper (see the module docstring).

    ``columns``: (default metric, metric read instead) pairs of a column reading;
    ``overrides``: (dotted key, value) pairs of an override reading, applied to the cells of
    ``scenarios`` (all when empty) of ``experiments``; ``sentence``: the paper's words it
    follows from, ``where`` its place; ``summary``: what the reading changes, in one line.
    """

    name: str
    summary: str
    sentence: str
    where: str
    columns: tuple[tuple[str, str], ...] = ()
    overrides: tuple[tuple[str, Any], ...] = ()
    experiments: tuple[str, ...] = ()
    scenarios: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        check_name(self.name, "reading")  # readings/<name>/ is a directory of the store
        if bool(self.columns) == bool(self.overrides):
            raise ConfigError(f"reading {self.name!r}: give either columns or overrides")
        if self.overrides and not self.experiments:
            raise ConfigError(f"reading {self.name!r}: an override reading names experiments")

    @property
    def kind(self) -> str:
        """``"columns"`` or ``"override"``."""
        return "columns" if self.columns else "override"

    def metric(self, metric: str) -> str:
        """The metric read instead of ``metric`` (itself when the reading leaves it)."""
        return dict(self.columns).get(metric, metric)

    def applies_to(self, scenario: str) -> bool:
        """Whether the overrides apply to a cell of ``scenario``."""
        return not self.scenarios or scenario in self.scenarios


_REGISTRY: dict[str, Reading] = {}


def register_reading(reading: Reading) -> Reading:
    """Add ``reading`` to the readings the report evaluates (and ``reproduce`` runs, for an
    override reading); a second reading of the same name is refused."""
    if reading.name in _REGISTRY:
        raise ConfigError(f"reading {reading.name!r} is already registered")
    _REGISTRY[reading.name] = reading
    return reading


def readings() -> tuple[Reading, ...]:
    """The registered readings, in registration order."""
    return tuple(_REGISTRY.values())


def reading_dir(root: str | Path, name: str) -> Path:
    """The sub-store of override reading ``name`` in the store at ``root`` (a name that
    could leave ``root/readings/`` is a ConfigError)."""
    return Path(root) / READINGS_DIR / check_name(name, "reading")


# ---- the readings the paper's text supports ----------------------------------------------------
TIME_AVG_DELAY = register_reading(
    Reading(
        name="time_avg_delay",
        summary="C_comm with the time average of the one-way delay D(t) instead of the mean "
        "over transmitted packets (J_combined with it)",
        sentence="where N_lost and N_total are the number of lost and total transmitted "
        "packets over the evaluation window, and D̄ is the time-averaged one-way delay",
        where="§III-F, eq. ccomm",
        columns=(
            ("C_comm", "C_comm_time_avg"),
            ("J_combined", "J_combined_time_avg"),
        ),
    )
)
RECEIVED_STATE_V = register_reading(
    Reading(
        name="received_state_v",
        summary="V(t) with x_i^des and the payload velocity from the payload state each robot "
        "last received instead of the true one",
        sentence="the designated leader broadcasts payload state (position, velocity, "
        "orientation) while followers listen and update local estimates upon successful "
        "reception. [...] the same position and velocity error terms driving the "
        "spring-damper control law",
        where="§III-C (TDMA frame), §III-F (eq. lyapunov)",
        columns=(
            ("V_ss_mean", "V_ss_mean_received"),
            ("V_ss_max", "V_ss_max_received"),
            ("V_peak_slope", "V_peak_slope_received"),
        ),
    )
)
PER_ROBOT_HANDOVER = register_reading(
    Reading(
        name="handover_per_robot",
        summary="S2's sampling controller state (T_s, delay filter, integral, D_hat) kept per "
        "robot and frozen while it does not lead, instead of passed on to the new leader "
        "(leadership.handover = per_robot)",
        sentence="S2 shows slightly higher peak variability than S1, attributable to the "
        "additional phase uncertainty introduced at each T_rot = 10 s leadership handover. "
        "[...] a feed-forward plus proportional-integral (FF+PI) feedback controller that "
        "tracks network delay and dynamically adjusts the broadcast period T_s",
        where="§V-B, §I",
        overrides=(("leadership.handover", "per_robot"),),
        experiments=(
            "main",
            "scalability",
            "sens_p_loss",
            "sens_t_rot",
            "sens_d_max",
            "sens_kp",
        ),  # fmt: skip
        scenarios=("S2",),
    )
)
