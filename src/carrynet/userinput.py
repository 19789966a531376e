"""What users type, read strictly: TOML files (``--config``) and command-line values
(``--set key=value``, ``--grid key=v1,v2``). Every mistake is a one-line :class:`ConfigError`
naming the file and line, or the option and key; :mod:`carrynet.config` then checks the values
against the fields."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

from carrynet.errors import ConfigError


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file into a dict. A missing, unreadable or non-UTF-8 file, a directory and
    a syntax error (its message gives the line and column) are a :class:`ConfigError` that
    names the file."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"--config {p} is a directory; give a TOML file")
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {p}") from None
    except OSError as exc:
        raise ConfigError(f"cannot read config file {p}: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(
            f"{p}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at line {line}); "
            "save the file as UTF-8"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        # tomllib says "(at line L, column C)", or "(at end of document)": name the line too
        last = f"(at line {max(1, len(text.splitlines()))}, the end of the file)"
        msg = str(exc).replace("(at end of document)", last)
        raise ConfigError(f"{p}: invalid TOML: {msg}") from None


#: The numbers the command line accepts: plain decimal literals, as Python and TOML print them
#: (``5``, ``-3``, ``0.06``, ``1e-3``, ``inf``, ``nan``; no ``0x10``, ``1_000``, ``+5``).
_DECIMAL = re.compile(r"-?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][-+]?[0-9]+)?|-?inf|nan")


def parse_value(raw: str, what: str) -> Any:
    """A command-line value (``--set``, ``--grid``) read as a TOML value (``1.8``, ``5``,
    ``true``, ``"harsh"``, ``[1, 2]``), else as a bare string. A number must be a plain
    decimal literal (:data:`_DECIMAL`): ``0x10`` or ``1_000`` is a :class:`ConfigError`
    naming ``what`` (the option and key), not a silent 16 or 1000."""
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw
    if (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and not _DECIMAL.fullmatch(raw)
    ):
        raise ConfigError(
            f"{what}={raw}: write numbers as plain decimals (like 16, 0.5 or 1e-3), "
            f'or quote the value ("{raw}") to mean a string'
        )
    return value


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``key=value`` (``--set``) from the command line; the value is read by
    :func:`parse_value`. An empty key is a :class:`ConfigError`."""
    if "=" not in text:
        raise ConfigError(f"--set expects key=value, got {text!r}")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(f"--set expects key=value, got {text!r} (no key)")
    if not raw.strip():
        raise ConfigError(f"--set {key}= has no value; write {key}=VALUE")
    return key, parse_value(raw, f"--set {key}")
