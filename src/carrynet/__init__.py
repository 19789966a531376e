"""carrynet: communications-control co-design for cooperative multi-robot transport.

>>> import carrynet
>>> res = carrynet.run("S2", profile="harsh", seed=1, comm_only=True)  # doctest: +SKIP

The names below are loaded on first use (PEP 562): ``import carrynet`` itself imports no
numerical library, so that a command imports only what it runs (docs/experiments.md,
"Startup"), and the ``carrynet`` command can handle a Ctrl-C before the seconds the
simulator's imports take.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from carrynet import parts as _parts
from carrynet._version import __version__

if TYPE_CHECKING:
    from carrynet.api import RunResult, run, run_config
    from carrynet.config import RunConfig
    from carrynet.cosim import Plants
    from carrynet.experiments.study import reproduce, sweep
    from carrynet.scenarios import scenario_config

#: public name -> the module that defines it
_LAZY = {
    "Plants": "carrynet.cosim",
    "RunConfig": "carrynet.config",
    "RunResult": "carrynet.api",
    "reproduce": "carrynet.experiments.study",
    "run": "carrynet.api",
    "run_config": "carrynet.api",
    "scenario_config": "carrynet.scenarios",
    "sweep": "carrynet.experiments.study",
}


def _register_builtin_parts() -> None:
    """carrynet's own MACs, loss models, sampling and leadership policies, registered before
    the first lookup of any part, so that ``carrynet.scenario_config("S2")`` works without
    importing :mod:`carrynet.net` first."""
    importlib.import_module("carrynet.net")


_parts.on_first_lookup(_register_builtin_parts)


def __getattr__(name: str) -> Any:
    """A public name, imported from its module on first use (then cached in the package);
    a submodule (``carrynet.gym``) imported when asked for."""
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    try:
        return importlib.import_module(f"{__name__}.{name}")
    except ModuleNotFoundError as exc:
        if exc.name != f"{__name__}.{name}":
            raise
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "Plants",
    "RunConfig",
    "RunResult",
    "__version__",
    "reproduce",
    "run",
    "run_config",
    "scenario_config",
    "sweep",
]
