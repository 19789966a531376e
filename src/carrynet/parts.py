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

Each part records where it came from (``origin``: None for carrynet's own, else the plugin
that registered it, with its content hash). A name is registered once: registering it again
from elsewhere is a one-line :class:`ConfigError`, unless the call says ``replace=True``,
which may replace a built-in part (never another plugin's, so that results never depend on the
order plugins load in); the part then records what it replaced, and every result says so.
Entry-point plugins are loaded lazily, at the first lookup (:func:`on_first_lookup`).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, ClassVar

from carrynet.errors import ConfigError
from carrynet.names import check_name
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
    """One registered part: its kind, name, parameter class and implementation, whether
    the implementation has a compiled form (``impl.compiled`` is not None), where it came
    from (``origin``: None for carrynet's own) and the origin of the part it replaced
    (``replaced``: ``"built-in"``, or None when it replaced nothing)."""

    kind: str
    name: str
    params: type[Params]
    impl: Any
    compiled: bool
    origin: str | None = None
    replaced: str | None = None

    @property
    def label(self) -> str:
        """``"MAC 'csma'"``: how messages name the part."""
        return f"{KINDS[self.kind]} {self.name!r}"

    @property
    def provenance(self) -> str | None:
        """None for a built-in part; else ``"plugin X"``, with ``", replacing the built-in"``
        when it replaced one (what every result that uses such a part records)."""
        if self.origin is None:
            return None
        return self.origin + (f", replacing the {self.replaced}" if self.replaced else "")


#: The plugins being imported, innermost last (:func:`loading`); their registrations are theirs.
_LOADING: list[str] = []
#: Called once, before the first lookup (the lazy loading of entry-point plugins).
_FIRST_LOOKUP: list[Callable[[], None]] = []


@contextlib.contextmanager
def loading(origin: str) -> Iterator[None]:
    """Parts registered inside this block come from the plugin ``origin`` (``"plugin x.py
    (sha256 ...)"``); :mod:`carrynet.plugins` wraps every import of a plugin in it."""
    _LOADING.append(origin)
    try:
        yield
    finally:
        _LOADING.pop()


def on_first_lookup(hook: Callable[[], None]) -> None:
    """Run ``hook`` once, before the next lookup of any part (it may register parts)."""
    _FIRST_LOOKUP.append(hook)


def _run_first_lookup_hooks() -> None:
    while _FIRST_LOOKUP:
        _FIRST_LOOKUP.pop(0)()


def _origin_of(impl: Any) -> str | None:
    """Where a registration comes from: the plugin being loaded, else the module that
    defines ``impl`` (None for carrynet's own modules)."""
    if _LOADING:
        return _LOADING[-1]
    module = getattr(impl, "__module__", None) or type(impl).__module__ or "?"
    if module == "carrynet" or module.startswith("carrynet."):
        return None
    return f"module {module}"


class Registry:
    """Name -> :class:`Part` for one kind; a name is registered once (see the module
    docstring for ``replace``)."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._parts: dict[str, Part] = {}

    def register(
        self, name: str, impl: Any, params: type[Params] | None = None, *, replace: bool = False
    ) -> Part:
        """Register ``impl`` under ``name`` with parameter class ``params`` (default
        ``impl.Params``, else no parameters). A name already registered from elsewhere is a
        :class:`ConfigError` unless ``replace`` (a built-in part only); registering it again
        from the same origin (a module imported again) replaces it."""
        what = KINDS[self.kind]
        check_name(name, what)
        params = params or getattr(impl, "Params", None) or NoParams
        if not (isinstance(params, type) and issubclass(params, Params)):
            raise ConfigError(
                f"{what} {name!r}: Params must be a frozen dataclass deriving from "
                f"carrynet.params.Params, got {params!r}"
            )
        origin, replaced = _origin_of(impl), None
        old = self._parts.get(name)
        if old is not None and old.origin != origin:
            where = old.origin or "carrynet (built-in)"
            if not replace:
                raise ConfigError(
                    f"{what} {name!r} is already registered by {where}; register yours under "
                    "another name, or say register(..., replace=True) to replace a built-in part"
                )
            if old.origin is not None:
                raise ConfigError(
                    f"{what} {name!r} is already registered by {where}; a plugin may replace "
                    "only a built-in part, never another plugin's (the result would depend on "
                    "the order they load in)"
                )
            replaced = "built-in"
        elif old is not None:
            replaced = old.replaced
        if params is not NoParams:  # NoParams has no fields, so no message needs the names
            section, _, table = CONFIG_KEYS[self.kind]
            params.name_in_messages(f"{section}.{table}.", f"{what} {name!r}")
        compiled = getattr(impl, "compiled", None) is not None
        part = Part(self.kind, name, params, impl, compiled, origin, replaced)
        self._parts[name] = part  # registered first: the checks resolve a config naming it
        try:
            for check in _CHECKS:
                check(part)
        except BaseException:
            if old is None:
                del self._parts[name]
            else:
                self._parts[name] = old
            raise
        return part

    def get(self, name: str) -> Part:
        _run_first_lookup_hooks()
        try:
            return self._parts[name]
        except KeyError:
            section, field, _ = CONFIG_KEYS[self.kind]
            raise ConfigError(
                f"{section}.{field}={name!r} is not a registered {KINDS[self.kind]}; choose one of "
                f"{', '.join(sorted(self._parts))} (or load yours with --plugin)"
            ) from None

    def registered(self) -> list[Part]:
        """Every part registered so far, in registration order (the entry points that are
        not loaded yet are not loaded for it)."""
        return list(self._parts.values())

    def names(self) -> list[str]:
        _run_first_lookup_hooks()
        return sorted(self._parts)

    def __contains__(self, name: object) -> bool:
        _run_first_lookup_hooks()
        return name in self._parts


#: The cheap checks run on every registration (``check(part)`` raises a ConfigError naming
#: the rule); :mod:`carrynet.net.checkpart` adds them.
_CHECKS: list[Callable[[Part], None]] = []


def add_registration_check(check: Callable[[Part], None]) -> None:
    """Run ``check(part)`` on every part registered from now on (it raises to refuse)."""
    _CHECKS.append(check)


REGISTRIES: dict[str, Registry] = {kind: Registry(kind) for kind in KINDS}


def registry(kind: str) -> Registry:
    return REGISTRIES[kind]


def lookup(kind: str, name: str) -> Part:
    """The part ``name`` of ``kind``; a :class:`ConfigError` that lists the choices if absent."""
    return REGISTRIES[kind].get(name)


class PartHolder:
    """Mixin of a frozen configuration section that names a part (:mod:`carrynet.config`'s
    ``mac``, ``channel``, ``sampling``, ``leadership``): its :attr:`part`, looked up once, when
    the section is built (:meth:`resolve_part`, the one place a configuration consults the
    registry), and kept beside the fields (not a field: equality, hashing and the dictionary
    form see only the name). A pickled section carries the name, not the part: unpickling
    resolves it again, in a process that must have loaded the same plugins."""

    #: the registry kind; the section names its part in the field ``CONFIG_KEYS[kind][1]``
    _kind: ClassVar[str] = ""

    def resolve_part(self) -> Part:
        """Look up the part this section names and keep it (a ConfigError if unknown)."""
        part = lookup(self._kind, getattr(self, CONFIG_KEYS[self._kind][1]))
        object.__setattr__(self, "_part", part)
        return part

    @property
    def part(self) -> Part:
        """The registered part this section names (resolved when the section was built)."""
        return self._part

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "_part"}  # the name, not the part

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.resolve_part()
