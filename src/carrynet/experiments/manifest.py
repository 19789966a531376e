"""What a study records about itself in ``manifest.json``: :func:`study_manifest` builds it
(:func:`completed` adds what is known at the end): versions, platform and command line, the
options, the experiments with their cells and references, the scenarios with their
descriptions (the report's scenario table reads them), the run counts, timestamps, and the
binding (:func:`study_binding`): what made the store, which a study resuming it must match
(:func:`binding_differences`, :func:`resume_check`)."""

from __future__ import annotations

import datetime as _dt
import hashlib
import importlib.metadata
import json
import os
import platform
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from carrynet._version import __version__
from carrynet.errors import ConfigError
from carrynet.experiments.definitions import Experiment
from carrynet.experiments.executors import describe_executor
from carrynet.plugins import identities as plugin_identities
from carrynet.scenarios import SCENARIOS
from carrynet.store.files import json_clean, read_json
from carrynet.store.integrity import sha256_file
from carrynet.store.layout import RUNS_TABLE, SUMMARY_TABLE, Layout
from carrynet.store.manifest_shape import check_manifest

if TYPE_CHECKING:
    from carrynet.experiments.options import StudyOptions
    from carrynet.experiments.planning import PlannedRun
    from carrynet.store.integrity import Quarantine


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


def study_binding(
    experiments: list[Experiment],
    opts: StudyOptions,
    overrides: dict[str, Any],
    extra: dict[str, Any],
    rows: Sequence[PlannedRun],
) -> dict[str, Any]:
    """The binding (:func:`binding`) of a study of ``experiments`` with ``opts`` (its
    ``comm_only`` resolved), ``overrides`` under every cell and the study's own ``extra``
    (its name, horizon, grid...), planned as ``rows``."""
    options = {
        "experiments": sorted(e.name for e in experiments),
        "seeds": opts.seeds,
        **({"seed_start": opts.seed_start} if opts.seed_start else {}),  # old stores' stays
        "comm_only": opts.comm_only,
        "overrides": overrides,
        "plugins": plugin_identities(opts.plugins),  # their content, not their paths
        **extra,
    }
    return binding(options, plan_sha256(rows))


@dataclass(frozen=True)
class RunCounts:
    """A study's runs: ``rows`` (experiment x cell x seed), ``unique`` (distinct runs),
    ``todo`` (to run now), ``reused`` (taken from another store, among the distinct ones)."""

    rows: int
    unique: int
    todo: int
    reused: int


def study_manifest(
    experiments: list[Experiment],
    opts: StudyOptions,
    *,
    overrides: dict[str, Any],
    extra: dict[str, Any],
    counts: RunCounts,
    bound: dict[str, Any],
    old: dict[str, Any],
    mixed: list[str],
    quarantine: Quarantine,
) -> dict[str, Any]:
    """``manifest.json`` of a study as it starts (status running): the environment and
    ``opts.command``, the options, the experiments and scenarios, the run ``counts``, the
    study's ``extra``, the binding ``bound`` with the sessions and mixes of the store's
    previous manifest ``old``, and the files ``quarantine`` set aside. The key order is the
    file's."""
    jobs_n = opts.jobs or os.cpu_count() or 1
    return {
        **environment(opts.command),
        "started": now(),
        "finished": None,
        "status": "running",
        "seeds": list(opts.seed_list),
        "executor": describe_executor(opts.executor, jobs_n),
        "jobs": jobs_n,
        "comm_only": opts.comm_only,
        "overrides": overrides,
        "plugins": list(opts.plugins),
        "traces": opts.traces,
        "experiments": describe_experiments(experiments),
        "scenarios": describe_scenarios(experiments),
        "n_rows": counts.rows,
        "n_unique_runs": counts.unique,
        "n_resumed": counts.unique - counts.todo,  # in the store, or reused (n_reused of them)
        "n_executed": counts.todo,
        "n_reused": counts.reused,
        **extra,
        "binding": bound,
        "sessions": [*old.get("sessions", []), session(bound, mixed)],
        "mixed": [*old.get("mixed", []), *mixed],
        "quarantined": {
            "dir": quarantine.dir.relative_to(quarantine.layout.root).as_posix()
            if quarantine.dir
            else None,
            "files": [m["path"] for m in quarantine.moved],
        },
    }


def completed(
    manifest: dict[str, Any], wall_s: float, runs: Any, tables_sha256: dict[str, str]
) -> dict[str, Any]:
    """``manifest`` (of :func:`study_manifest`) as the study ends: finished, complete, its
    wall time, failed rows of ``runs`` (the runs table) and the tables' sha256."""
    return {
        **manifest,
        "finished": now(),
        "status": "complete",
        "wall_s": wall_s,
        "n_failed": int((runs["status"] != "ok").sum()),
        "tables": tables_sha256,
    }


def now() -> str:
    """The current UTC time, ISO 8601 to the second."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def mujoco_version() -> str | None:
    """The installed mujoco's version (from its package metadata: no import needed)."""
    try:
        return importlib.metadata.version("mujoco")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - a dependency
        return None


# ---- the binding: what made a store, checked when a study resumes it --------------------------
def binding(options: dict[str, Any], plan_sha256: str) -> dict[str, Any]:
    """What made the store's results: the carrynet and MuJoCo versions, the ``options`` that
    change results (experiments, seeds, comm_only, overrides, plugins, the study's own:
    never jobs, executor, progress or --traces) and the sha256 of the plan (every
    (experiment, cell, seed, run id))."""
    return {
        "carrynet_version": __version__,
        "mujoco_version": mujoco_version(),
        "options": json_clean(options),
        "plan_sha256": plan_sha256,
    }


def _short(v: Any) -> str:
    s = json.dumps(v, sort_keys=True)
    return s if len(s) <= 60 else s[:57] + "..."


def binding_differences(old: dict[str, Any] | None, new: dict[str, Any]) -> list[str]:
    """What differs between the binding in a store's manifest (``old``) and this study's, one
    short phrase each; MuJoCo counts only when the plant runs (comm_only false on either
    side). ``old`` None (a manifest without a binding) is one difference."""
    if old is None:
        return ["the manifest records no binding (a store from before carrynet 0.2.0's checks)"]
    out = []
    if old.get("carrynet_version") != new["carrynet_version"]:
        out.append(f"carrynet {old.get('carrynet_version')} -> {new['carrynet_version']}")
    o_opts, n_opts = old.get("options") or {}, new["options"]
    plant = not (o_opts.get("comm_only") and n_opts.get("comm_only"))
    if plant and old.get("mujoco_version") != new["mujoco_version"]:
        out.append(f"MuJoCo {old.get('mujoco_version')} -> {new['mujoco_version']}")
    for k in sorted(set(o_opts) | set(n_opts)):
        if k == "plugins" and o_opts.get(k) != n_opts.get(k):
            out += plugin_differences(o_opts.get(k) or [], n_opts.get(k) or [])
        elif o_opts.get(k) != n_opts.get(k):
            out.append(f"{k} {_short(o_opts.get(k))} -> {_short(n_opts.get(k))}")
    if not out and old.get("plan_sha256") != new["plan_sha256"]:
        out.append("the planned runs (experiment definitions) differ")
    return out


def _plugin_key(p: Any) -> tuple[str, str | None]:
    """(label, sha256) of one entry of a binding's ``plugins`` (a path before 0.3: no hash)."""
    if isinstance(p, dict):
        return str(p.get("plugin")), p.get("sha256")
    return str(p), None


def plugin_differences(old: list[Any], new: list[Any]) -> list[str]:
    """What differs between two bindings' plugins, one phrase each: a plugin whose files
    changed (by sha256, whatever its path), one added, one removed."""
    o = dict(_plugin_key(p) for p in old)
    n = dict(_plugin_key(p) for p in new)
    out = []
    for name in [*o, *(k for k in n if k not in o)]:
        if name not in n:
            out.append(f"plugin {name} no longer loaded")
        elif name not in o:
            out.append(f"plugin {name} added")
        elif o[name] != n[name]:
            old_sha = (o[name] or "unrecorded")[:12]
            out.append(f"plugin {name} changed (sha256 {old_sha} -> {(n[name] or '?')[:12]})")
    return out


def session(bound: dict[str, Any], mixed: list[str]) -> dict[str, Any]:
    """One entry of the manifest's ``sessions``: when, versions, platform, and what this
    session mixed into the store (``--allow-mixed``; empty when nothing)."""
    return {
        "started": now(),
        "carrynet_version": bound["carrynet_version"],
        "mujoco_version": bound["mujoco_version"],
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "mixed": mixed,
    }


def plan_sha256(rows: Sequence[PlannedRun]) -> str:
    """sha256 (hex) of the plan: every (experiment, cell, seed, run id), in order."""
    ids = [[r.experiment, r.cell.name, r.seed, r.run_id] for r in rows]
    return hashlib.sha256(json.dumps(ids).encode()).hexdigest()


def resume_check(
    store: Layout, bound: dict[str, Any], allow_mixed: bool
) -> tuple[dict[str, Any], list[str]]:
    """The store's previous manifest ({} for a new store) and what this study would mix into
    it; a mix without ``allow_mixed`` is a one-line ConfigError, before anything is written."""
    old = read_json(store.manifest_path)
    if not isinstance(old, dict):
        has_runs = store.runs_dir.is_dir() and any(store.runs_dir.glob("*.json"))
        if not has_runs:
            return {}, []
        old, diffs = {}, ["runs/ holds records but manifest.json is missing or unreadable"]
    else:
        check_manifest(old, store.manifest_path, store_keys=False)  # wrong shape: exit 2
        diffs = binding_differences(old.get("binding"), bound)
    if diffs and not allow_mixed:
        raise ConfigError(
            f"{store.root} was made differently ({'; '.join(diffs)}): not resumed; use "
            "another --out, or --allow-mixed to mix them (recorded in the manifest)"
        )
    return old, diffs


def unchanged_tables(store: Layout, old: dict[str, Any]) -> tuple[Any, Any, dict[str, str]] | None:
    """The tables of the store's last complete session, when they are still what it wrote
    (their sha256 as its manifest records them), as ``(runs, summary, sha256 by file)``;
    None otherwise. For a resume that runs nothing, with the same plan (the binding)."""
    import pandas as pd

    want = old.get("tables")
    if old.get("status") != "complete" or not isinstance(want, dict):
        return None
    paths = {RUNS_TABLE: store.runs_path, SUMMARY_TABLE: store.summary_path}
    if set(want) != set(paths):
        return None
    for name, path in paths.items():
        if not path.is_file() or sha256_file(path) != want[name]:
            return None
    return pd.read_parquet(store.runs_path), pd.read_parquet(store.summary_path), dict(want)
