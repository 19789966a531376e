"""The command line ``carrynet``: a thin layer over the library (entry point :func:`main`).

Commands live by subject: :mod:`.run` (``run``, ``config show``), :mod:`.study`
(``reproduce``, ``sweep``), :mod:`.report` (``report``, ``render``), :mod:`.verify`
(``verify``); :mod:`.common` holds what
they share. Exit status 0 on success, 1 when a run fails, 2 for a usage or configuration
mistake; errors go to stderr on one line; progress goes to stderr; ``--json`` gives
machine-readable output.
"""

from __future__ import annotations

import functools
import os
import platform
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Annotated, Any

import typer

from carrynet import interrupts
from carrynet._version import __version__
from carrynet.cli import analyze, calibrate, checkpart, optimize, report, run, study, verify
from carrynet.cli.common import say
from carrynet.errors import CarrynetError, ConfigError, SimulationError
from carrynet.plugins import blame, enable_entry_points
from carrynet.store.oserrors import describe as describe_os_error
from carrynet.store.paths import shown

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
        import importlib.metadata  # here: it costs a tenth of a second to import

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
checkpart.register(app)
optimize.register(app)
calibrate.register(app)

# Exceptions that are the user's to fix or a run's to report: (type, message prefix, status).
_ERRORS: tuple[tuple[type[BaseException], str, int], ...] = (
    (ConfigError, "error", 2),
    (SimulationError, "run failed", 1),
    (CarrynetError, "error", 1),
)


#: The longest message of an internal or OS error shown (the log file has all of it).
MAX_SHOWN = 300


def _one_line(text: str, limit: int | None = None) -> str:
    """``text`` on one line: its lines joined by `` / `` (a message must never dump a tool's
    output); cut to ``limit`` characters when given."""
    line = " / ".join(part.strip() for part in str(text).splitlines() if part.strip())
    if limit is not None and len(line) > limit:
        line = line[: limit - 3].rstrip() + "..."
    return line


def _os_error(exc: OSError) -> str:
    """An OSError as the user reads it: what failed on which path, in words, without
    ``[Errno N]`` (:func:`carrynet.store.oserrors.describe`)."""
    return describe_os_error(exc)


def log_dir() -> Path:
    """Where the full log of an internal error goes: ``$CARRYNET_LOG_DIR``, else
    ``$XDG_CACHE_HOME/carrynet/logs`` (``~/.cache/carrynet/logs``)."""
    if os.environ.get("CARRYNET_LOG_DIR"):
        return Path(os.environ["CARRYNET_LOG_DIR"])
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "carrynet" / "logs"


def write_crash_log(exc: BaseException, argv: list[str]) -> Path | None:
    """The traceback of ``exc`` with the command and versions, in a new file under
    :func:`log_dir` (the temp dir when that is not writable); None when neither is."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    text = (
        f"carrynet {__version__}, python {sys.version.split()[0]}, {platform.platform()}\n"
        f"command: carrynet {' '.join(argv)}\n\n"
        + "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    )
    for base in (log_dir(), Path(tempfile.gettempdir()) / "carrynet-logs"):
        try:
            base.mkdir(parents=True, exist_ok=True)
            path = base / f"crash-{stamp}-{os.getpid()}.log"
            path.write_text(text)
            return path
        except OSError:
            continue
    return None


def _status(exc: BaseException, argv: list[str]) -> int:
    """Say ``exc`` on one line and return the exit status: 2 for a usage or configuration
    mistake, 1 for a failed run, an OS error or an internal error (whose traceback goes to a
    log file named in the line, never to the terminal)."""
    for kind, prefix, status in _ERRORS:
        if isinstance(exc, kind):
            say(f"carrynet: {prefix}: {shown(_one_line(str(exc)))}")  # control chars escaped
            return status
    # click's usage errors (typer vendors click, so match by shape, not by class)
    if type(exc).__name__ == "NoArgsIsHelpError":
        say(exc.format_message())
        return 2
    if hasattr(exc, "format_message") and getattr(exc, "exit_code", None) == 2:
        say(f"carrynet: error: {_one_line(exc.format_message())} (see --help)")
        return 2
    if hasattr(exc, "format_message") and isinstance(getattr(exc, "exit_code", None), int):
        say(f"carrynet: error: {_one_line(exc.format_message())}")
        return int(exc.exit_code)
    if isinstance(exc, OSError):
        say(f"carrynet: error: {_one_line(_os_error(exc), MAX_SHOWN)}")
        return 1
    culprit = blame(exc)
    if culprit is not None:  # the user's part failed, not carrynet: theirs to fix
        say(f"carrynet: error: plugin {culprit.removeprefix('plugin ')} failed: "
            f"{type(exc).__name__}: {_one_line(str(exc), MAX_SHOWN)}")  # fmt: skip
        return 2
    log = write_crash_log(exc, argv)
    where = f"full log: {log}" if log is not None else "no log: no writable log directory"
    msg = _one_line(str(exc), MAX_SHOWN)
    say(f"carrynet: internal error: {type(exc).__name__}: {msg} ({where})")
    return 1


@functools.cache
def _command() -> Any:
    """The click command of :data:`app`, built once per process (typer rebuilds it on every
    call of ``app()``, which costs more than checking most inputs)."""
    return typer.main.get_command(app)


def main(argv: list[str] | None = None) -> int:
    """Entry point: runs the command, with the ``carrynet.plugins`` entry points of installed
    packages loaded lazily (at the first lookup of a part: never for ``--help``,
    ``--version``, ``verify`` or ``report``). Every exception ends as one line on stderr and
    an exit status: 2 for a usage or configuration mistake, 1 for a failed run or an
    unexpected error (its traceback is written to a log file named in the line), 130 on
    interrupt. Never a traceback."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        enable_entry_points()  # lazy: loaded at the first lookup of a part, never for --help
        rc = _command()(args=args, prog_name="carrynet", standalone_mode=False)
    except typer.Exit as exc:
        rc = exc.exit_code
    except (typer.Abort, KeyboardInterrupt):
        rc = 130
    except interrupts.Interrupted as exc:  # SIGINT or SIGTERM (carrynet.interrupts)
        rc = exc.status
    except Exception as exc:  # noqa: BLE001 - the top-level guard: one line, never a traceback
        return _status(exc, args)
    if rc in (130, 143):  # typer turns a KeyboardInterrupt into Exit(130): said here
        interrupts.say_once()
    return rc if isinstance(rc, int) else 0


__all__ = ["app", "log_dir", "main", "write_crash_log"]
