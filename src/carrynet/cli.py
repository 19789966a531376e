"""The command line: a thin layer over :mod:`carrynet.api` (DESIGN §6 manners).

Exit status 0 on success, 1 when a run fails, 2 for a usage or configuration mistake; errors go
to stderr on one line; progress goes to stderr; ``--json`` gives machine-readable output.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from carrynet._version import __version__
from carrynet.cliutil import err, say
from carrynet.errors import CarrynetError, ConfigError, SimulationError

app = typer.Typer(
    name="carrynet",
    add_completion=False,
    no_args_is_help=True,
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
    help="Communications-control co-design for cooperative multi-robot transport.\n\n"
    "Examples:\n\n"
    "  carrynet run S2 --profile harsh --seed 3\n\n"
    "  carrynet run S0 --comm-only --set channel.p_loss=0.1 --json out.json\n\n"
    "  carrynet config show S2\n\n"
    "  carrynet reproduce --seeds 10 --out results",
)
config_app = typer.Typer(
    help="Show or write resolved configurations.", no_args_is_help=True, rich_markup_mode=None
)
app.add_typer(config_app, name="config")
out = Console(highlight=False)


def _version(value: bool) -> None:
    if value:
        import mujoco

        typer.echo(f"carrynet {__version__} (mujoco {mujoco.__version__})")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show the version.")
    ] = False,
) -> None:
    """Communications-control co-design for cooperative multi-robot transport."""


def parse_sets(sets: list[str] | None) -> dict[str, Any]:
    from carrynet.config import parse_override

    return dict(parse_override(s) for s in (sets or []))


def resolve(
    scenario: str,
    profile: str | None,
    robots: int | None,
    seed: int | None,
    sets: list[str] | None,
    config: Path | None,
):
    """The resolved :class:`RunConfig` of the common command-line options."""
    from carrynet.scenarios import scenario_config

    return scenario_config(
        scenario,
        n_robots=robots,
        profile=profile,
        seed=seed,
        overrides=parse_sets(sets),
        config_file=config,
    )


ProfileOpt = Annotated[
    str | None,
    typer.Option("--profile", "-p", help="Channel profile: nominal, harsh, or a registered name."),
]
RobotsOpt = Annotated[int | None, typer.Option("--robots", "-n", help="Team size N >= 2.")]
SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", help="Override: key=value, e.g. sampling.kp=1.8 (repeatable)."),
]
ConfigOpt = Annotated[Path | None, typer.Option("--config", help="TOML file of settings.")]
CommOnlyOpt = Annotated[
    bool, typer.Option("--comm-only", help="Communication layer only, no physics (fast).")
]


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _json_default(o: Any) -> Any:
    if hasattr(o, "item"):
        return o.item()
    raise TypeError(type(o).__name__)


def _json_clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, list):
        return [_json_clean(x) for x in v]
    return v


def write_json(obj: dict[str, Any], path: str) -> None:
    text = json.dumps({k: _json_clean(v) for k, v in obj.items()}, indent=2, default=_json_default)
    if path == "-":
        sys.stdout.write(text + "\n")
    else:
        Path(path).write_text(text + "\n")


@app.command()
def run(
    scenario: Annotated[str, typer.Argument(help="S0, S1, S2, Baseline or S2-RR.")],
    profile: ProfileOpt = None,
    robots: RobotsOpt = None,
    seed: Annotated[int | None, typer.Option("--seed", "-s", help="Run seed.")] = None,
    sets: SetOpt = None,
    config: ConfigOpt = None,
    comm_only: CommOnlyOpt = False,
    json_out: Annotated[
        str | None,
        typer.Option("--json", help="Write the summary as JSON to FILE ('-' for stdout)."),
    ] = None,
    trace: Annotated[
        Path | None, typer.Option("--trace", help="Write the trace to FILE.parquet.")
    ] = None,
    packets: Annotated[
        Path | None, typer.Option("--packets", help="Write the packet log to FILE.parquet.")
    ] = None,
) -> None:
    """Run one scenario and print its summary.

    Example: carrynet run S2 --profile harsh --robots 8 --seed 2 --json s2.json
    """
    from carrynet.api import run_config

    cfg = resolve(scenario, profile, robots, seed, sets, config)
    with err.status(f"running {scenario}", spinner="dots") if err.is_terminal else _null():
        res = run_config(cfg, comm_only=comm_only)
    if trace is not None:
        res.trace.to_parquet(trace, index=False)
    if packets is not None:
        res.packets.to_parquet(packets, index=False)
    if json_out is not None:
        write_json(res.summary, json_out)
    if json_out != "-":
        table = Table(
            title=f"carrynet {res.config.scenario} · {res.config.channel.profile} · "
            f"N={res.config.n_robots} · seed {res.config.seed}"
        )
        table.add_column("metric")
        table.add_column("value", justify="right")
        for k, v in res.summary.items():
            if k in ("scenario", "profile", "n_robots", "seed") or k.startswith("J_imb_peaks"):
                continue
            table.add_row(k, _fmt(v))
        out.print(table)


class _null:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *a: object) -> None:
        return None


@config_app.command("show")
def config_show(
    scenario: Annotated[str, typer.Argument(help="Scenario name.")],
    profile: ProfileOpt = None,
    robots: RobotsOpt = None,
    seed: Annotated[int | None, typer.Option("--seed", "-s")] = None,
    sets: SetOpt = None,
    config: ConfigOpt = None,
) -> None:
    """Print the fully resolved configuration of a scenario as TOML."""
    sys.stdout.write(resolve(scenario, profile, robots, seed, sets, config).to_toml())


def _register_subcommands() -> None:
    """Commands that live with their subsystem: ``reproduce``/``sweep`` (experiments),
    ``report``/``render`` (report)."""
    import importlib

    for mod in ("carrynet.experiments.cli", "carrynet.report.cli"):
        try:
            module = importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise
            continue
        module.register(app)


_register_subcommands()


# Exceptions that are the user's to fix or a run's to report: (type, message prefix, status).
_ERRORS: tuple[tuple[type[BaseException], str, int], ...] = (
    (ConfigError, "error", 2),
    (SimulationError, "run failed", 1),
    (CarrynetError, "error", 1),
    (OSError, "error", 1),
)


def main(argv: list[str] | None = None) -> int:
    """Entry point: maps errors to one-line messages and exit statuses 1 and 2."""
    try:
        rc = app(args=argv, prog_name="carrynet", standalone_mode=False)
    except typer.Exit as exc:
        return exc.exit_code
    except (typer.Abort, KeyboardInterrupt):
        say("carrynet: interrupted")
        return 130
    except Exception as exc:
        for kind, prefix, status in _ERRORS:
            if isinstance(exc, kind):
                say(f"carrynet: {prefix}: {exc}")
                return status
        # click's usage errors (typer vendors click, so match by shape, not by class)
        if type(exc).__name__ == "NoArgsIsHelpError":
            say(exc.format_message())
            return 2
        if hasattr(exc, "format_message") and getattr(exc, "exit_code", None) == 2:
            say(f"carrynet: error: {exc.format_message()} (see --help)")
            return 2
        raise
    return rc if isinstance(rc, int) else 0


if __name__ == "__main__":
    sys.exit(main())
