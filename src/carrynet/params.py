"""Frozen, validated parameter dataclasses: the base of every configuration section and of
every registered part's parameters.

A field declares its allowed range (closed unless ``lo_open``) or choices with :func:`param`;
:class:`Params` checks the type and the range of every field on construction and raises
:class:`ConfigError` with a one-line message that names the field (with its dotted prefix, for
example ``sampling.params.kp``), the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, get_type_hints

from carrynet.errors import ConfigError


def param(
    default: Any,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    choices: tuple[str, ...] | None = None,
    doc: str = "",
) -> Any:
    """A dataclass field with its allowed range ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)
    or its ``choices``, and a one-line ``doc``."""
    return field(
        default=default,
        metadata={"lo": lo, "hi": hi, "lo_open": lo_open, "choices": choices, "doc": doc},
    )


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    """``get_type_hints(cls)``, once per class (it is slow, and configurations are built
    often)."""
    return get_type_hints(cls)


def did_you_mean(name: str, known: Any) -> str:
    """``" (did you mean 'x'?)"`` when one of ``known`` is close to ``name``, else ``""``: the
    hint that unknown-key messages end with."""
    close = difflib.get_close_matches(str(name), [str(k) for k in known], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def is_number(v: Any) -> bool:
    """A finite int or float (bools excluded)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


_TYPE_CHECKS: dict[Any, tuple[Any, str]] = {
    float: (is_number, "a finite number"),
    int: (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    bool: (lambda v: isinstance(v, bool), "true or false"),
    str: (lambda v: isinstance(v, str), "a string"),
}


def check_value(name: str, value: Any, tp: Any, meta: Any, where: str = "") -> None:
    """Raise :class:`ConfigError` unless ``value`` has type ``tp`` and lies in the range or
    choices of ``meta``; ``where`` (for example ``" (MAC 'csma')"``) ends the message."""
    if tp in _TYPE_CHECKS:
        ok, what = _TYPE_CHECKS[tp]
        if not ok(value):
            raise ConfigError(f"{name}: expected {what}, got {value!r}{where}")
    lo, hi = meta.get("lo"), meta.get("hi")
    opening = "(" if meta.get("lo_open") else "["
    too_low = lo is not None and (value <= lo if meta.get("lo_open") else value < lo)
    if too_low or (hi is not None and value > hi):
        raise ConfigError(
            f"{name}={value!r} is out of range{where}: allowed "
            f"{opening}{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}]"
        )
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        raise ConfigError(f"{name}={value!r} is not one of {', '.join(choices)}{where}")


def coerce(value: Any, tp: Any) -> Any:
    """TOML integers are accepted where floats are expected; nothing else is coerced."""
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


@dataclass(frozen=True)
class Params:
    """Base of the frozen parameter dataclasses; validates every field on construction.

    ``_prefix`` is the dotted name of the table (``"sampling."``, ``"mac.params."``) and
    ``_owner`` the part that owns the parameters (``"MAC 'csma'"``), both for messages.
    """

    _prefix: ClassVar[str] = ""
    _owner: ClassVar[str] = ""

    def __post_init__(self) -> None:
        hints = _hints(type(self))
        where = f" ({self._owner})" if self._owner else ""
        for f in dataclasses.fields(self):
            check_value(
                f"{self._prefix}{f.name}", getattr(self, f.name), hints[f.name], f.metadata, where
            )

    @classmethod
    def name_in_messages(cls, prefix: str, owner: str) -> None:
        """Name the table (``prefix``, ``"mac.params."``) and the part that owns it (``owner``,
        ``"MAC 'csma'"``) in this class's messages (what registering a part does)."""
        cls._prefix, cls._owner = prefix, owner

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def from_table(cls, data: Any, prefix: str | None = None, owner: str | None = None) -> Params:
        """Build from a TOML-like table: unknown names are an error naming the known ones,
        missing names take their defaults, integers are accepted for floats. ``prefix`` and
        ``owner`` name the table and its part in messages (default: the class's)."""
        prefix = cls._prefix if prefix is None else prefix
        owner = cls._owner if owner is None else owner
        where = f" ({owner})" if owner else ""
        if isinstance(data, cls):
            return data
        if not isinstance(data, dict):
            raise ConfigError(f"{prefix.rstrip('.')}: expected a table, got {data!r}{where}")
        known = cls.field_names()
        unknown = sorted(set(data) - set(known))
        if unknown:
            has = ", ".join(sorted(known)) if known else "no parameters"
            hint = did_you_mean(unknown[0], known)
            raise ConfigError(f"unknown setting {prefix}{unknown[0]}{where}{hint}; it has {has}")
        hints = _hints(cls)
        values = {k: coerce(v, hints[k]) for k, v in data.items()}
        meta = {f.name: f.metadata for f in dataclasses.fields(cls)}
        for k, v in values.items():  # checked here, so that messages name this table's part
            check_value(f"{prefix}{k}", v, hints[k], meta[k], where)
        return cls(**values)

    def to_table(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class NoParams(Params):
    """The parameters of a part that has none."""
