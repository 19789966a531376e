"""Registries of the model's pluggable parts: MACs, loss models, sampling and leadership
policies.

A part is a name in the registry of its kind, a frozen parameter dataclass (a
:class:`~carrynet.params.Params`, configured as ``[mac.params]``, ``[sampling.params]``, ...)
and an implementation. Built-in parts are registered through the same functions that users
call (``carrynet.net.mac.register_mac`` and its siblings, which end here). Whether a part runs
in the compiled network kernel is recorded here, at registration, from what the part provides
(its ``compiled`` attribute); nothing else tells built-ins and user parts apart.

This module sits in the bottom layer, beside the configuration, so that the configuration can
look up a part's parameter class; the parts themselves live in :mod:`carrynet.net`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from carrynet.errors import ConfigError
from carrynet.params import NoParams, Params

#: Registry kinds and how messages name them.
KINDS = {
    "mac": "MAC",
    "loss": "loss model",
    "sampling": "sampling policy",
    "leadership": "leadership policy",
}
#: Where each kind is configured: (section, field that names the part, its parameter table).
CONFIG_KEYS = {
    "mac": ("mac", "name", "params"),
    "loss": ("channel", "loss_model", "loss_params"),
    "sampling": ("sampling", "policy", "params"),
    "leadership": ("leadership", "policy", "params"),
}


@dataclass(frozen=True)
class Part:
    """One registered part: its kind, name, parameter class and implementation, and whether
    the implementation has a compiled form (``impl.compiled`` is not None)."""

    kind: str
    name: str
    params: type[Params]
    impl: Any
    compiled: bool

    @property
    def label(self) -> str:
        """``"MAC 'csma'"``: how messages name the part."""
        return f"{KINDS[self.kind]} {self.name!r}"


class Registry:
    """Name -> :class:`Part` for one kind; a later registration under a name replaces it."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._parts: dict[str, Part] = {}

    def register(self, name: str, impl: Any, params: type[Params] | None = None) -> Part:
        """Register ``impl`` under ``name`` with parameter class ``params`` (default
        ``impl.Params``, else no parameters)."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"a {KINDS[self.kind]} needs a non-empty name, got {name!r}")
        params = params or getattr(impl, "Params", None) or NoParams
        if not (isinstance(params, type) and issubclass(params, Params)):
            raise TypeError(
                f"{KINDS[self.kind]} {name!r}: Params must be a frozen dataclass deriving from "
                f"carrynet.params.Params, got {params!r}"
            )
        if params is not NoParams:  # NoParams has no fields, so no message needs the names
            section, _, table = CONFIG_KEYS[self.kind]
            params._prefix = f"{section}.{table}."
            params._owner = f"{KINDS[self.kind]} {name!r}"
        part = Part(self.kind, name, params, impl, getattr(impl, "compiled", None) is not None)
        self._parts[name] = part
        return part

    def get(self, name: str) -> Part:
        try:
            return self._parts[name]
        except KeyError:
            section, field, _ = CONFIG_KEYS[self.kind]
            raise ConfigError(
                f"{section}.{field}={name!r} is not a registered {KINDS[self.kind]}; choose one of "
                f"{', '.join(sorted(self._parts))} (or load yours with --plugin)"
            ) from None

    def names(self) -> list[str]:
        return sorted(self._parts)

    def __contains__(self, name: object) -> bool:
        return name in self._parts


REGISTRIES: dict[str, Registry] = {kind: Registry(kind) for kind in KINDS}


def registry(kind: str) -> Registry:
    return REGISTRIES[kind]


def lookup(kind: str, name: str) -> Part:
    """The part ``name`` of ``kind``; a :class:`ConfigError` that lists the choices if absent."""
    return REGISTRIES[kind].get(name)
