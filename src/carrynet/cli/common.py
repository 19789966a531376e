"""What the command modules share: one console on stderr for progress and one-line messages,
the exit on failure, ``--set`` parsing and the option types used by several commands.
Usage errors are not handled here: they raise and :func:`carrynet.cli.main` maps them
(exit 2)."""

from __future__ import annotations

import contextlib
import ctypes
import importlib.util
import math
import os
import re
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any, NoReturn

import typer
from rich.console import Console

from carrynet.errors import ConfigError
from carrynet.plugins import load_plugins
from carrynet.store.paths import shown
from carrynet.userinput import parse_override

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
    value is read as TOML, else as a bare string. A key given twice is a :class:`ConfigError`
    (the first value would be silently lost)."""
    out: dict[str, Any] = {}
    for s in sets or []:
        key, value = parse_override(s)
        if key in out:
            raise ConfigError(f"--set {key} given twice; give it once")
        out[key] = value
    return out


# ---- numbers on the command line: plain decimal literals only --------------------------------
_INT = re.compile(r"-?(0|[1-9][0-9]*)")
_FLOAT = re.compile(r"-?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][-+]?[0-9]+)?")


def decimal_int(text: str) -> int:
    """An option's integer: a plain decimal literal (``12``, ``-1``), not ``0x10``, ``1_0``
    or ``+5`` (which Python's ``int`` would take): a usage error naming the option."""
    if isinstance(text, int):
        return text
    if not _INT.fullmatch(text.strip()):
        raise typer.BadParameter(f"{text!r} is not a plain decimal integer (like 12)")
    return int(text)


def finite_float(text: str) -> float:
    """An option's number: a plain finite decimal literal (``20``, ``0.5``, ``1e3``), not
    ``inf``, ``nan``, ``0x10`` or ``1_0``."""
    if isinstance(text, (int, float)):
        value = float(text)
    elif not _FLOAT.fullmatch(text.strip()):
        raise typer.BadParameter(f"{text!r} is not a plain finite decimal number (like 20 or 0.5)")
    else:
        value = float(text)
    if not math.isfinite(value):
        raise typer.BadParameter(f"{text!r} is not finite")
    return value


# ---- output paths: checked before any work --------------------------------------------------
def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def refuse_dangling_link(p: Path, option: str) -> None:
    """A symbolic link whose target does not exist, at ``p`` or on the way to it, is a
    one-line :class:`ConfigError` (writing through it would create a file elsewhere, or fail
    after the work)."""
    for q in (p, *p.parents):
        if q.is_symlink() and not q.exists():
            raise ConfigError(
                f"{option} {shown(p)}: {shown(q)} is a dangling symbolic link (to "
                f"{shown(os.readlink(q))}); remove it or give another path"
            )
        if q.exists():
            return


def check_output_file(path: str | Path | None, option: str, *, dash_ok: bool = False) -> None:
    """Refuse, with a one-line :class:`ConfigError`, an output file that could not be written:
    a directory, a file without write permission, or a parent that is missing, not a
    directory or not writable. ``-`` (stdout) passes when ``dash_ok``. Writes nothing."""
    if path is None or (dash_ok and str(path) == "-"):
        return
    if str(path) == "":
        raise ConfigError(f"{option}: no file name given")
    p = Path(path)
    refuse_dangling_link(p, option)
    path = shown(path)  # control characters escaped in every message below
    if p.is_dir():
        raise ConfigError(f"{option} {path}: is a directory; give a file name")
    parent = p.absolute().parent
    if not parent.exists():
        raise ConfigError(f"{option} {path}: directory {shown(parent)} does not exist")
    if not parent.is_dir():
        raise ConfigError(f"{option} {path}: {shown(parent)} is not a directory")
    if p.exists() and not os.access(p, os.W_OK):
        raise ConfigError(f"{option} {path}: the file is not writable")
    if not p.exists() and not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {path}: directory {shown(parent)} is not writable")


def check_output_dir(path: str | Path, option: str) -> None:
    """Refuse, with a one-line :class:`ConfigError`, an output directory that could not be
    created or written: an existing non-directory (at the path or on the way to it) or a
    directory without write permission. Writes nothing."""
    p = Path(path)
    refuse_dangling_link(p, option)
    path = shown(path)  # control characters escaped in every message below
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{option} {path}: is a file, not a directory; give a directory")
    base = _nearest_existing(p)
    if not base.is_dir():
        raise ConfigError(f"{option} {path}: {shown(base)} is a file, not a directory")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {path}: directory {shown(base)} is not writable")


# ---- executors ------------------------------------------------------------------------------
_ADDRESS = re.compile(r"(dask|tcp)://([A-Za-z0-9._\-\[\]:]+):([0-9]{1,5})")


def check_executor(spec: str, jobs: int | None) -> None:
    """Refuse, before anything is created, an executor the study could not start: ``--jobs``
    below 1, an unknown ``--executor``, a malformed ``dask://HOST:PORT`` or Dask not
    installed."""
    if jobs is not None and jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {jobs} (leave it out for all cores)")
    allowed = "use local, dask, dask://HOST:PORT or tcp://HOST:PORT"
    if spec == "local":
        return
    if spec != "dask":
        m = _ADDRESS.fullmatch(spec)
        if m is None:
            raise ConfigError(f"unknown executor {spec!r}; {allowed}")
        if not 1 <= int(m.group(3)) <= 65535:
            raise ConfigError(f"--executor {spec}: port {m.group(3)} is not in [1, 65535]")
    if importlib.util.find_spec("dask") is None:
        raise ConfigError(
            f"--executor {spec} needs Dask, which is not installed "
            "(pip install 'dask[distributed]'), or use --executor local"
        )


ProfileOpt = Annotated[
    str | None,
    typer.Option("--profile", "-p", help="Channel profile: nominal, harsh, or a registered name."),
]
RobotsOpt = Annotated[
    int | None, typer.Option("--robots", "-n", help="Team size N >= 2.", parser=decimal_int)
]
SeedOpt = Annotated[int | None, typer.Option("--seed", "-s", help="Run seed.", parser=decimal_int)]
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


@contextlib.contextmanager
def stdout_to_stderr(active: bool) -> Iterator[None]:
    """While ``active`` (``--json -``), whatever is written to stdout goes to stderr: Python's
    ``sys.stdout`` and file descriptor 1 (a plugin's prints, numba's included), so that only
    the JSON written after the block reaches stdout."""
    if not active:
        yield
        return
    sys.stdout.flush()
    try:
        saved = os.dup(1)
        os.dup2(2, 1)
    except OSError:  # no file descriptor 1 (an embedding host): Python's stdout only
        saved = None
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        if saved is not None:
            with contextlib.suppress(Exception):
                ctypes.CDLL(None).fflush(None)  # C stdio buffers of fd 1 go to stderr too
            os.dup2(saved, 1)
            os.close(saved)


def use_plugins(plugins: list[str] | None) -> tuple[str, ...]:
    """Load the ``--plugin`` modules or files (a one-line error if one fails); returns them,
    for the study to hand to its workers."""
    specs = tuple(plugins or ())
    load_plugins(specs)
    return specs
