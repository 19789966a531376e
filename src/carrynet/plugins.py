"""Loading users' parts: from a module or a file named on the command line (``--plugin``), and
from the ``carrynet.plugins`` entry-point group of installed packages.

A plugin is a Python module that registers parts when it is imported (``register_mac``,
``register_sampling``, ``register_leadership``, ``register_loss``, ``register_profile``). An
entry point may also name a function, which is called once after loading. Loading is
idempotent: a plugin already loaded in this process is not loaded again, so the study's worker
processes can be handed the same list.

- Every failure of a plugin, ``SystemExit`` and ``KeyboardInterrupt`` included, is a one-line
  :class:`ConfigError` naming the plugin.
- What a plugin prints while it is imported goes to stderr, never to stdout (where
  ``--json -`` writes).
- Each plugin is known by the sha256 of its files (:func:`plugin_sha256`), recorded in a
  store's binding and in every part it registers (:func:`identities`).
- Entry points are loaded lazily (:func:`enable_entry_points`): at the first lookup of a part,
  so that ``--help``, ``--version``, ``verify`` and ``report`` never import them.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import importlib.util
import signal
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

from carrynet import parts
from carrynet.errors import ConfigError

ENTRY_POINT_GROUP = "carrynet.plugins"
#: sha256 of each plugin loaded in this process: label -> hex digest, in load order.
_LOADED: dict[str, str] = {}
_ENTRY_POINTS_ENABLED: list[bool] = []
#: Module name (or package prefix) of each plugin loaded -> its label, for :func:`blame`.
_MODULES: dict[str, str] = {}


# ---- identity: the content of a plugin, not its path ------------------------------------------
def _files_sha256(files: list[tuple[str, Path]]) -> str:
    h = hashlib.sha256()
    for rel, path in sorted(files):
        h.update(rel.encode() + b"\0" + hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()


def module_files(name: str) -> list[tuple[str, Path]]:
    """The files of the module ``name``'s top-level package (every ``.py`` file under it), or
    its own file for a single module; ``[]`` when it has no file (a namespace or built-in)."""
    top = name.split(".")[0]
    spec = importlib.util.find_spec(top)
    if spec is None or spec.origin is None or not Path(spec.origin).is_file():
        return []
    origin = Path(spec.origin)
    if spec.submodule_search_locations:  # a package: all of its Python files
        root = origin.parent
        return [(p.relative_to(root).as_posix(), p) for p in root.rglob("*.py") if p.is_file()]
    return [(origin.name, origin)]


def plugin_sha256(spec: str) -> str:
    """sha256 (hex) of the plugin ``spec``'s files: the file of a ``.py`` plugin, every
    Python file of a module's top-level package. A moved or renamed file keeps its hash; an
    edited one does not."""
    path = Path(spec).expanduser()
    if spec.endswith(".py") or path.is_file():
        return _files_sha256([("plugin.py", path.resolve())])
    return _files_sha256(module_files(spec))


def label(spec: str) -> str:
    """How records name the plugin ``spec``: its file name, or its module name."""
    path = Path(spec)
    return path.name if (spec.endswith(".py") or path.is_file()) else spec


def identities(specs: Iterable[str]) -> list[dict[str, str]]:
    """``[{"plugin": label, "sha256": ...}]`` for the ``--plugin`` ``specs`` and every entry
    point loaded in this process: what a store's binding records about its plugins."""
    out = [{"plugin": label(s), "sha256": plugin_sha256(s)} for s in specs]
    out += [
        {"plugin": name, "sha256": sha}
        for name, sha in _LOADED.items()
        if name.startswith("entry point ")
    ]
    return out


# ---- loading ----------------------------------------------------------------------------------
@contextlib.contextmanager
def _sigint_seen() -> Iterator[list[bool]]:
    """A list that holds True once a real SIGINT (Ctrl-C) arrived inside the block, which
    still interrupts as before: a KeyboardInterrupt a plugin raises itself is the plugin's
    failure, one the user's Ctrl-C raises is an interrupt."""
    seen: list[bool] = []
    old: Any = None
    try:
        old = signal.getsignal(signal.SIGINT)

        def handler(signum: int, frame: Any) -> None:
            seen.append(True)
            if callable(old):
                old(signum, frame)
            elif old != signal.SIG_IGN:
                raise KeyboardInterrupt

        signal.signal(signal.SIGINT, handler)
    except (ValueError, TypeError):  # not the main thread, or no Python-level handler
        old = None
    try:
        yield seen
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)


@contextlib.contextmanager
def _guarded(what: str, origin: str) -> Iterator[None]:
    """Import a plugin: its registrations are ``origin``'s, its prints go to stderr, and any
    exception (SystemExit, KeyboardInterrupt included) is one ConfigError naming ``what``;
    a real Ctrl-C meanwhile stays an interrupt."""
    try:
        with (
            _sigint_seen() as seen,
            contextlib.redirect_stdout(sys.stderr),
            parts.loading(origin),
        ):
            try:
                yield
            except KeyboardInterrupt:
                if seen:
                    raise _Interrupted from None
                raise
    except _Interrupted:
        raise KeyboardInterrupt from None
    except ConfigError as exc:
        raise ConfigError(f"{what}: {exc}") from None
    except ModuleNotFoundError as exc:
        raise ConfigError(f"{what}: {exc} (give a module name or a .py file)") from None
    except SystemExit as exc:
        raise ConfigError(f"{what}: loading failed: it called sys.exit({exc.code!r})") from None
    except KeyboardInterrupt:
        raise ConfigError(f"{what}: loading failed: KeyboardInterrupt while importing") from None
    except BaseException as exc:  # noqa: BLE001 - the user's code: one line, never a traceback
        raise ConfigError(f"{what}: loading failed: {type(exc).__name__}: {exc}") from None


class _Interrupted(BaseException):  # noqa: N818 - internal: a real Ctrl-C, passed through
    """A real Ctrl-C during a plugin's import (see :func:`_sigint_seen`)."""


def _from_file(path: Path, what: str, origin: str) -> ModuleType:
    name = "carrynet_plugin_" + hashlib.sha256(str(path).encode()).hexdigest()[:12]
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"{what}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        with _guarded(what, origin):
            spec.loader.exec_module(module)
    except ConfigError:
        del sys.modules[name]
        raise
    return module


def _origin(name: str, sha: str) -> str:
    return f"plugin {name} (sha256 {sha[:12]})"


def load_plugin(spec: str) -> ModuleType:
    """Import the plugin ``spec``: a path to a ``.py`` file, or a module name
    (``my_package.carrynet_parts``). Any error is a one-line :class:`ConfigError`."""
    enable_entry_points()
    what = f"--plugin {spec}"
    path = Path(spec).expanduser()
    if spec.endswith(".py") or path.is_file():
        if not path.is_file():
            raise ConfigError(f"{what}: no such file")
        path = path.resolve()
        try:
            sha = plugin_sha256(str(path))
        except OSError as exc:
            raise ConfigError(f"{what}: cannot read it: {exc.strerror or exc}") from None
        module = _from_file(path, what, _origin(path.name, sha))
    else:
        if spec in sys.modules:
            return sys.modules[spec]
        with _guarded(what, "plugin " + spec):
            sha = plugin_sha256(spec)
        with _guarded(what, _origin(spec, sha)):
            module = importlib.import_module(spec)
    _LOADED.setdefault(label(spec), sha)
    _MODULES[module.__name__] = label(spec)
    return module


def load_plugins(specs: Iterable[str]) -> list[ModuleType]:
    """:func:`load_plugin` for each spec, in order."""
    return [load_plugin(s) for s in specs]


def load_entry_points() -> list[str]:
    """Load every ``carrynet.plugins`` entry point of the installed packages (calling it if
    it names a function); returns their names. A failure is a one-line ConfigError naming the
    entry point."""
    import importlib.metadata  # here, not at the top: it costs a tenth of a second

    names = []
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        what = f"entry point {ep.name} ({ep.value}) of group {ENTRY_POINT_GROUP}"
        key = f"entry point {ep.name}"
        if key not in _LOADED:
            module = ep.value.split(":")[0].strip()
            with _guarded(what, f"plugin {key}"):
                sha = _files_sha256(module_files(module))
            with _guarded(what, _origin(key, sha)):
                obj: Any = ep.load()
                if callable(obj) and not isinstance(obj, type):
                    obj()
            _LOADED[key] = sha
            _MODULES[module] = key
        names.append(ep.name)
    return names


def enable_entry_points() -> None:
    """Load the entry points lazily: once, just before the first lookup of a part (so a
    broken one fails only the commands that resolve a configuration)."""
    if not _ENTRY_POINTS_ENABLED:
        _ENTRY_POINTS_ENABLED.append(True)
        parts.on_first_lookup(_load_entry_points_hook)


def _load_entry_points_hook() -> None:
    load_entry_points()


def blame(exc: BaseException) -> str | None:
    """``"plugin x.py (at x.py:12)"`` when the innermost frame of ``exc``'s traceback that
    belongs to a loaded plugin's module (or its package) exists: the failure is the plugin's,
    not carrynet's. None otherwise."""
    found = None
    tb = exc.__traceback__
    while tb is not None:
        name = tb.tb_frame.f_globals.get("__name__", "")
        for mod, who in _MODULES.items():
            if name == mod or name.startswith(mod.split(".")[0] + "."):
                code = tb.tb_frame.f_code
                found = f"{who} (at {Path(code.co_filename).name}:{tb.tb_lineno})"
        tb = tb.tb_next
    return found
