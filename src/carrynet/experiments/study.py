"""A study: experiments x seeds -> runs through an executor -> the result store's tables.

:func:`reproduce` runs the paper's experiment set (:mod:`carrynet.experiments.definitions`),
:func:`sweep` a cartesian grid over one scenario; both return a :class:`StudyResult` with
``runs`` (one row per (experiment, cell, seed)) and ``summary`` (tidy statistics) and leave
the store described in :mod:`carrynet.store.layout` in ``out_dir``. A study never builds the
report: that reads the store afterwards (``carrynet.report.build.build_report``).

Resume: a run whose record ``runs/<run_id>.json`` is complete and verifies (with its files,
:mod:`carrynet.store.integrity`) is not run again, so rerunning an interrupted command finishes
the rest; a run that does not verify is set aside in ``quarantine/`` and redone;
each record is checked once and indexed (:mod:`carrynet.store.index`), and the summary is
updated for the runs run again. A store is bound
to what made it (the manifest's ``binding``): resuming it with another carrynet or MuJoCo
version or other options is refused unless ``allow_mixed``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import pandas as pd

from carrynet.api import check_call
from carrynet.experiments.definitions import (
    DEFAULT_SEEDS,
    Experiment,
    grid_experiment,
    select_experiments,
)
from carrynet.experiments.executors import (
    Executor,
    SharedExecutor,
    describe_executor,
    execute_run,
    make_executor,
)
from carrynet.experiments.manifest import (
    binding,
    describe_experiments,
    describe_scenarios,
    environment,
    now,
    plan_sha256,
    resume_check,
    session,
    unchanged_tables,
)
from carrynet.experiments.planning import (  # noqa: F401  (re-exported: imported from here)
    TRACE_POLICIES,
    PlannedRun,
    PlanSummary,
    dry_run_summary,
    horizon_overrides,
    keeps_trace,
    plan,
    seed_configs,
)
from carrynet.experiments.readings import plans as reading_plans
from carrynet.experiments.studies import get_study
from carrynet.plugins import identities as plugin_identities
from carrynet.store.integrity import Quarantine
from carrynet.store.layout import Layout
from carrynet.store.lock import locked_store
from carrynet.store.readings import Reading
from carrynet.store.tables import build_runs_table, build_summary_table, row_record
from carrynet.store.writer import StoreWriter, satisfies


class Progress(Protocol):
    """What a study reports while it runs (the CLI draws a rich progress bar)."""

    def start(self, total: int, already_done: int, *, label: str = "runs", reused: int = 0
              ) -> None: ...  # fmt: skip

    def advance(self, ok: bool) -> None: ...

    def stop(self) -> None: ...


@dataclass
class StudyResult:
    """The tables of a finished study and where they are."""

    out_dir: Path
    runs: pd.DataFrame
    summary: pd.DataFrame
    manifest: dict[str, Any]
    #: the sub-studies of the override readings (``reproduce``), by reading name
    readings: dict[str, StudyResult] = field(default_factory=dict)

    @property
    def n_failed(self) -> int:
        """Rows with status failed (of this study; each reading's are its own)."""
        return int((self.runs["status"] != "ok").sum()) if len(self.runs) else 0


@locked_store("out_dir")  # one writer per store (carrynet.store.lock)
def run_study(
    experiments: list[Experiment],
    *,
    seeds: int = DEFAULT_SEEDS,
    out_dir: str | Path = "results",
    executor: str = "local",
    jobs: int | None = None,
    comm_only: bool = False,
    overrides: dict[str, Any] | None = None,
    retry_failed: bool = False,
    progress: Progress | None = None,
    command: list[str] | dict[str, Any] | None = None,
    manifest_extra: dict[str, Any] | None = None,
    plugins: tuple[str, ...] = (),
    traces: str = "first",
    allow_mixed: bool = False,
    notify: Callable[[str], None] | None = None,
    adopt_from: Layout | None = None,
    pool: Executor | None = None,
    dry_run: bool = False,
    will_adopt: frozenset[str] = frozenset(),
    seed_start: int = 0,
) -> StudyResult:
    """Run ``experiments`` x seeds into the store at ``out_dir`` and write its tables.

    ``traces``: which runs keep their full 10 ms trace — ``"all"``, ``"first"`` (seed
    ``seed_start`` of each configuration, the default: what the report draws single runs
    from) or ``"none"``. Every run keeps its packet log and its binned series (the figures').

    Runs already complete in the store, whose record and files verify, are skipped
    (``retry_failed`` reruns failed ones); a run whose record or files do not verify is set
    aside in ``quarantine/`` (one line per file to ``notify``, default stderr) and redone.
    Identical configurations run once. A failed run is recorded and the study goes on.

    A store made by another carrynet or MuJoCo version or with other options that change
    results (``manifest.json``'s binding) is refused with a ConfigError naming what differs,
    unless ``allow_mixed``, which records the mix in the manifest's ``sessions`` and
    ``mixed``. ``plugins`` (modules or files, :mod:`carrynet.plugins`) are loaded in every
    worker before its runs; load them in this process first, so that the configurations
    resolve. ``adopt_from``: another store whose verified runs of this plan are taken (hard
    links, :meth:`StoreWriter.adopt_run`) instead of run again, once the store is checked.
    ``pool``: an executor to run on and leave open (one for every stage of a command,
    :class:`~carrynet.experiments.executors.SharedExecutor`); else one made for this study.
    ``dry_run``: plan and look in the store only (nothing is written or run); the result's
    manifest holds ``plan``, a :class:`~carrynet.experiments.planning.PlanSummary`, and
    ``run_ids``; ``will_adopt``: the run ids a dry run counts as reused (the main study's).
    """
    check_call("run_study", overrides, comm_only)
    keeps_trace(traces, {})  # an unknown policy is refused before anything is written
    rows = plan(experiments, seeds, comm_only=comm_only, overrides=overrides,
                seed_start=seed_start)  # fmt: skip
    store = StoreWriter(out_dir)
    bound = binding(
        {
            "experiments": sorted(e.name for e in experiments),
            "seeds": seeds,
            **({"seed_start": seed_start} if seed_start else {}),  # old stores' binding stays
            "comm_only": comm_only,
            "overrides": overrides or {},
            "plugins": plugin_identities(plugins),  # their content, not their paths
            **(manifest_extra or {}),
        },
        plan_sha256(rows),
    )
    old, mixed = resume_check(store, bound, allow_mixed)
    if dry_run:
        summary = dry_run_summary(store, experiments, rows, comm_only, retry_failed, traces,
                                  jobs, adopt_from, manifest_extra, will_adopt)  # fmt: skip
        ids = frozenset(r.run_id for r in rows)
        return StudyResult(store.root, pd.DataFrame(), pd.DataFrame(),
                           {"plan": summary, "run_ids": ids})  # fmt: skip
    store.create()
    store.clean_temp()
    unique: dict[str, dict[str, Any]] = {}
    for r in rows:
        unique.setdefault(r.run_id, r.config)
    n_reused = 0
    if adopt_from is not None:
        n_reused = sum(store.adopt_run(adopt_from, rid) for rid in unique)
    keep = {rid: keeps_trace(traces, cfg, seed_start) for rid, cfg in unique.items()}
    quarantine = Quarantine(store)
    # each record is checked once, here (its files hashed); the tables take them as they are
    records: dict[str, dict[str, Any]] = {}
    todo = []
    for rid in unique:
        rec = store.verified(rid, quarantine=quarantine, notify=notify)
        if rec is None or not satisfies(rec, retry_failed=retry_failed, need_trace=keep[rid]):
            todo.append(rid)
        else:
            records[rid] = row_record(rec)  # what its row needs, not the whole record
    jobs_n = jobs or os.cpu_count() or 1
    manifest = {
        **environment(command),
        "started": now(),
        "finished": None,
        "status": "running",
        "seeds": list(range(seed_start, seed_start + seeds)),
        "executor": describe_executor(executor, jobs_n),
        "jobs": jobs_n,
        "comm_only": comm_only,
        "overrides": overrides or {},
        "plugins": list(plugins),
        "traces": traces,
        **_counts(experiments, rows, len(unique), len(todo)),
        "n_reused": n_reused,
        **(manifest_extra or {}),
        "binding": bound,
        "sessions": [*old.get("sessions", []), session(bound, mixed)],
        "mixed": [*old.get("mixed", []), *mixed],
        "quarantined": {
            "dir": quarantine.dir.relative_to(store.root).as_posix() if quarantine.dir else None,
            "files": [m["path"] for m in quarantine.moved],
        },
    }
    store.write_manifest(manifest)
    wall0 = time.perf_counter()
    tasks = {
        rid: (unique[rid], comm_only, str(store.root), tuple(plugins), keep[rid]) for rid in todo
    }
    label = str((manifest_extra or {}).get("study", "runs")).replace(":", " ")
    done: dict[str, dict[str, Any]] = {}  # the workers' results, with their index entries
    lost = _execute(tasks, pool or executor, jobs, progress, len(unique), label, n_reused, done)
    store.clean_temp()  # a worker killed while writing (Dask reran its task) left one
    records.update((rid, row_record(r)) for rid, r in store.index_results(done).items())
    tables = None if todo or quarantine.moved or n_reused else unchanged_tables(store, old)
    if tables is None:
        runs = build_runs_table(store, rows, lost, records)
        base = None if mixed or n_reused else store.previous_summary(old, bound["plan_sha256"])
        summary = build_summary_table(runs, experiments, previous=base,
                                      changed={*todo, *store.rechecked})  # fmt: skip
        tables_sha256 = store.write_tables(runs, summary)
    else:  # nothing ran and nothing changed: the tables written last time stand
        runs, summary, tables_sha256 = tables
    manifest.update(
        finished=now(),
        status="complete",
        wall_s=time.perf_counter() - wall0,
        n_failed=int((runs["status"] != "ok").sum()),
        tables=tables_sha256,
    )
    store.write_manifest(manifest)
    return StudyResult(store.root, runs, summary, manifest)


def _counts(experiments: list[Experiment], rows: list, n_unique: int, n_todo: int) -> dict:
    """The manifest's description of the experiments and its run counts."""
    return {
        "experiments": describe_experiments(experiments),
        "scenarios": describe_scenarios(experiments),
        "n_rows": len(rows),
        "n_unique_runs": n_unique,
        "n_resumed": n_unique - n_todo,  # already in the store, or reused (n_reused of them)
        "n_executed": n_todo,
    }


def _execute(
    tasks: dict[str, tuple[dict[str, Any], bool, str, tuple[str, ...], bool]],
    executor: str | Executor,
    jobs: int | None,
    progress: Progress | None,
    n_unique: int,
    label: str = "runs",
    reused: int = 0,
    done: dict[str, dict[str, Any]] | None = None,
) -> dict[str, str]:
    """Run ``tasks`` (run id -> :func:`execute_run` arguments) on the executor (an open one,
    left open, or the spec of one made and closed here); returns the error of each run that
    left no record (its worker died or the store failed), by run id; ``done`` receives the
    result of every other, by run id."""
    lost: dict[str, str] = {}
    run_ids = list(tasks)
    if progress is not None:
        progress.start(n_unique, n_unique - len(tasks), label=label, reused=reused)
    try:
        if tasks:
            own = isinstance(executor, str)
            ex = make_executor(executor, jobs) if own else executor
            try:
                for i, res in ex.run(execute_run, list(tasks.values())):
                    if isinstance(res, BaseException):
                        # no record: a rerun retries it
                        lost[run_ids[i]] = f"{type(res).__name__}: {res}".splitlines()[0]
                        ok = False
                    else:
                        ok = res["status"] == "ok"
                        if done is not None:
                            done[run_ids[i]] = res
                    if progress is not None:
                        progress.advance(ok)
            finally:
                if own:
                    ex.close()
    finally:
        if progress is not None:
            progress.stop()
    return lost


def _named_study(
    study: str,
    experiments: list[Experiment],
    *,
    horizon_s: float | None,
    manifest_extra: dict[str, Any] | None = None,
    **options: Any,
) -> StudyResult:
    """:func:`run_study` for :func:`reproduce` and :func:`sweep`: the mission shortened to
    ``horizon_s``, the study's name and ``horizon_s`` recorded in the manifest."""
    return run_study(
        experiments,
        overrides=horizon_overrides(horizon_s),
        manifest_extra={"study": study, "horizon_s": horizon_s, **(manifest_extra or {})},
        **options,
    )


@locked_store("out_dir")  # held over the readings' sub-stores too
def reproduce(
    out_dir: str | Path = "results",
    *,
    seeds: int = DEFAULT_SEEDS,
    executor: str = "local",
    jobs: int | None = None,
    comm_only: bool = False,
    only: list[str] | None = None,
    horizon_s: float | None = None,
    retry_failed: bool = False,
    progress: Progress | None = None,
    command: list[str] | dict[str, Any] | None = None,
    plugins: tuple[str, ...] = (),
    traces: str = "first",
    allow_mixed: bool = False,
    notify: Callable[[str], None] | None = None,
    with_readings: bool = True,
    reading_list: tuple[Reading, ...] | None = None,
    dry_run: bool = False,
    seed_start: int = 0,
) -> StudyResult:
    """Run the paper's experiments (all, or those in ``only``) for seeds ``S..S+R-1``, then
    the override readings (``with_readings``; :func:`run_readings`).

    >>> res = reproduce("results", seeds=2, comm_only=True, only=["main"])  # doctest: +SKIP
    >>> res.summary.query("metric == 'J_combined'")  # doctest: +SKIP

    ``S = seed_start``, ``R = seeds``; ``horizon_s`` shortens the mission (``mission.n_segments
    = horizon_s / 10``). ``reading_list``: the readings to consider (default: the registered
    ones, :func:`carrynet.store.readings.readings`). The report is built separately, from the
    store: ``carrynet.report.build.build_report(res.out_dir)``. ``dry_run``: the plan of the
    study and of each reading, nothing run (:func:`run_study`).
    """
    experiments = select_experiments(only)
    options: dict[str, Any] = {
        "seeds": seeds, "executor": executor, "jobs": jobs, "comm_only": comm_only,
        "retry_failed": retry_failed, "progress": progress, "command": command,
        "plugins": plugins, "traces": traces, "allow_mixed": allow_mixed, "notify": notify,
        "dry_run": dry_run, "seed_start": seed_start,
    }  # fmt: skip
    # one executor (one Dask cluster) for the study and its readings, started when needed
    with SharedExecutor(executor, jobs) as pool:
        res = _named_study(
            "reproduce", experiments, horizon_s=horizon_s, out_dir=out_dir, pool=pool, **options
        )
        if with_readings:
            main_ids = res.manifest.get("run_ids", frozenset()) if dry_run else frozenset()
            res.readings = run_readings(
                res.out_dir, experiments, horizon_s=horizon_s, reading_list=reading_list,
                pool=pool, will_adopt=main_ids, **options,
            )  # fmt: skip
    return res


def run_readings(
    root: str | Path,
    experiments: list[Experiment],
    *,
    horizon_s: float | None,
    reading_list: tuple[Reading, ...] | None = None,
    **options: Any,
) -> dict[str, StudyResult]:
    """Run each override reading's sub-study (:func:`carrynet.experiments.readings.plans`)
    with the same seeds. A run that the main store at ``root`` already holds (a cell the
    reading leaves unchanged) is taken from it, not run again. The reading's own runs keep no
    full trace (``traces="none"``: the claims need the tables only). Returns the sub-studies
    by reading name."""
    main = Layout(root)
    options = {**options, "traces": "none"}
    return {
        plan.name: _named_study(
            f"reading:{plan.name}",
            plan.experiments,
            horizon_s=horizon_s,
            out_dir=plan.out_dir,
            manifest_extra=plan.manifest_extra,
            adopt_from=main,
            **options,
        )
        for plan in reading_plans(main.root, experiments, reading_list)
    }


def sweep(
    scenario: str,
    grid: dict[str, list[Any]],
    *,
    seeds: int = DEFAULT_SEEDS,
    profile: str | None = None,
    n_robots: int | None = None,
    out_dir: str | Path = "sweep",
    executor: str = "local",
    jobs: int | None = None,
    comm_only: bool = False,
    horizon_s: float | None = None,
    overrides: dict[str, Any] | None = None,
    retry_failed: bool = False,
    progress: Progress | None = None,
    command: list[str] | dict[str, Any] | None = None,
    plugins: tuple[str, ...] = (),
    traces: str = "first",
    allow_mixed: bool = False,
    notify: Callable[[str], None] | None = None,
    dry_run: bool = False,
    seed_start: int = 0,
) -> StudyResult:
    """Full cartesian ``grid`` (dotted key -> values) over ``scenario``, experiment "sweep";
    ``overrides`` apply to every cell, under the grid values.

    >>> sweep("S2", {"sampling.params.kp": [0.6, 1.2], "channel.p_loss": [0.02, 0.1]},
    ...       seeds=3, comm_only=True)  # doctest: +SKIP
    """
    profile, n_robots = profile or "nominal", n_robots or 4
    exp = grid_experiment(
        scenario, grid, profile=profile, n_robots=n_robots, base_overrides=overrides
    )
    return _named_study(
        "sweep",
        [exp],
        horizon_s=horizon_s,
        manifest_extra={
            "grid": {k: list(v) for k, v in grid.items()},
            "scenario": scenario,
            "profile": profile,
            "n_robots": n_robots,
        },
        seeds=seeds, seed_start=seed_start, out_dir=out_dir, executor=executor, jobs=jobs,
        comm_only=comm_only, retry_failed=retry_failed, progress=progress, command=command,
        plugins=plugins, traces=traces, allow_mixed=allow_mixed, notify=notify,
        dry_run=dry_run,
    )  # fmt: skip


def run_named_study(
    name: str,
    out_dir: str | Path | None = None,
    *,
    seeds: int = DEFAULT_SEEDS,
    executor: str = "local",
    jobs: int | None = None,
    comm_only: bool | None = None,
    horizon_s: float | None = None,
    retry_failed: bool = False,
    progress: Progress | None = None,
    command: list[str] | dict[str, Any] | None = None,
    plugins: tuple[str, ...] = (),
    traces: str = "first",
    allow_mixed: bool = False,
    notify: Callable[[str], None] | None = None,
    dry_run: bool = False,
) -> StudyResult:
    """Run the study ``name`` of :mod:`carrynet.experiments.studies` (``carrynet study``) into
    ``out_dir`` (default ``study_<name>``). ``comm_only`` defaults to the study's own choice
    (the plant runs only for the studies that measure it)."""
    st = get_study(name)
    return _named_study(
        f"study:{name}",
        st.experiments(),
        horizon_s=horizon_s,
        seeds=seeds,
        out_dir=out_dir or f"study_{name}",
        executor=executor,
        jobs=jobs,
        comm_only=(not st.plant) if comm_only is None else comm_only,
        retry_failed=retry_failed,
        progress=progress,
        command=command,
        plugins=plugins,
        traces=traces,
        allow_mixed=allow_mixed,
        notify=notify,
        dry_run=dry_run,
    )
