"""What a study records about itself in ``manifest.json`` besides its counts: versions,
platform and command line, the experiments with their cells and references, the scenarios with
their descriptions (the report's scenario table reads them), and timestamps."""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import platform
import sys
from typing import Any

from carrynet._version import __version__
from carrynet.experiments.definitions import Experiment
from carrynet.scenarios import SCENARIOS


def environment(command: list[str] | dict[str, Any] | None) -> dict[str, Any]:
    """Versions, platform and command line for the manifest."""
    return {
        "carrynet_version": __version__,
        "mujoco_version": mujoco_version(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "command": command if command is not None else list(sys.argv),
    }


def describe_experiments(experiments: list[Experiment]) -> dict[str, Any]:
    """Each experiment's description, cells and reference cells, for the manifest."""
    return {
        e.name: {
            "description": e.description,
            "cells": [c.name for c in e.cells],
            "reference": {c.name: c.ref_cell for c in e.cells},
        }
        for e in experiments
    }


def describe_scenarios(experiments: list[Experiment]) -> dict[str, str]:
    """The description of every scenario the study runs, for the manifest (and the report)."""
    names = dict.fromkeys(c.scenario for e in experiments for c in e.cells)
    return {n: SCENARIOS[n].description for n in names if n in SCENARIOS}


def now() -> str:
    """The current UTC time, ISO 8601 to the second."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def mujoco_version() -> str | None:
    """The installed mujoco's version (from its package metadata: no import needed)."""
    try:
        return importlib.metadata.version("mujoco")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - a dependency
        return None
