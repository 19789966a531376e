"""The ``carrynet`` command's entry point (and ``python -m carrynet``): Ctrl-C and SIGTERM
handled (:mod:`carrynet.interrupts`) before anything heavy is imported, so an interrupt during
the import is one line too; then :func:`carrynet.cli.main`."""

from __future__ import annotations

from collections.abc import Callable

from carrynet import interrupts


def _load() -> Callable[[], int]:
    from carrynet.cli import main as cli_main

    return cli_main


def main() -> None:
    """Run the command line and exit with its status (:func:`carrynet.interrupts.run_program`)."""
    interrupts.run_program(_load)


if __name__ == "__main__":
    main()
