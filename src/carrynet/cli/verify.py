"""``carrynet verify DIR``: check a result store (records, per-run files, tables, manifest)
with :func:`carrynet.store.verify.verify_store`.

Prints a summary line, one ``bad:`` line per problem (with its path) and notes to stdout.
Exit status 0 when the store is clean, 1 when a problem was found, 2 when DIR is not a store.
Nothing is changed unless ``--quarantine``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def verify(
    directory: Annotated[Path, typer.Argument(help="The result store (a --out directory).")],
    quarantine: Annotated[
        bool,
        typer.Option(
            "--quarantine",
            help="Move the runs and tables that fail to DIR/quarantine/<time>/ (never "
            "deleted); the next reproduce redoes them.",
        ),
    ] = False,
) -> None:
    """Check every record, per-run file and table of a result store against its checksums.

    Exit 0 when clean, 1 when a problem was found (each listed with its path).

    \b
    Examples:
      carrynet verify results
      carrynet verify results --quarantine
    """
    from carrynet.store.lock import StoreLock
    from carrynet.store.verify import verify_store

    if quarantine and directory.is_dir():  # it moves files: not while a study writes
        with StoreLock(directory):
            rep = verify_store(directory, quarantine=quarantine)
    else:
        rep = verify_store(directory, quarantine=quarantine)
    for line in rep.lines():
        typer.echo(line)
    if not rep.clean:
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    """Add ``verify`` to the carrynet command line."""
    app.command()(verify)
