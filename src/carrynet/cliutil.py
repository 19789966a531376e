"""What the subcommand modules (:mod:`carrynet.experiments.cli`, :mod:`carrynet.report.cli`)
share: one console on stderr for progress and one-line messages, and the exit on failure.
Usage errors are not handled here: they raise and ``carrynet.cli.main`` maps them (exit 2)."""

from __future__ import annotations

from typing import NoReturn

import typer
from rich.console import Console

err = Console(stderr=True, highlight=False)


def say(msg: str) -> None:
    """``msg`` as one line on stderr, as is (no markup, no wrapping); also the ``progress``
    callback of the report and render commands."""
    err.print(msg, markup=False, emoji=False, soft_wrap=True)


def fail(msg: str) -> NoReturn:
    """:func:`say` ``msg`` and exit with status 1 (the results written so far stay)."""
    say(msg)
    raise typer.Exit(1)
