"""ns-3 in this process: imported once (cling compiles its headers, ~15-80 s), carrynet's C++
helper (``helper.cc``) compiled once, every episode after that a fresh topology in the same
process (``Simulator::Destroy`` between episodes).

While ns-3 loads, and while an episode runs, the C-level stderr (file descriptor 2) goes to a
log file (:func:`log_path`): cppyy prints ``[runStaticInitializersOnce]: Failed to materialize
symbols`` lines at import (harmless, cppyy issue 156) and ns-3 may write warnings; none of it
reaches the user's terminal. A failure names that file.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import sys
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from carrynet.errors import ConfigError, SimulationError

#: The install hint of every "ns-3 is missing" message.
INSTALL_HINT = 'pip install -e ".[ns3]"'
_HELPER = Path(__file__).with_name("helper.cc")
#: Per process: the cppyy module once ns-3 and the helper are loaded (ns-3 cannot be
#: unloaded or loaded twice, so this one piece of state lives in the module).
_LOADED: dict[str, Any] = {}
#: ns-3's simulator is one per process: episodes in one process run one at a time.
EPISODE_LOCK = threading.Lock()


class Ns3Failure(SimulationError):
    """ns-3 failed during a run; the message names the log file."""


def installed() -> bool:
    """True when the ``ns3`` wheel is importable (nothing is imported)."""
    return importlib.util.find_spec("ns3") is not None


def check_installed() -> None:
    """ConfigError (exit 2, one line) naming the install command when ns-3 is missing."""
    if not installed():
        raise ConfigError(
            f"network.simulator=ns3 needs ns-3, which is not installed: {INSTALL_HINT}"
        )


def log_path() -> Path:
    """This process's ns-3 log: ``$CARRYNET_LOG_DIR`` else ``~/.cache/carrynet/logs`` (the temp
    dir when that is not writable), ``ns3-<pid>.log``."""
    if os.environ.get("CARRYNET_LOG_DIR"):
        root = Path(os.environ["CARRYNET_LOG_DIR"])
    else:
        cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        root = Path(cache) / "carrynet" / "logs"
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError:
        root = Path(tempfile.gettempdir())
    return root / f"ns3-{os.getpid()}.log"


@contextlib.contextmanager
def stderr_to_log(log: Any = None) -> Iterator[Path]:
    """File descriptor 2 (C and C++ writes) appended to :func:`log_path` inside the block
    (to the open binary file ``log`` when given: no open per block)."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with contextlib.ExitStack() as stack:
            if log is None:
                log = stack.enter_context(open(log_path(), "ab"))
            os.dup2(log.fileno(), 2)
            try:
                yield Path(log.name)
            finally:
                with contextlib.suppress(Exception):
                    sys.stderr.flush()
                os.dup2(saved, 2)
    finally:
        os.close(saved)


def load() -> Any:
    """The ``cppyy`` module with ns-3 and carrynet's helper loaded (once per process).
    ConfigError when ns-3 is not installed; :class:`Ns3Failure` when it does not load."""
    if "cppyy" in _LOADED:
        return _LOADED["cppyy"]
    check_installed()
    with stderr_to_log() as path:
        try:
            import cppyy
            from ns import ns  # noqa: F401  (loads every ns-3 module into cling)

            cppyy.cppdef(_HELPER.read_text())
        except BaseException as exc:  # noqa: BLE001 - cling raises odd types; exit() too
            raise Ns3Failure(
                f"ns-3 failed to load ({type(exc).__name__}); its log: {path}"
            ) from None
    _LOADED["cppyy"] = cppyy
    return cppyy


def loaded() -> bool:
    """True when this process has loaded ns-3 already."""
    return "cppyy" in _LOADED
