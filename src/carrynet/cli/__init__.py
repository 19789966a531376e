"""The command line ``carrynet``: a thin layer over the library (entry point :func:`main`).

Commands live by subject: :mod:`.run` (``run``, ``config show``), :mod:`.study`
(``reproduce``, ``sweep``), :mod:`.report` (``report``, ``render``), :mod:`.verify`
(``verify``); :mod:`.common` holds what
they share. Exit status 0 on success, 1 when a run fails, 2 for a usage or configuration
mistake; errors go to stderr on one line; progress goes to stderr; ``--json`` gives
machine-readable output.
"""

from __future__ import annotations

import importlib.metadata
from typing import Annotated

import typer

from carrynet._version import __version__
from carrynet.cli import analyze, report, run, study, verify
from carrynet.cli.common import say
from carrynet.errors import CarrynetError, ConfigError, SimulationError
from carrynet.plugins import load_entry_points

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


def _version(value: bool) -> None:
    if value:
        mujoco = importlib.metadata.version("mujoco")
        typer.echo(f"carrynet {__version__} (mujoco {mujoco})")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show the version.")
    ] = False,
) -> None:
    """Communications-control co-design for cooperative multi-robot transport."""


run.register(app)
study.register(app)
report.register(app)
analyze.register(app)
verify.register(app)

# Exceptions that are the user's to fix or a run's to report: (type, message prefix, status).
_ERRORS: tuple[tuple[type[BaseException], str, int], ...] = (
    (ConfigError, "error", 2),
    (SimulationError, "run failed", 1),
    (CarrynetError, "error", 1),
    (OSError, "error", 1),
)


def main(argv: list[str] | None = None) -> int:
    """Entry point: loads the ``carrynet.plugins`` entry points of installed packages, then
    runs the command; maps errors to one-line messages and exit statuses 1 and 2."""
    try:
        load_entry_points()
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


__all__ = ["app", "main"]
