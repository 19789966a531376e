"""Loading users' parts: from a module or a file named on the command line (``--plugin``), and
from the ``carrynet.plugins`` entry-point group of installed packages.

A plugin is a Python module that registers parts when it is imported (``register_mac``,
``register_sampling``, ``register_leadership``, ``register_loss``, ``register_profile``). An
entry point may also name a function, which is called once after loading. Loading is
idempotent: a plugin already loaded in this process is not loaded again, so the study's worker
processes can be handed the same list.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType

from carrynet.errors import ConfigError

ENTRY_POINT_GROUP = "carrynet.plugins"


def _from_file(path: Path) -> ModuleType:
    name = "carrynet_plugin_" + hashlib.sha256(str(path).encode()).hexdigest()[:12]
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"--plugin {path}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception:
        del sys.modules[name]
        raise
    return module


def load_plugin(spec: str) -> ModuleType:
    """Import the plugin ``spec``: a path to a ``.py`` file, or a module name
    (``my_package.carrynet_parts``). Any error is a one-line :class:`ConfigError`."""
    path = Path(spec).expanduser()
    try:
        if spec.endswith(".py") or path.is_file():
            if not path.is_file():
                raise ConfigError(f"--plugin {spec}: no such file")
            return _from_file(path.resolve())
        return importlib.import_module(spec)
    except ConfigError:
        raise
    except ModuleNotFoundError as exc:
        raise ConfigError(f"--plugin {spec}: {exc} (give a module name or a .py file)") from None
    except Exception as exc:  # noqa: BLE001 - the user's code: one line, never a traceback
        raise ConfigError(f"--plugin {spec}: loading failed: {type(exc).__name__}: {exc}") from None


def load_plugins(specs: Iterable[str]) -> list[ModuleType]:
    """:func:`load_plugin` for each spec, in order."""
    return [load_plugin(s) for s in specs]


def load_entry_points() -> list[str]:
    """Load every ``carrynet.plugins`` entry point of the installed packages (calling it if
    it names a function); returns their names."""
    import importlib.metadata  # here, not at the top: it costs a tenth of a second

    names = []
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            obj = ep.load()
            if callable(obj) and not isinstance(obj, type):
                obj()
        except Exception as exc:  # noqa: BLE001 - someone else's package: say which
            raise ConfigError(
                f"entry point {ep.name} ({ep.value}) of group {ENTRY_POINT_GROUP} failed: "
                f"{type(exc).__name__}: {exc}"
            ) from None
        names.append(ep.name)
    return names
