"""``carrynet optimize``: co-design optimisation with Optuna over any configuration field
(:mod:`carrynet.experiments.optimize`), then the report of the store.

Every input is checked before any work (one line, exit 2, nothing written): the parameters
against the scenario, the objectives and constraints against the metrics, the options, the
storage and the study. Progress (one line per trial) goes to stderr.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from carrynet.cli.common import (
    CommOnlyOpt,
    PluginOpt,
    check_output_dir,
    decimal_int,
    parse_sets,
    say,
)
from carrynet.cli.study import (
    ExecutorOpt,
    HorizonOpt,
    JobsOpt,
    MixedOpt,
    NoReportOpt,
    SeedStartOpt,
    write_report,
)
from carrynet.cli.study_options import study_options
from carrynet.experiments.space import SAMPLERS


def optimize_command(
    ctx: typer.Context,
    scenario: Annotated[str, typer.Option("--scenario", help="Scenario to optimise.")] = "S2",
    params: Annotated[
        list[str] | None,
        typer.Option(
            "--param",
            help="key=LOW:HIGH[:log] (float or int, as the field) or key=A,B,... "
            "(categorical); any configuration field, part parameters included. Repeatable.",
        ),
    ] = None,
    objectives: Annotated[
        list[str] | None,
        typer.Option("--objective", help="METRIC:min or METRIC:max (repeatable)."),
    ] = None,
    constraints: Annotated[
        list[str] | None,
        typer.Option("--constraint", help='"METRIC<=VALUE" or "METRIC>=VALUE" (repeatable).'),
    ] = None,
    trials: Annotated[
        int,
        typer.Option("--trials", help="The study's total of trials.", parser=decimal_int),
    ] = 50,
    seeds: Annotated[
        int,
        typer.Option(
            "--seeds",
            "-R",
            help="Seeds per trial: S..S+R-1 (the same for every trial).",
            parser=decimal_int,
        ),
    ] = 5,
    seed_start: SeedStartOpt = 0,
    out: Annotated[Path, typer.Option("--out", "-o", help="Result directory.")] = Path("optimize"),
    storage: Annotated[
        str | None,
        typer.Option(
            "--storage",
            help="Optuna storage: an RDB URL (sqlite:///F.db, postgresql://...) or a journal "
            "file (journal:F or F.log); default sqlite:///DIR/optuna.db.",
        ),
    ] = None,
    study_name: Annotated[str, typer.Option("--study-name", help="Optuna study name.")] = (
        "carrynet"
    ),
    sampler: Annotated[
        str, typer.Option("--sampler", help=f"One of {', '.join(SAMPLERS)}.")
    ] = "tpe",
    sampler_seed: Annotated[
        int, typer.Option("--sampler-seed", help="The sampler's seed.", parser=decimal_int)
    ] = 0,
    batch: Annotated[
        int,
        typer.Option(
            "--batch", help="Trials evaluated at once by this process.", parser=decimal_int
        ),
    ] = 1,
    profile: Annotated[str, typer.Option("--profile", "-p", help="Channel profile.")] = "nominal",
    robots: Annotated[
        int, typer.Option("--robots", "-n", help="Team size.", parser=decimal_int)
    ] = 4,
    sets: Annotated[
        list[str] | None,
        typer.Option("--set", help="Fixed override for every design: key=value (repeatable)."),
    ] = None,
    executor: ExecutorOpt = "local",
    jobs: JobsOpt = None,
    comm_only: CommOnlyOpt = False,
    horizon_s: HorizonOpt = None,
    verify_seeds: Annotated[
        int,
        typer.Option(
            "--verify-seeds",
            help="Re-evaluate the front on K fresh seeds after the training seeds and test, "
            "paired per seed, whether each design dominates --reference (95 %).",
            parser=decimal_int,
        ),
    ] = 0,
    reference: Annotated[
        str, typer.Option("--reference", help="The paper's design the front is verified against.")
    ] = "S2",
    reclaim: Annotated[
        bool,
        typer.Option(
            "--reclaim",
            help="Take back every RUNNING trial (of processes on other hosts too): only when "
            "no other process works on the study.",
        ),
    ] = False,
    allow_mixed: MixedOpt = False,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="Print the plan and exit; nothing runs.")
    ] = False,
    no_report: NoReportOpt = False,
    plugins: PluginOpt = None,
) -> None:
    """Search a scenario's design space for the Pareto front of several objectives (Optuna;
    resumable; several processes on one storage cooperate).

    Writes DIR/trials.parquet, DIR/pareto.parquet (each objective's mean and 95 % CI),
    DIR/references.parquet (the paper's designs), DIR/importances.parquet,
    DIR/verify.parquet (--verify-seeds), the runs of every trial (DIR/runs/...) and the report.

    \b
    Example:
      carrynet optimize --scenario S2 --param sampling.params.kp=0.1:3.0 \\
        --param leadership.t_rot_s=2:40:log \\
        --param leadership.policy=random,round_robin,airtime_deficit \\
        --objective J_combined:min --objective J_imb_mean:min --objective jain:max \\
        --trials 100 --seeds 5 --verify-seeds 10 --out opt
    """
    wall0 = time.perf_counter()
    study = study_options(ctx, with_options=False, notify=say)  # plugins loaded, executor checked
    # the optimiser (Optuna) and the simulator are imported when the command runs
    from carrynet.experiments.evaluate import OptimizeSpec
    from carrynet.experiments.optimize import RunOptions, check_options, describe_plan, optimize
    from carrynet.experiments.space import parse_constraints, parse_objectives, parse_params
    from carrynet.scenarios import get_scenario

    get_scenario(scenario)
    overrides = {**parse_sets(sets), **study.horizon_overrides}
    spec = OptimizeSpec.of(
        study,
        scenario,
        parse_params(params, scenario, profile=profile, n_robots=robots, overrides=overrides),
        parse_objectives(objectives, comm_only),
        parse_constraints(constraints, comm_only),
        profile=profile,
        n_robots=robots,
        overrides=overrides,
    )
    opts = RunOptions(
        trials=trials,
        out_dir=out,
        storage=storage,
        study_name=study_name,
        sampler=sampler,
        sampler_seed=sampler_seed,
        batch=batch,
        verify_seeds=verify_seeds,
        reference=reference,
        reclaim=reclaim,
        study=study,
    )
    check_options(opts)
    check_output_dir(out, "--out")
    if study.dry_run:
        for line in describe_plan(spec, opts):
            typer.echo(line)
        return
    res = optimize(spec, opts)  # its lines to study.notify
    if not no_report:
        write_report(res.out_dir)
    finding = (res.manifest.get("verify") or {}).get("finding")
    say(
        f"carrynet: {res.n_evaluated} trials evaluated here ({res.n_failed} failed), "
        f"{len(res.pareto)} on the front, {time.perf_counter() - wall0:.1f} s -> {res.out_dir}"
        + (f"; {finding}" if finding else "")
    )


def register(app: typer.Typer) -> None:
    """Add ``optimize`` to the carrynet command line."""
    app.command("optimize")(optimize_command)
