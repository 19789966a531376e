"""The result store: one directory per study, one record per run, atomic files.

Modules, one concept each (the layout and columns are described in docs/experiments.md):

- :mod:`.layout`: where each file is, the run key;
- :mod:`.files`: atomic writes, canonical and plain JSON;
- :mod:`.writer`: :class:`StoreWriter`, what a study writes (per-run files, tables, manifest);
- :mod:`.tables`: the builders of ``runs.parquet`` and ``summary.parquet``;
- :mod:`.stats`: means, t intervals, paired differences, bands, bootstrap;
- :mod:`.reader`: :class:`StoreReader`, the read-only view the report uses;
- :mod:`.integrity`: the checksums of a run's record and files, when a run is finished, the
  quarantine of files that do not verify;
- :mod:`.index`: ``index.json``, what a resume needs of each verified run without reading
  it again;
- :mod:`.verify`: ``carrynet verify``, the check of a whole store.

The store sits between the simulation and the experiments: it imports neither
:mod:`carrynet.api` nor :mod:`carrynet.experiments` (a run's configuration is a plain dict).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from carrynet.store.layout import Layout, run_key
    from carrynet.store.reader import StoreReader
    from carrynet.store.writer import StoreWriter

#: public name -> the module that defines it, imported on first use (PEP 562): a command that
#: needs only a light module of the store (``paths``, ``lock``) does not import pandas
_LAZY = {
    "Layout": "carrynet.store.layout",
    "run_key": "carrynet.store.layout",
    "StoreReader": "carrynet.store.reader",
    "StoreWriter": "carrynet.store.writer",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


__all__ = ["Layout", "StoreReader", "StoreWriter", "run_key"]
