"""``carrynet reproduce`` and ``carrynet sweep``: thin commands over
:mod:`carrynet.experiments.study`; ``reproduce`` then builds the report of the store with
:func:`carrynet.report.build.build_report`.

Exit status: 0 when every run succeeded, 1 when a run failed (after writing everything),
2 for a usage or configuration mistake. Progress (runs done, failed, ETA) goes to stderr.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console

from carrynet.cli.common import (
    CommOnlyOpt,
    PluginOpt,
    check_output_dir,
    decimal_int,
    err,
    fail,
    finite_float,
    parse_sets,
    say,
)
from carrynet.cli.study_options import study_options
from carrynet.errors import ConfigError
from carrynet.experiments.definitions import DEFAULT_SEEDS, EXPERIMENT_NAMES
from carrynet.experiments.studies import STUDIES, get_study
from carrynet.userinput import parse_value

if TYPE_CHECKING:
    from carrynet.experiments.study import StudyResult

SeedsOpt = Annotated[
    int,
    typer.Option(
        "--seeds",
        "-R",
        help="Seeds per cell: S..S+R-1, S = --seed-start (shared by all cells: paired "
        "differences).",
        parser=decimal_int,
    ),
]
SeedStartOpt = Annotated[
    int,
    typer.Option(
        "--seed-start",
        help="First seed S: the seeds are S..S+R-1 (held-out seeds: S beyond the seeds a "
        "design was tuned on).",
        parser=decimal_int,
    ),
]
ExecutorOpt = Annotated[
    str,
    typer.Option(
        "--executor",
        "-e",
        help="local (process pool), "
        "dask (a LocalCluster) or dask://HOST:PORT "
        "(a running scheduler).",
    ),
]
JobsOpt = Annotated[
    int | None,
    typer.Option(
        "--jobs",
        "-j",
        help="Worker processes, at least 1 (default: all cores).",
        parser=decimal_int,
    ),
]
HorizonOpt = Annotated[
    float | None,
    typer.Option(
        "--horizon-s",
        help="Shorten the mission to T seconds (a multiple of 10) for quick checks.",
        parser=finite_float,
    ),
]
RetryOpt = Annotated[
    bool, typer.Option("--retry-failed", help="Run again the runs whose record says failed.")
]
MixedOpt = Annotated[
    bool,
    typer.Option(
        "--allow-mixed",
        help="Resume a store made by another carrynet or MuJoCo version or with other options "
        "(refused otherwise); the mix is recorded in manifest.json.",
    ),
]


class RichProgress:
    """A rich progress bar on stderr: runs done / total, failed, elapsed, ETA."""

    def __init__(self, console: Console):
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.console = console
        self.failed = 0
        self.bar = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("failed {task.fields[failed]}"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=console,
            transient=False,
        )
        self.task = None

    def start(self, total: int, already_done: int, *, label: str = "runs", reused: int = 0
              ) -> None:  # fmt: skip
        """A bar named ``label`` (the study, or ``reading <name>``); one line first when some
        runs are done: ``reused`` of them taken from the main store, the rest resumed."""
        self.failed = 0
        resumed = already_done - reused
        if already_done:
            parts = [f"{resumed} already in the store"] if resumed else []
            parts += [f"{reused} reused from the main store"] if reused else []
            self.console.print(
                f"carrynet: {label}: {already_done} of {total} runs done ({', '.join(parts)})",
                markup=False,
            )
        if self.task is not None:  # the last stage's bar was printed when it stopped
            self.bar.remove_task(self.task)
        self.bar.start()
        self.task = self.bar.add_task(label, total=total, completed=already_done, failed=0)

    def advance(self, ok: bool) -> None:
        self.failed += 0 if ok else 1
        self.bar.update(self.task, advance=1, failed=self.failed)

    def stop(self) -> None:
        self.bar.stop()


def _stage_counts(res: StudyResult) -> dict[str, int]:
    """One stage's distinct runs: run now, already in the store, reused from the main store
    (a reading's cells that the main study has), failed."""
    m = res.manifest
    reused = int(m.get("n_reused", 0))
    return {
        "runs": int(m["n_unique_runs"]),
        "ran": int(m["n_executed"]),
        "kept": int(m["n_resumed"]) - reused,
        "reused": reused,
        "failed": res.n_failed,
    }


def _counts_text(c: dict[str, int]) -> str:
    parts = [f"{c['ran']} run now"]
    if c["kept"]:
        parts.append(f"{c['kept']} already in the store")
    if c["reused"]:
        parts.append(f"{c['reused']} reused from the main store")
    return f"{c['runs']} runs ({', '.join(parts)}), {c['failed']} failed"


def closing_lines(res: StudyResult, wall_s: float, report: Path | None) -> list[str]:
    """What a study command says last: per stage (the study, then each reading) its runs
    done now, already in the store, reused and failed; the totals when there are readings;
    then the wall time and the path of report.html (of the store without a report)."""
    name = str(res.manifest.get("study", "study")).replace(":", " ")
    stages = [(name, res), *((f"reading {n}", r) for n, r in res.readings.items())]
    lines, total = [], dict.fromkeys(("runs", "ran", "kept", "reused", "failed"), 0)
    for label, r in stages:
        c = _stage_counts(r)
        total = {k: total[k] + c[k] for k in total}
        lines.append(f"carrynet: {label}: {_counts_text(c)}")
    if len(stages) > 1:
        lines.append(f"carrynet: in all: {_counts_text(total)}")
    where = f"report {report}" if report is not None else f"results in {res.out_dir}"
    lines.append(f"carrynet: done in {wall_s:.1f} s; {where}")
    return lines


def _finish(res: StudyResult, wall0: float, report: Path | None = None) -> None:
    for line in closing_lines(res, time.perf_counter() - wall0, report):
        say(line)
    if report is not None:
        typer.echo(str(report))  # stdout: the one thing to open next
    bad = [r for r in (res, *res.readings.values()) if r.n_failed]
    if bad:
        failed = bad[0].runs[bad[0].runs["status"] != "ok"]
        first = failed.iloc[0]
        fail(
            f"carrynet: run failed: {first['experiment']} {first['cell']} seed "
            f"{first['seed']}: {first['error']} (see {bad[0].out_dir}/runs.parquet for all "
            f"{len(failed)})"
        )


def write_report(out_dir: Path) -> Path:
    """Build the report of the store in ``out_dir`` and return the path of its report.html;
    a failure is one line and exit 1 (the study's results are written by then)."""
    from carrynet.report.build import build_report

    try:
        return Path(build_report(out_dir))
    except Exception as exc:  # noqa: BLE001 - the results are written; say so in one line
        fail(f"carrynet: report failed: {type(exc).__name__}: {exc}")


def _run(
    ctx: typer.Context,
    study: Callable[..., StudyResult],
    *args: Any,
    out: Path,
    with_report: bool = False,
    **kwargs: Any,
) -> None:
    """``study(*args, options, **kwargs)`` with the command's study options, built once
    (:func:`~carrynet.cli.study_options.study_options`: the shared options read from
    ``ctx``), a progress bar on stderr and the command recorded in the manifest; then the
    report when ``with_report`` and the closing line (exit 1 when a run failed). The
    executor, ``--jobs`` and the result directory ``out`` are checked first: a mistake there
    is refused before anything is created."""
    wall0 = time.perf_counter()
    progress = None if ctx.params.get("dry_run") else RichProgress(err)
    options = study_options(ctx, progress=progress, notify=say)
    check_output_dir(out, "--out")
    res = study(*args, options, **kwargs)
    if options.dry_run:
        for r in (res, *res.readings.values()):
            typer.echo(r.manifest["plan"].line())
        return
    report = write_report(res.out_dir) if with_report else None
    _finish(res, wall0, report)


DryRunOpt = Annotated[
    bool,
    typer.Option(
        "--dry-run",
        help="Print the plan (cells, runs, those already done, an estimate of the time) "
        "and stop: nothing is run or written.",
    ),
]
NoReportOpt = Annotated[
    bool, typer.Option("--no-report", help="Do not build the report at the end.")
]
TracesOpt = Annotated[
    str,
    typer.Option(
        "--traces",
        help="Which runs keep their full 10 ms trace: all, first (seed 0 of each "
        "configuration; the report needs no more) or none. Every run keeps its packet log "
        "and a 0.1 s series.",
    ),
]


def parse_grid(items: list[str] | None) -> dict[str, list[Any]]:
    """``["sampling.params.kp=0.6,1.2", "channel.p_loss=0.02"]`` -> ``{key: [values]}``; each value
    is read like ``--set`` (TOML value, else a bare string)."""
    grid: dict[str, list[Any]] = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"--grid expects key=v1,v2,..., got {item!r}")
        key, raw = item.split("=", 1)
        key = key.strip()
        if not key:
            raise ConfigError(f"--grid expects key=v1,v2,..., got {item!r} (no key)")
        if key in grid:
            raise ConfigError(f"--grid {key} given twice; give all its values in one --grid")
        items = raw.split(",")
        for i, v in enumerate(items):
            if not v.strip():
                raise ConfigError(
                    f"--grid {key}={raw}: item {i + 1} of {len(items)} is empty; "
                    "write key=v1,v2,... with a value between every two commas"
                )
        values = [parse_value(v, f"--grid {key}") for v in items]
        grid[key] = values
    return grid


def reproduce(
    ctx: typer.Context,
    seeds: SeedsOpt = DEFAULT_SEEDS,
    seed_start: SeedStartOpt = 0,
    out: Annotated[Path, typer.Option("--out", "-o", help="Result directory.")] = Path("results"),
    executor: ExecutorOpt = "local",
    jobs: JobsOpt = None,
    comm_only: CommOnlyOpt = False,
    only: Annotated[
        list[str] | None,
        typer.Option(
            "--only",
            help=f"Run only these experiments (repeatable): "
            f"{', '.join(EXPERIMENT_NAMES)}, sensitivity.",
        ),
    ] = None,
    horizon_s: HorizonOpt = None,
    retry_failed: RetryOpt = False,
    allow_mixed: MixedOpt = False,
    no_report: NoReportOpt = False,
    traces: TracesOpt = "first",
    plugins: PluginOpt = None,
    dry_run: DryRunOpt = False,
    readings: Annotated[
        bool,
        typer.Option(
            "--readings/--no-readings",
            help="Also run the experiments that an override reading of the paper affects "
            "(DIR/readings/<name>/; docs/report.md, Readings).",
        ),
    ] = True,
) -> None:
    """Run the paper's experiments for R seeds into a result store (resumable).

    Writes DIR/runs.parquet, DIR/summary.parquet, DIR/manifest.json, DIR/runs/*.json,
    DIR/series/*.parquet, DIR/packets/*.parquet and DIR/traces/*.parquet (seed 0 only by
    default: --traces). Rerunning the same command skips
    the runs already done.

    \b
    Examples:
      carrynet reproduce --seeds 10 --out results
      carrynet reproduce --only main --seeds 2 --horizon-s 20 --comm-only
      carrynet reproduce --executor dask://127.0.0.1:8786
    """
    from carrynet.experiments.study import reproduce as run_reproduce

    _run(ctx, run_reproduce, out, out=out, only=only, with_readings=readings,
         with_report=not no_report)  # fmt: skip


def sweep(
    ctx: typer.Context,
    scenario: Annotated[str, typer.Option("--scenario", help="Scenario to sweep.")] = "S2",
    grid: Annotated[
        list[str] | None,
        typer.Option("--grid", help="key=v1,v2,... (repeatable; the full cartesian product runs)."),
    ] = None,
    seeds: SeedsOpt = DEFAULT_SEEDS,
    seed_start: SeedStartOpt = 0,
    profile: Annotated[str | None, typer.Option("--profile", "-p", help="Channel profile.")] = None,
    robots: Annotated[
        int | None, typer.Option("--robots", "-n", help="Team size.", parser=decimal_int)
    ] = None,
    sets: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override for every cell: key=value (repeatable)."),
    ] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Result directory.")] = Path("sweep"),
    executor: ExecutorOpt = "local",
    jobs: JobsOpt = None,
    comm_only: CommOnlyOpt = False,
    horizon_s: HorizonOpt = None,
    retry_failed: RetryOpt = False,
    allow_mixed: MixedOpt = False,
    traces: TracesOpt = "first",
    plugins: PluginOpt = None,
    dry_run: DryRunOpt = False,
) -> None:
    """Run a cartesian grid over one scenario (experiment "sweep"), resumable.

    The reference cell for paired differences is the first value of every axis.

    \b
    Example:
      carrynet sweep --grid sampling.params.kp=0.6,1.2,1.8 --grid channel.p_loss=0.02,0.1
      carrynet sweep --scenario S1 --profile harsh --grid sampling.params.ki=0.1,0.2 -R 5
    """
    from carrynet.experiments.study import sweep as run_sweep

    _run(
        ctx,
        run_sweep,
        scenario,
        parse_grid(grid),
        out=out,
        profile=profile,
        n_robots=robots,
        out_dir=out,
        overrides=parse_sets(sets),
    )


def study(
    ctx: typer.Context,
    name: Annotated[str, typer.Argument(help=f"The study: {', '.join(STUDIES)}.")],
    seeds: SeedsOpt = DEFAULT_SEEDS,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Result directory (default study_NAME).")
    ] = None,
    executor: ExecutorOpt = "local",
    jobs: JobsOpt = None,
    comm_only: Annotated[
        bool | None,
        typer.Option(
            "--comm-only/--with-plant",
            help="Override the study's choice (the plant runs for 'burst' and 'event').",
        ),
    ] = None,
    horizon_s: HorizonOpt = None,
    retry_failed: RetryOpt = False,
    allow_mixed: MixedOpt = False,
    no_report: NoReportOpt = False,
    traces: TracesOpt = "first",
    plugins: PluginOpt = None,
    dry_run: DryRunOpt = False,
) -> None:
    """Run a study beyond the paper into a result store (resumable), then its report.

    \b
    Studies:
      burst     Gilbert-Elliott bursts 1, 2, 5, 10 packets vs Bernoulli (S0, S1, S2; plant)
      handover  negotiated slot handover 0, 1, 2, 5 frames vs T_rot 2.5..40 s (S2)
      clock     clock offset sigma 0..2 guards (S0)
      oracle    S0, S1 (FF+PI), S2 and the oracle schedule, nominal and harsh
      fairness  leadership random, round_robin, airtime_deficit at N = 4..16 (S2)
      t_rot     S2's Jain against T_rot 2.5..40 s, run to run (use --seeds 20)
      handover_state  S2 with leadership.handover shared, per_robot, reset vs S1
      event     event-triggered sampling vs FF+PI and fixed (plant)
    \b
    Example:
      carrynet study burst --seeds 10 --out burst
    """
    get_study(name)  # an unknown name is refused before anything is written
    target = out if out is not None else Path(f"study_{name}")
    from carrynet.experiments.study import run_named_study

    _run(ctx, run_named_study, name, out, out=target, with_report=not no_report)


def register(app: typer.Typer) -> None:
    """Add ``reproduce``, ``sweep`` and ``study`` to the carrynet command line."""
    app.command()(reproduce)
    app.command()(sweep)
    app.command()(study)
