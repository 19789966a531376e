"""What an optimisation records in ``manifest.json``: versions and command, the spec, the
Optuna study (storage without its password, sampler, seeds), the store's binding and sessions,
and per process its trials, loop time and trials per minute (several processes may share a
store: each reads the manifest and adds itself, under the study's lock)."""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any

import pandas as pd

from carrynet.experiments import optimize_tables as tables
from carrynet.experiments import trials as tr
from carrynet.experiments.evaluate import OptimizeSpec
from carrynet.experiments.executors import describe_executor
from carrynet.experiments.manifest import binding, environment, now, session
from carrynet.store.files import atomic_write_json, read_json
from carrynet.store.writer import StoreWriter

if TYPE_CHECKING:
    from carrynet.experiments.optimize import RunOptions


def store_binding(spec: OptimizeSpec, opts: RunOptions) -> dict[str, Any]:
    """What the store is bound to: the study name and the spec (not how it runs)."""
    options = {"study": "optimize", "study_name": opts.study_name, **spec.to_dict()}
    return binding(options, "")


def verify_seed_start(spec: OptimizeSpec) -> int:
    """The first held-out seed: right after the training seeds."""
    return spec.seed_start + spec.seeds


def start_manifest(
    store: StoreWriter, spec: OptimizeSpec, opts: RunOptions, old: dict[str, Any], mixed: list[str]
) -> dict[str, Any]:
    bound = store_binding(spec, opts)
    prev = read_json(store.manifest_path) or old or {}
    manifest = {
        **environment(opts.command),
        "study": "optimize",
        "started": prev.get("started", now()),
        "finished": None,
        "status": "running",
        "scenario": spec.scenario,
        "seeds": list(range(spec.seed_start, spec.seed_start + spec.seeds)),
        "spec": spec.to_dict(),
        "optuna": _optuna_info(opts),
        "binding": bound,
        "sessions": [*prev.get("sessions", []), session(bound, mixed)],
        "mixed": [*prev.get("mixed", []), *mixed],
        "runs_per_process": prev.get("runs_per_process", []),
    }
    store.write_manifest(manifest)
    return manifest


def _optuna_info(opts: RunOptions) -> dict[str, Any]:
    import optuna

    return {
        "version": optuna.__version__,
        "storage": _mask(opts.storage_url()),
        "study_name": opts.study_name,
        "sampler": opts.sampler,
        "sampler_seed": opts.sampler_seed,
        "trials": opts.trials,
        "batch": opts.batch,
        "verify_seeds": opts.verify_seeds,
        "reference": opts.reference,
    }


def _mask(url: str) -> str:
    """An RDB URL without its password."""
    if "://" in url and "@" in url.split("://", 1)[1]:
        scheme, rest = url.split("://", 1)
        creds, host = rest.rsplit("@", 1)
        return f"{scheme}://{creds.split(':', 1)[0]}:***@{host}"
    return url


def finish_manifest(
    store: StoreWriter,
    manifest: dict[str, Any],
    spec: OptimizeSpec,
    opts: RunOptions,
    trials_df: pd.DataFrame,
    front: pd.DataFrame,
    verify: pd.DataFrame,
    n_eval: int,
    loop_s: float,
    wall_s: float,
) -> dict[str, Any]:
    prev = read_json(store.manifest_path) or manifest
    states = trials_df["state"].value_counts().to_dict() if len(trials_df) else {}
    this = {
        "host": tr.worker()["host"],
        "pid": tr.worker()["pid"],
        "trials_evaluated": n_eval,
        "loop_s": loop_s,
        "wall_s": wall_s,
        "trials_per_min": (60.0 * n_eval / loop_s) if loop_s > 0 and n_eval else math.nan,
        "executor": describe_executor(opts.executor, opts.jobs or os.cpu_count() or 1),
        "finished": now(),
    }
    manifest = {
        **manifest,
        "sessions": prev.get("sessions", manifest["sessions"]),
        "runs_per_process": [*prev.get("runs_per_process", []), this],
        "finished": now(),
        "status": "complete",
        "wall_s": wall_s,
        "trial_states": {str(k): int(v) for k, v in states.items()},
        "n_front": len(front),
        "verify": (
            {
                "seeds": list(
                    range(verify_seed_start(spec), verify_seed_start(spec) + opts.verify_seeds)
                ),
                "reference": opts.reference,
                "finding": tables.summary_line(verify, opts.reference),
            }
            if opts.verify_seeds
            else None
        ),
    }
    atomic_write_json(store.manifest_path, manifest)
    return manifest
