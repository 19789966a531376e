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

import contextlib
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from carrynet.api import check_call
from carrynet.experiments.definitions import Experiment, grid_experiment, select_experiments
from carrynet.experiments.executors import Executor, SharedExecutor, execute_run, make_executor
from carrynet.experiments.manifest import (
    RunCounts,
    completed,
    resume_check,
    study_binding,
    study_manifest,
    unchanged_tables,
)
from carrynet.experiments.options import Progress, StudyOptions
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
from carrynet.store.index import compact_entry
from carrynet.store.integrity import Quarantine
from carrynet.store.layout import Layout
from carrynet.store.lock import StoreLock
from carrynet.store.oserrors import store_errors
from carrynet.store.readings import Reading
from carrynet.store.tables import build_runs_table, build_summary_table, row_record
from carrynet.store.writer import StoreWriter, satisfies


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


@contextlib.contextmanager
def _writing(out_dir: str | Path, opts: StudyOptions) -> Iterator[None]:
    """Hold the store's lock (:class:`~carrynet.store.lock.StoreLock`: one writer per store,
    re-entrant) with the holder's command, an OS error said in words with its path; a dry
    run writes nothing and takes no lock."""
    if opts.dry_run:
        yield
        return
    with store_errors(), StoreLock(out_dir, opts.command, opts.notify):
        yield


@dataclass
class _Pending:
    """What a study found in its store: its distinct runs (run id -> configuration), which
    keep their trace, the records that stand (by run id, what their row needs), the runs to
    do, those adopted from another store and the files set aside."""

    unique: dict[str, dict[str, Any]]
    keep: dict[str, bool]
    records: dict[str, dict[str, Any]]
    todo: list[str]
    n_reused: int
    quarantine: Quarantine


def run_study(
    experiments: list[Experiment],
    out_dir: str | Path = "results",
    options: StudyOptions | None = None,
    *,
    overrides: dict[str, Any] | None = None,
    manifest_extra: dict[str, Any] | None = None,
    adopt_from: Layout | None = None,
    pool: Executor | None = None,
    will_adopt: frozenset[str] = frozenset(),
) -> StudyResult:
    """Run ``experiments`` x seeds into the store at ``out_dir`` and write its tables.

    ``options`` (:class:`~carrynet.experiments.options.StudyOptions`; ``comm_only`` None is
    False) say how; ``options.horizon_s`` and ``overrides`` apply under every cell;
    ``manifest_extra``: the study's own entries of the manifest and its binding.

    Runs already complete in the store, whose record and files verify, are skipped
    (``retry_failed`` reruns failed ones); a run whose record or files do not verify is set
    aside in ``quarantine/`` (one line per file to ``notify``, default stderr) and redone.
    Identical configurations run once. A failed run is recorded and the study goes on.

    A store made by another carrynet or MuJoCo version or with other options that change
    results (``manifest.json``'s binding) is refused with a ConfigError naming what differs,
    unless ``allow_mixed``, which records the mix in the manifest's ``sessions`` and
    ``mixed``. ``adopt_from``: another store whose verified runs of this plan are taken (hard
    links, :meth:`StoreWriter.adopt_run`) instead of run again, once the store is checked.
    ``pool``: an executor to run on and leave open (one for every stage of a command,
    :class:`~carrynet.experiments.executors.SharedExecutor`); else one made for this study.
    ``dry_run``: plan and look in the store only (nothing is written or run); the result's
    manifest holds ``plan``, a :class:`~carrynet.experiments.planning.PlanSummary`, and
    ``run_ids``; ``will_adopt``: the run ids a dry run counts as reused (the main study's).
    """
    opts = StudyOptions.of(options).with_comm_only(False)
    check_call("run_study", overrides, opts.comm_only)
    overrides = {**opts.horizon_overrides, **(overrides or {})}
    extra = manifest_extra or {}
    with _writing(out_dir, opts):
        rows = plan(experiments, opts.seeds, comm_only=opts.comm_only, overrides=overrides,
                    seed_start=opts.seed_start)  # fmt: skip
        store = StoreWriter(out_dir)
        bound = study_binding(experiments, opts, overrides, extra, rows)
        old, mixed = resume_check(store, bound, opts.allow_mixed)
        if opts.dry_run:
            return _dry_run(store, experiments, rows, opts, adopt_from, extra, will_adopt)
        pending = _look_in_store(store, rows, opts, adopt_from)
        counts = RunCounts(len(rows), len(pending.unique), len(pending.todo), pending.n_reused)
        manifest = study_manifest(
            experiments, opts, overrides=overrides, extra=extra, counts=counts, bound=bound,
            old=old, mixed=mixed, quarantine=pending.quarantine,
        )  # fmt: skip
        store.write_manifest(manifest)
        wall0 = time.perf_counter()
        label = str(extra.get("study", "runs")).replace(":", " ")
        lost = _run_pending(store, pending, opts, pool, label)
        runs, summary, tables_sha256 = _tables(store, experiments, rows, pending, lost, old,
                                               mixed, bound["plan_sha256"])  # fmt: skip
        manifest = completed(manifest, time.perf_counter() - wall0, runs, tables_sha256)
        store.write_manifest(manifest)
    return StudyResult(store.root, runs, summary, manifest)


def _dry_run(
    store: StoreWriter,
    experiments: list[Experiment],
    rows: list[PlannedRun],
    opts: StudyOptions,
    adopt_from: Layout | None,
    extra: dict[str, Any],
    will_adopt: frozenset[str],
) -> StudyResult:
    """The plan of a study, nothing run or written: the manifest holds ``plan`` (a
    :class:`PlanSummary`) and ``run_ids``."""
    summary = dry_run_summary(store, experiments, rows, opts.comm_only, opts.retry_failed,
                              opts.traces, opts.jobs, adopt_from, extra, will_adopt)  # fmt: skip
    manifest = {"plan": summary, "run_ids": frozenset(r.run_id for r in rows)}
    return StudyResult(store.root, pd.DataFrame(), pd.DataFrame(), manifest)


def _look_in_store(
    store: StoreWriter, rows: list[PlannedRun], opts: StudyOptions, adopt_from: Layout | None
) -> _Pending:
    """Create the store, adopt the runs of ``adopt_from``, check each record once (its files
    hashed; one that does not verify is set aside) and list the runs still to do."""
    store.create()
    store.clean_temp()
    unique: dict[str, dict[str, Any]] = {}
    for r in rows:
        unique.setdefault(r.run_id, r.config)
    n_reused = 0
    if adopt_from is not None:
        n_reused = sum(store.adopt_run(adopt_from, rid) for rid in unique)
    keep = {rid: keeps_trace(opts.traces, cfg, opts.seed_start) for rid, cfg in unique.items()}
    quarantine = Quarantine(store)
    records: dict[str, dict[str, Any]] = {}
    todo = []
    for rid in unique:
        rec = store.verified(rid, quarantine=quarantine, notify=opts.notify)
        if rec is None or not satisfies(rec, retry_failed=opts.retry_failed, need_trace=keep[rid]):
            todo.append(rid)
        else:
            records[rid] = row_record(rec)  # what its row needs, not the whole record
    return _Pending(unique, keep, records, todo, n_reused, quarantine)


def _run_pending(
    store: StoreWriter,
    pending: _Pending,
    opts: StudyOptions,
    pool: Executor | None,
    label: str,
) -> dict[str, str]:
    """Run the runs still to do on ``pool`` (else on an executor made for them); returns the
    error of each run that left no record, by run id."""
    tasks = {
        rid: (pending.unique[rid], opts.comm_only, str(store.root), opts.plugins, pending.keep[rid])
        for rid in pending.todo
    }
    done: dict[str, dict[str, Any]] = {}  # the workers' index entries, by run id
    lost = _execute(tasks, pool or opts.executor, opts.jobs, opts.progress, len(pending.unique),
                    label, pending.n_reused, done)  # fmt: skip
    store.clean_temp()  # a worker killed while writing (Dask reran its task) left one
    pending.records.update((rid, row_record(r)) for rid, r in store.index_results(done).items())
    return lost


def _tables(
    store: StoreWriter,
    experiments: list[Experiment],
    rows: list[PlannedRun],
    pending: _Pending,
    lost: dict[str, str],
    old: dict[str, Any],
    mixed: bool,
    plan_sha256: str,
) -> tuple[pd.DataFrame, pd.DataFrame, dict[str, str]]:
    """``(runs, summary, sha256 by file)``: the tables built from the records and written (the
    summary updated for the runs run again or checked again, the last complete session's rows
    kept for the others); those of the last session when nothing ran and nothing changed."""
    changed = pending.todo or pending.quarantine.moved or pending.n_reused
    tables = None if changed else unchanged_tables(store, old)
    if tables is not None:
        return tables
    runs = build_runs_table(store, rows, lost, pending.records)
    base = None if mixed or pending.n_reused else store.previous_summary(old, plan_sha256)
    summary = build_summary_table(runs, experiments, previous=base,
                                  changed={*pending.todo, *store.rechecked})  # fmt: skip
    return runs, summary, store.write_tables(runs, summary)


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
    index entry of every other (``{"index": entry}``, its keys shared:
    :func:`~carrynet.store.index.compact_entry`), by run id."""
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
                        if done is not None:  # its index entry only, keys shared
                            done[run_ids[i]] = {"index": compact_entry(res.get("index"))}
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
    out_dir: str | Path,
    opts: StudyOptions,
    *,
    manifest_extra: dict[str, Any] | None = None,
    **stage: Any,
) -> StudyResult:
    """:func:`run_study` for :func:`reproduce`, :func:`sweep` and :func:`run_named_study`:
    the study's name and ``opts.horizon_s`` recorded in the manifest; ``stage``: the
    keywords of :func:`run_study` that differ between the stages of one command."""
    extra = {"study": study, "horizon_s": opts.horizon_s, **(manifest_extra or {})}
    return run_study(experiments, out_dir, opts, manifest_extra=extra, **stage)


def reproduce(
    out_dir: str | Path = "results",
    options: StudyOptions | None = None,
    *,
    only: list[str] | None = None,
    with_readings: bool = True,
    reading_list: tuple[Reading, ...] | None = None,
    **fields: Any,
) -> StudyResult:
    """Run the paper's experiments (all, or those in ``only``) for seeds ``S..S+R-1``, then
    the override readings (``with_readings``; :func:`run_readings`).

    >>> res = reproduce("results", seeds=2, comm_only=True, only=["main"])  # doctest: +SKIP
    >>> res.summary.query("metric == 'J_combined'")  # doctest: +SKIP

    ``options`` and ``fields`` (its fields as keywords, which replace its values): a
    :class:`~carrynet.experiments.options.StudyOptions`; ``S = seed_start``, ``R = seeds``;
    ``horizon_s`` shortens the mission (``mission.n_segments = horizon_s / 10``).
    ``reading_list``: the readings to consider (default: the registered ones,
    :func:`carrynet.store.readings.readings`). The report is built separately, from the
    store: ``carrynet.report.build.build_report(res.out_dir)``. ``dry_run``: the plan of the
    study and of each reading, nothing run (:func:`run_study`).
    """
    opts = StudyOptions.of(options, **fields).with_comm_only(False)
    # the lock is held over the readings' sub-stores too; one executor (one Dask cluster)
    # for the study and its readings, started when needed
    with _writing(out_dir, opts), SharedExecutor(opts.executor, opts.jobs) as pool:
        experiments = select_experiments(only)
        res = _named_study("reproduce", experiments, out_dir, opts, pool=pool)
        if with_readings:
            main_ids = res.manifest.get("run_ids", frozenset()) if opts.dry_run else frozenset()
            res.readings = run_readings(res.out_dir, experiments, opts, reading_list=reading_list,
                                        pool=pool, will_adopt=main_ids)  # fmt: skip
    return res


def run_readings(
    root: str | Path,
    experiments: list[Experiment],
    options: StudyOptions,
    *,
    reading_list: tuple[Reading, ...] | None = None,
    **stage: Any,
) -> dict[str, StudyResult]:
    """Run each override reading's sub-study (:func:`carrynet.experiments.readings.plans`)
    with the same ``options``. A run that the main store at ``root`` already holds (a cell
    the reading leaves unchanged) is taken from it, not run again. The reading's own runs
    keep no full trace (``traces="none"``: the claims need the tables only). ``stage``: the
    keywords of :func:`run_study` (``pool``, ``will_adopt``). Returns the sub-studies by
    reading name."""
    main = Layout(root)
    opts = options.replace(traces="none")
    return {
        plan.name: _named_study(
            f"reading:{plan.name}",
            plan.experiments,
            plan.out_dir,
            opts,
            manifest_extra=plan.manifest_extra,
            adopt_from=main,
            **stage,
        )
        for plan in reading_plans(main.root, experiments, reading_list)
    }


def sweep(
    scenario: str,
    grid: dict[str, list[Any]],
    options: StudyOptions | None = None,
    *,
    profile: str | None = None,
    n_robots: int | None = None,
    out_dir: str | Path = "sweep",
    overrides: dict[str, Any] | None = None,
    **fields: Any,
) -> StudyResult:
    """Full cartesian ``grid`` (dotted key -> values) over ``scenario``, experiment "sweep";
    ``overrides`` apply to every cell, under the grid values; ``options`` and ``fields`` as
    for :func:`reproduce`.

    >>> sweep("S2", {"sampling.params.kp": [0.6, 1.2], "channel.p_loss": [0.02, 0.1]},
    ...       seeds=3, comm_only=True)  # doctest: +SKIP
    """
    opts = StudyOptions.of(options, **fields).with_comm_only(False)
    profile, n_robots = profile or "nominal", n_robots or 4
    exp = grid_experiment(
        scenario, grid, profile=profile, n_robots=n_robots, base_overrides=overrides
    )
    extra = {
        "grid": {k: list(v) for k, v in grid.items()},
        "scenario": scenario,
        "profile": profile,
        "n_robots": n_robots,
    }
    return _named_study("sweep", [exp], out_dir, opts, manifest_extra=extra)


def run_named_study(
    name: str,
    out_dir: str | Path | None = None,
    options: StudyOptions | None = None,
    **fields: Any,
) -> StudyResult:
    """Run the study ``name`` of :mod:`carrynet.experiments.studies` (``carrynet study``) into
    ``out_dir`` (default ``study_<name>``); ``options`` and ``fields`` as for
    :func:`reproduce`. ``comm_only`` None is the study's own choice (the plant runs only for
    the studies that measure it)."""
    st = get_study(name)
    opts = StudyOptions.of(options, **fields).with_comm_only(not st.plant)
    return _named_study(f"study:{name}", st.experiments(), out_dir or f"study_{name}", opts)
