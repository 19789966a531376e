"""Names that may become paths: parts, profiles, phases, readings, experiments and studies.

A reading's name is a directory of the store (``readings/<name>/``), and any of these names
may end up in a file name or in the report; :func:`check_name` refuses, with a one-line
:class:`~carrynet.errors.ConfigError`, a name that could leave the directory it is put in or
break the text it is shown in: empty, not a string, a path separator (``/`` or ``\\``), ``..``
anywhere, a leading ``~`` (absolute after expansion), or a control character.
"""

from __future__ import annotations

from typing import Any

from carrynet.errors import ConfigError

#: The characters no name may hold: the separators of POSIX and Windows paths.
SEPARATORS = ("/", "\\")


def name_problem(name: Any) -> str | None:
    """Why ``name`` cannot be a name (see the module docstring), or None when it can."""
    if not isinstance(name, str):
        return f"must be a string, got {type(name).__name__}"
    if not name:
        return "must not be empty"
    if any(s in name for s in SEPARATORS):
        return "must not hold a path separator (/ or \\)"
    if ".." in name:
        return "must not hold '..'"
    if name.startswith("~"):
        return "must not start with '~'"
    if any(ord(c) < 32 or ord(c) == 127 for c in name):
        return "must not hold control characters"
    return None


def check_name(name: Any, what: str) -> str:
    """``name`` itself when it is a valid name; else a :class:`ConfigError` naming ``what``
    (``"reading"``, ``"MAC"``, ...) and the rule it breaks."""
    problem = name_problem(name)
    if problem is not None:
        raise ConfigError(f"{what} name {name!r} {problem}")
    return name
