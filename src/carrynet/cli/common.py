"""What the command modules share: one console on stderr for progress and one-line messages,
the exit on failure, ``--set`` parsing and the option types used by several commands.
Usage errors are not handled here: they raise and :func:`carrynet.cli.main` maps them
(exit 2)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, NoReturn

import typer
from rich.console import Console

from carrynet.config import parse_override
from carrynet.plugins import load_plugins

err = Console(stderr=True, highlight=False)


def say(msg: str) -> None:
    """``msg`` as one line on stderr, as is (no markup, no wrapping); also the ``progress``
    callback of the report and render commands."""
    err.print(msg, markup=False, emoji=False, soft_wrap=True)


def fail(msg: str) -> NoReturn:
    """:func:`say` ``msg`` and exit with status 1 (the results written so far stay)."""
    say(msg)
    raise typer.Exit(1)


def parse_sets(sets: list[str] | None) -> dict[str, Any]:
    """``["sampling.params.kp=1.8", ...]`` (``--set``, repeatable) -> ``{dotted key: value}``; each
    value is read as TOML, else as a bare string."""
    return dict(parse_override(s) for s in (sets or []))


ProfileOpt = Annotated[
    str | None,
    typer.Option("--profile", "-p", help="Channel profile: nominal, harsh, or a registered name."),
]
RobotsOpt = Annotated[int | None, typer.Option("--robots", "-n", help="Team size N >= 2.")]
SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", help="Override: key=value, e.g. sampling.params.kp=1.8 (repeatable)."),
]
ConfigOpt = Annotated[Path | None, typer.Option("--config", help="TOML file of settings.")]
CommOnlyOpt = Annotated[
    bool, typer.Option("--comm-only", help="Communication layer only, no physics (fast).")
]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress on stderr.")]
JsonOpt = Annotated[
    str | None,
    typer.Option("--json", help="Write the result as JSON to FILE ('-' for stdout)."),
]
PluginOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--plugin",
        help="Load your parts from a module or a .py file (repeatable); see docs/extending.md.",
    ),
]


def use_plugins(plugins: list[str] | None) -> tuple[str, ...]:
    """Load the ``--plugin`` modules or files (a one-line error if one fails); returns them,
    for the study to hand to its workers."""
    specs = tuple(plugins or ())
    load_plugins(specs)
    return specs
