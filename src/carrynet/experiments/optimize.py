"""Co-design optimisation: Optuna trials as cells of the result store (``carrynet optimize``).

A trial is a design (one value per ``--param``) evaluated on the spec's common seeds through an
executor (:func:`carrynet.experiments.evaluate.evaluate`); its objectives are the means of its
cell's summary. The Optuna study, in ``DIR/optuna.db`` or ``--storage``, coordinates every
process on it (:mod:`carrynet.experiments.trials`): each asks its own trials until the study
holds ``trials`` RUNNING or COMPLETE ones. Since a trial's runs are the store's, a killed
optimisation resumes where it stopped (its RUNNING trial is taken back and its verified runs
reused) and a design asked twice is not run twice.

The paper's designs (S0, S1, S2, S2-RR, with the spec's overrides) run on the same seeds
(``references.parquet``); with ``verify_seeds = K`` the front and the reference design run
on K fresh seeds after the training seeds (``verify.parquet``, paired per seed).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
from optuna.exceptions import UpdateFinishedTrialError
from optuna.trial import TrialState

from carrynet.errors import ConfigError
from carrynet.experiments import optimize_tables as tables
from carrynet.experiments import trials as tr
from carrynet.experiments.definitions import Cell, Experiment
from carrynet.experiments.evaluate import (
    PAPER_DESIGNS,
    TRIALS_EXPERIMENT,
    VERIFY_EXPERIMENT,
    CellResult,
    OptimizeSpec,
    cell_attrs,
    evaluate,
    objective_values,
    paper_name,
    trial_name,
)
from carrynet.experiments.executors import describe_executor, make_executor
from carrynet.experiments.manifest import resume_check
from carrynet.experiments.optimize_manifest import (
    finish_manifest,
    start_manifest,
    store_binding,
    verify_seed_start,
)
from carrynet.experiments.options import StudyOptions
from carrynet.experiments.study import PlannedRun, plan
from carrynet.store.files import atomic_write_parquet
from carrynet.store.tables import build_runs_table, build_summary_table
from carrynet.store.writer import StoreWriter

TABLES = ("trials", "pareto", "references", "importances", "verify")


@dataclass
class OptimizeResult:
    """What an optimisation left: its tables and what this process did."""

    out_dir: Path
    trials: pd.DataFrame
    pareto: pd.DataFrame
    references: pd.DataFrame
    verify: pd.DataFrame
    manifest: dict[str, Any]
    n_evaluated: int = 0
    n_failed: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RunOptions:
    """How an optimisation runs (nothing here changes a result): its own settings and the
    study options it shares with every study (``study``:
    :class:`~carrynet.experiments.options.StudyOptions`; its executor, ``jobs``,
    ``allow_mixed`` and ``command`` are read from there)."""

    trials: int
    out_dir: Path
    storage: str | None = None
    study_name: str = "carrynet"
    sampler: str = "tpe"
    sampler_seed: int = 0
    batch: int = 1
    verify_seeds: int = 0
    reference: str = "S2"
    reclaim: bool = False
    study: StudyOptions = field(default_factory=StudyOptions)

    @property
    def executor(self) -> str:
        return self.study.executor

    @property
    def jobs(self) -> int | None:
        return self.study.jobs

    @property
    def allow_mixed(self) -> bool:
        return self.study.allow_mixed

    @property
    def command(self) -> Any:
        return self.study.command

    def storage_url(self) -> str:
        return self.storage or tr.default_storage(self.out_dir)


def check_options(opts: RunOptions) -> None:
    """The numbers and names of ``opts``, before any work (one-line ConfigError)."""
    for name, v, lo in (
        ("--trials", opts.trials, 1),
        ("--batch", opts.batch, 1),
        ("--verify-seeds", opts.verify_seeds, 0),
    ):
        if v < lo:
            raise ConfigError(f"{name} must be at least {lo}, got {v}")
    if opts.verify_seeds == 1:
        raise ConfigError("--verify-seeds must be 0 or at least 2 (a paired interval needs 2)")
    if opts.sampler not in tr.SAMPLERS:
        raise ConfigError(f"--sampler {opts.sampler!r}: choose one of {', '.join(tr.SAMPLERS)}")
    if opts.reference not in PAPER_DESIGNS:
        raise ConfigError(f"--reference {opts.reference!r}: one of {', '.join(PAPER_DESIGNS)}")
    if not opts.study_name.strip():
        raise ConfigError("--study-name: give a name")
    if opts.storage is not None:
        tr.check_storage_url(opts.storage)


def describe_plan(spec: OptimizeSpec, opts: RunOptions) -> list[str]:
    """The plan of an optimisation as lines (``--dry-run``)."""
    r, k = spec.seeds, opts.verify_seeds
    seeds = f"{spec.seed_start}..{spec.seed_start + r - 1}"
    lines = [
        f"optimize {spec.scenario} ({spec.profile}, N={spec.n_robots}"
        f"{', comm-only' if spec.comm_only else ', with the plant'}) -> {opts.out_dir}",
        f"study {opts.study_name!r} in {opts.storage_url()}, sampler {opts.sampler} "
        f"(seed {opts.sampler_seed}), {opts.trials} trials in all, batch {opts.batch}",
        *(f"  param {p.describe()}" for p in spec.params),
        *(f"  objective {o.label()}" for o in spec.objectives),
        *(f"  constraint {c.text()}" for c in spec.constraints),
        *(f"  --set {key}={v}" for key, v in spec.overrides.items()),
        f"seeds {seeds} for every trial and for {', '.join(PAPER_DESIGNS)} (the paper's)",
        f"runs at most: {opts.trials * r} for the trials + {len(PAPER_DESIGNS) * r} for the "
        f"paper's designs"
        + (
            f" + K x (front + 1) = {k} x (F + 1) to verify on seeds "
            f"{spec.seed_start + r}..{spec.seed_start + r + k - 1} against "
            f"{opts.reference}"
            if k
            else ""
        ),
        f"executor {describe_executor(opts.executor, opts.jobs or os.cpu_count() or 1)}",
    ]
    return lines


def open_study(spec: OptimizeSpec, opts: RunOptions) -> Any:
    """Check everything that can be checked without writing (storage, study, store), then
    create the store and open the study. Returns ``(study, store, old manifest, mixed)``."""
    out = Path(opts.out_dir)
    url = opts.storage_url()
    fresh_default = opts.storage is None and not (out / "optuna.db").exists()
    store = StoreWriter(out)
    if not fresh_default:
        storage = tr.open_storage(url)
        tr.check_study(storage, opts.study_name, spec.to_dict(), opts.allow_mixed)
    old, mixed = resume_check(store, store_binding(spec, opts), opts.allow_mixed)
    store.create()
    if fresh_default:  # two processes creating one new database: one at a time
        with tr.study_lock(store.root):
            storage = tr.open_storage(url)
    directions = [o.direction for o in spec.objectives]
    with tr.study_lock(store.root):
        study = tr.load_study(storage, opts.study_name, directions, None, spec.to_dict())
        k = tr.join(study)
    # the k-th process on the study draws its own stream: a resumed or a second process does
    # not propose the first one's designs again; a fresh single process is seeded as given
    constrained = bool(spec.constraints)
    study.sampler = tr.make_sampler(opts.sampler, opts.sampler_seed + k, opts.trials, constrained)
    return study, store, old, mixed


def optimize(
    spec: OptimizeSpec,
    opts: RunOptions,
    *,
    notify: Callable[[str], None] | None = None,
) -> OptimizeResult:
    """Run the optimisation ``spec`` with ``opts`` into ``opts.out_dir``; see the module.
    ``notify`` (default ``opts.study.notify``; else silent) gets one line per trial."""
    say = notify or opts.study.notify or (lambda _m: None)
    check_options(opts)
    tr.quiet_optuna()
    study, store, old, mixed = open_study(spec, opts)
    with tr.study_lock(store.root):
        manifest = start_manifest(store, spec, opts, old, mixed)
    wall0 = time.perf_counter()
    n_eval = n_fail = 0
    ref_cell = paper_name(spec.scenario) if spec.scenario in PAPER_DESIGNS else None
    with make_executor(opts.executor, opts.jobs) as ex:

        def run_cells(cells: list) -> tuple:  # on the study's common seeds, into its store
            return evaluate(cells, spec, store, ex, experiment=TRIALS_EXPERIMENT,
                            seed_start=spec.seed_start, seeds=spec.seeds, notify=say)  # fmt: skip

        refs, _ = run_cells([spec.paper_cell(s, None) for s in PAPER_DESIGNS])
        loop0 = time.perf_counter()
        while n_fail < opts.trials:
            with tr.study_lock(store.root):
                for num in tr.recover_stale(study, opts.reclaim):
                    say(f"carrynet: trial {num} was left running by a stopped process: retried")
                asked = tr.ask_trials(study, spec.params, opts.trials, opts.batch)
            if not asked:
                break
            cells = [spec.design_cell(trial_name(t.number), d, ref_cell) for t, d in asked]
            t0 = time.perf_counter()
            results, _ = run_cells(cells)
            with tr.study_lock(store.root):
                for (trial, design), cell in zip(asked, cells, strict=True):
                    try:
                        ok = _tell(study, trial, results[cell.name], spec, time.perf_counter() - t0)
                    except UpdateFinishedTrialError:  # taken back meanwhile (--reclaim)
                        say(f"carrynet: trial {trial.number} was taken back by another process")
                        continue
                    n_eval += 1
                    n_fail += 0 if ok else 1
                    say(_trial_line(trial.number, design, results[cell.name], spec))
        loop_s = time.perf_counter() - loop0
        trials_df = tables.trials_table(study, spec)
        front = tables.pareto_table(trials_df, spec)
        verify_results: dict[str, CellResult] = {}
        if opts.verify_seeds:
            verify_results = _verify(front, spec, opts, store, ex, say)
    ref_name = paper_name(opts.reference)
    verify = tables.verify_table(front, verify_results, f"verify:{ref_name}", spec)
    out = {
        "trials": trials_df,
        "pareto": front,
        "references": tables.references_table(refs, spec),
        "importances": tables.importances_table(study, spec),
        "verify": verify,
    }
    with tr.study_lock(store.root):
        _write_store_tables(store, spec, trials_df, verify_results, front, opts.reference)
        for name, df in out.items():
            atomic_write_parquet(store.root / f"{name}.parquet", df)
        manifest = finish_manifest(
            store,
            manifest,
            spec,
            opts,
            trials_df,
            front,
            verify,
            n_eval,
            loop_s,
            time.perf_counter() - wall0,
        )
    return OptimizeResult(
        store.root, trials_df, front, out["references"], verify, manifest, n_eval, n_fail
    )


def _tell(study: Any, trial: Any, res: CellResult, spec: OptimizeSpec, wall_s: float) -> bool:
    """Record the trial's cell and tell its objectives (FAIL when the cell failed)."""
    trial.set_user_attr("wall_s", wall_s)
    if res.status != "ok":
        trial.set_user_attr("cell", res.cell)
        trial.set_user_attr("fail_reason", (res.error or "failed")[:500])
        study.tell(trial, state=TrialState.FAIL)
        return False
    for k, v in cell_attrs(res, spec).items():
        trial.set_user_attr(k, v)
    values = objective_values(res, spec.objectives)
    if values is None:
        trial.set_user_attr("fail_reason", "an objective is not finite")
        study.tell(trial, state=TrialState.FAIL)
        return False
    study.tell(trial, values)
    return True


def _trial_line(number: int, design: dict[str, Any], res: CellResult, spec: OptimizeSpec) -> str:
    shown = ", ".join(f"{k.rsplit('.', 1)[-1]}={_fmt(v)}" for k, v in design.items())
    if res.status != "ok":
        return f"carrynet: trial {number} ({shown}) failed: {res.error}"
    vals = ", ".join(f"{o.metric}={_fmt(res.mean(o.metric))}" for o in spec.objectives)
    return f"carrynet: trial {number} ({shown}): {vals} ({res.n_executed} runs)"


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _verify(
    front: pd.DataFrame,
    spec: OptimizeSpec,
    opts: RunOptions,
    store: StoreWriter,
    ex: Any,
    say: Callable[[str], None],
) -> dict[str, CellResult]:
    """The front's designs and the reference on the held-out seeds."""
    cells = [_verify_cell(spec, r, opts.reference) for _, r in front.iterrows()]
    cells.append(_verify_reference(spec, opts.reference))
    say(
        f"carrynet: verifying {len(cells) - 1} front designs against {opts.reference} on "
        f"{opts.verify_seeds} held-out seeds"
    )
    results, _ = evaluate(
        cells,
        spec,
        store,
        ex,
        experiment=VERIFY_EXPERIMENT,
        seed_start=verify_seed_start(spec),
        seeds=opts.verify_seeds,
        notify=say,
    )
    return results


def _verify_cell(spec: OptimizeSpec, row: pd.Series, reference: str) -> Cell:
    design = {p.key: _plain(row[f"{tables.PARAM_PREFIX}{p.key}"]) for p in spec.params}
    return spec.design_cell(f"verify:{row['cell']}", design, f"verify:{paper_name(reference)}")


def _verify_reference(spec: OptimizeSpec, reference: str) -> Cell:
    return Cell(f"verify:{paper_name(reference)}", reference, spec.profile, spec.n_robots)


def _plain(v: Any) -> Any:
    return v.item() if hasattr(v, "item") else v


def _planned(
    spec: OptimizeSpec,
    trials_df: pd.DataFrame,
    front: pd.DataFrame,
    verify: dict[str, CellResult],
    ref: str | None,
    reference: str,
) -> tuple[list, list]:
    """The planned runs and experiments of the store's tables: the complete trials whose
    runs this store holds, the paper's designs and the verification's cells."""
    rows: list[PlannedRun] = []
    cells: list[Cell] = [spec.paper_cell(s, None) for s in PAPER_DESIGNS]
    for _, t in trials_df[trials_df["state"] == "COMPLETE"].iterrows():
        design = {p.key: _plain(t[f"{tables.PARAM_PREFIX}{p.key}"]) for p in spec.params}
        cells.append(spec.design_cell(str(t["cell"]), design, ref))
    exps = [Experiment(TRIALS_EXPERIMENT, "trials and the paper's designs", tuple(cells))]
    vcells = [
        _verify_cell(spec, r, reference)
        for _, r in front.iterrows()
        if f"verify:{r['cell']}" in verify
    ]
    if verify:
        vcells.append(_verify_reference(spec, reference))
        exps.append(Experiment(VERIFY_EXPERIMENT, "the front on held-out seeds", tuple(vcells)))
    for exp in exps:
        start = spec.seed_start if exp.name == TRIALS_EXPERIMENT else verify_seed_start(spec)
        n = spec.seeds if exp.name == TRIALS_EXPERIMENT else _n_verify(verify)
        for c in exp.cells:
            try:
                rows += plan(
                    [Experiment(exp.name, "", (c,))],
                    n,
                    comm_only=spec.comm_only,
                    overrides=spec.overrides,
                    seed_start=start,
                )
            except ConfigError:
                continue
    return rows, exps


def _n_verify(verify: dict[str, CellResult]) -> int:
    return (
        max(
            (max((len(v) for v in r.by_seed.values()), default=0) for r in verify.values()),
            default=1,
        )
        or 1
    )


def _write_store_tables(
    store: StoreWriter,
    spec: OptimizeSpec,
    trials_df: pd.DataFrame,
    verify: dict[str, CellResult],
    front: pd.DataFrame,
    reference: str,
) -> None:
    """``runs.parquet`` and ``summary.parquet`` of the runs this store holds."""
    ref = paper_name(spec.scenario) if spec.scenario in PAPER_DESIGNS else None
    rows, exps = _planned(spec, trials_df, front, verify, ref, reference)
    held = [r for r in rows if store.record_path(r.run_id).is_file()]
    runs = build_runs_table(store, held)
    store.write_tables(runs, build_summary_table(runs, exps))
