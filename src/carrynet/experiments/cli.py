"""``carrynet reproduce`` and ``carrynet sweep``: thin commands over
:mod:`carrynet.experiments.study` (registered by :mod:`carrynet.cli`).

Exit status: 0 when every run succeeded, 1 when a run failed (after writing everything),
2 for a usage or configuration mistake. Progress (runs done, failed, ETA) goes to stderr.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from carrynet.errors import ConfigError
from carrynet.experiments.definitions import EXPERIMENT_NAMES
from carrynet.experiments.study import DEFAULT_SEEDS, StudyResult

err = Console(stderr=True, highlight=False)

SeedsOpt = Annotated[
    int,
    typer.Option(
        "--seeds", "-R", help="Seeds per cell: 0..R-1 (shared by all cells: paired differences)."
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
    int | None, typer.Option("--jobs", "-j", help="Worker processes (default: all cores).")
]
CommOnlyOpt = Annotated[
    bool, typer.Option("--comm-only", help="Communication layer only, no physics (fast).")
]
HorizonOpt = Annotated[
    float | None,
    typer.Option(
        "--horizon-s", help="Shorten the mission to T seconds (a multiple of 10) for quick checks."
    ),
]
RetryOpt = Annotated[
    bool, typer.Option("--retry-failed", help="Run again the runs whose record says failed.")
]


class RichProgress:
    """A rich progress bar on stderr: runs done / total, failed, elapsed, ETA."""

    def __init__(self, console: Console):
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

    def start(self, total: int, already_done: int) -> None:
        if already_done:
            self.console.print(
                f"carrynet: {already_done} of {total} runs already in the store (resumed)",
                markup=False,
            )
        self.bar.start()
        self.task = self.bar.add_task("runs", total=total, completed=already_done, failed=0)

    def advance(self, ok: bool) -> None:
        self.failed += 0 if ok else 1
        self.bar.update(self.task, advance=1, failed=self.failed)

    def stop(self) -> None:
        self.bar.stop()


def _finish(res: StudyResult, wall0: float) -> None:
    n_unique = res.manifest["n_unique_runs"]
    err.print(
        f"carrynet: {len(res.runs)} rows ({n_unique} distinct runs, "
        f"{res.manifest['n_resumed']} resumed), {res.n_failed} failed, "
        f"{time.perf_counter() - wall0:.1f} s -> {res.out_dir}",
        markup=False,
        soft_wrap=True,
    )
    if res.n_failed:
        failed = res.runs[res.runs["status"] != "ok"]
        first = failed.iloc[0]
        err.print(
            f"carrynet: run failed: {first['experiment']} {first['cell']} seed "
            f"{first['seed']}: {first['error']} (see runs.parquet for all "
            f"{len(failed)})",
            markup=False,
            soft_wrap=True,
        )
        raise typer.Exit(1)


def _report(out_dir: Path, report: bool) -> None:
    if not report:
        return
    try:
        from carrynet.report.build import build_report
    except ImportError:
        return
    try:
        build_report(out_dir)
    except Exception as exc:  # noqa: BLE001 - the results are written; say so in one line
        err.print(
            f"carrynet: report failed: {type(exc).__name__}: {exc}", markup=False, soft_wrap=True
        )
        raise typer.Exit(1) from None


def _command(ctx: typer.Context) -> dict[str, Any]:
    """The command as run: ``argv`` of this process and the parsed options."""
    opts = {k: (str(v) if isinstance(v, Path) else v) for k, v in ctx.params.items()}
    return {"argv": list(sys.argv), "command": ctx.command_path, "options": opts}


def parse_grid(items: list[str] | None) -> dict[str, list[Any]]:
    """``["sampling.kp=0.6,1.2", "channel.p_loss=0.02"]`` -> ``{key: [values]}``; each value
    is read like ``--set`` (TOML value, else a bare string)."""
    from carrynet.config import parse_override

    grid: dict[str, list[Any]] = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"--grid expects key=v1,v2,..., got {item!r}")
        key, raw = item.split("=", 1)
        key = key.strip()
        if key in grid:
            raise ConfigError(f"--grid {key} given twice")
        values = [parse_override(f"{key}={v}")[1] for v in raw.split(",") if v.strip()]
        if not values:
            raise ConfigError(f"--grid {key}: no values")
        grid[key] = values
    return grid


def register(app: typer.Typer) -> None:
    """Add ``reproduce`` and ``sweep`` to the carrynet command line."""

    @app.command()
    def reproduce(
        ctx: typer.Context,
        seeds: SeedsOpt = DEFAULT_SEEDS,
        out: Annotated[Path, typer.Option("--out", "-o", help="Result directory.")] = Path(
            "results"
        ),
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
        no_report: Annotated[
            bool, typer.Option("--no-report", help="Do not build the report at the end.")
        ] = False,
    ) -> None:
        """Run the paper's experiments for R seeds into a result store (resumable).

        Writes DIR/runs.parquet, DIR/summary.parquet, DIR/manifest.json, DIR/runs/*.json,
        DIR/traces/*.parquet and DIR/packets/*.parquet. Rerunning the same command skips
        the runs already done.

        \b
        Examples:
          carrynet reproduce --seeds 10 --out results
          carrynet reproduce --only main --seeds 2 --horizon-s 20 --comm-only
          carrynet reproduce --executor dask://127.0.0.1:8786
        """
        from carrynet.experiments.study import reproduce as run_reproduce

        wall0 = time.perf_counter()
        res = run_reproduce(
            out,
            seeds=seeds,
            executor=executor,
            jobs=jobs,
            comm_only=comm_only,
            only=only,
            horizon_s=horizon_s,
            retry_failed=retry_failed,
            report=False,
            progress=RichProgress(err),
            command=_command(ctx),
        )
        _report(res.out_dir, not no_report)
        _finish(res, wall0)

    @app.command()
    def sweep(
        ctx: typer.Context,
        scenario: Annotated[str, typer.Option("--scenario", help="Scenario to sweep.")] = "S2",
        grid: Annotated[
            list[str] | None,
            typer.Option(
                "--grid", help="key=v1,v2,... (repeatable; the full cartesian product runs)."
            ),
        ] = None,
        seeds: SeedsOpt = DEFAULT_SEEDS,
        profile: Annotated[
            str | None, typer.Option("--profile", "-p", help="Channel profile.")
        ] = None,
        robots: Annotated[int | None, typer.Option("--robots", "-n", help="Team size.")] = None,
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
    ) -> None:
        """Run a cartesian grid over one scenario (experiment "sweep"), resumable.

        The reference cell for paired differences is the first value of every axis.

        \b
        Example:
          carrynet sweep --grid sampling.kp=0.6,1.2,1.8 --grid channel.p_loss=0.02,0.1
          carrynet sweep --scenario S1 --profile harsh --grid sampling.ki=0.1,0.2 -R 5
        """
        from carrynet.cli import parse_sets
        from carrynet.experiments.study import sweep as run_sweep

        wall0 = time.perf_counter()
        res = run_sweep(
            scenario,
            parse_grid(grid),
            seeds=seeds,
            profile=profile,
            n_robots=robots,
            out_dir=out,
            executor=executor,
            jobs=jobs,
            comm_only=comm_only,
            horizon_s=horizon_s,
            overrides=parse_sets(sets),
            retry_failed=retry_failed,
            progress=RichProgress(err),
            command=_command(ctx),
        )
        _finish(res, wall0)
