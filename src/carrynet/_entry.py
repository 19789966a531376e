"""The ``carrynet`` command's entry point (and ``python -m carrynet``): Ctrl-C and SIGTERM
handled (:mod:`carrynet.interrupts`) before anything heavy is imported, so an interrupt during
the import is one line too; then :func:`carrynet.cli.main`."""

from __future__ import annotations

import sys

from carrynet import interrupts


def main() -> None:
    """Run the command line and exit with its status (130 or 143 on an interrupt, after
    every child process is stopped; no atexit handler runs then, so none can hang)."""
    interrupts.install()
    try:
        from carrynet.cli import main as cli_main

        status = cli_main()
    except (interrupts.Interrupted, KeyboardInterrupt) as exc:
        status = getattr(exc, "status", 130)
        interrupted(status)
    if interrupts.installed() and status in (130, 143):
        interrupted(status)
    sys.exit(status)


def interrupted(status: int) -> None:
    """Kill the children (a worker cut short leaves at most a temporary file: the store
    stays whole), remove the temporary files, say the line once and exit now."""
    interrupts.hard_exit(status)


if __name__ == "__main__":
    main()
