"""The on-disk cache of the part wrappers (:mod:`carrynet.net.compiled`): a part's ``cfunc``
compiles once per change of its code, not once per process.

numba's own ``cache=True`` cannot key a wrapper made inside a function: the key of a closure
holds the part's dispatcher, which pickles differently in every process, and numba never sees
a change in a function that the cached one calls. So each wrapper is written as a small
module of its own, ``<cache dir>/<kind>_<key>.py``, whose name carries :func:`part_key`: the
sha256 of the wrapper's source, of carrynet's files that the wrapper's code depends on, of
the numba and Python versions, and of the part's code with everything it reaches
(:func:`code_digest`: the source file of every function it calls, the files of the modules
it reads attributes of, the values of the constants it reads). numba's ``cache=True`` then
caches that module's ``cfunc`` next to it. A change anywhere in that code gives another key,
so another module, compiled afresh: the first run after a change of a user's part runs the
new code.

A part whose code cannot be followed (defined in an interactive session or by ``exec``, a
closure over something other than numbers, a global that is neither a function, a module, a
class nor a number) is compiled in memory as before, once per process.

Where: ``$CARRYNET_CACHE_DIR``, else ``$XDG_CACHE_HOME/carrynet`` (``~/.cache/carrynet``),
under ``parts/``; ``CARRYNET_CACHE_DIR=off`` disables it. Deleting the folder is always safe.
:func:`load_module` also serves the plant's passive-force callback, under ``physics/``
(:mod:`carrynet.physics.callback_cache`).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
import types
from pathlib import Path
from typing import Any

import numpy as np

#: Modules whose code is not followed (their version is what counts): numba caches their
#: compiled forms itself, and the numba and Python versions are in the key.
_NOT_FOLLOWED = frozenset({"numpy", "numba", "llvmlite", "math", "cmath", "builtins"})
#: carrynet's files the generated wrappers depend on (their layout of arguments).
_OWN_FILES = ("compiled.py", "packets.py", "partcache.py")


def cache_dir(sub: str = "parts") -> Path | None:
    """The folder ``sub`` of the cache (``parts``: the wrappers), or None when caching is
    off."""
    env = os.environ.get("CARRYNET_CACHE_DIR")
    if env == "off":
        return None
    if env:
        return Path(env) / sub
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "carrynet" / sub


def _file_bytes(path: str | None) -> bytes | None:
    if path is None:
        return None
    try:
        return Path(path).read_bytes()
    except OSError:
        return None


def _is_constant(v: Any) -> bool:
    """A number, string, None or a tuple of them: what numba freezes by value."""
    if isinstance(v, tuple):
        return all(_is_constant(x) for x in v)
    return isinstance(v, (bool, int, float, complex, str, bytes, type(None), np.generic))


def _all_names(code: types.CodeType) -> set[str]:
    """The global and attribute names ``code`` and its nested code objects use."""
    names = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            names |= _all_names(c)
    return names


class _Digest:
    """sha256 over the code a function reaches; ``ok`` False once something cannot be
    followed."""

    def __init__(self) -> None:
        self.h = hashlib.sha256()
        self.ok = True
        self._files: set[str] = set()
        self._seen: set[int] = set()

    def file(self, path: str | None) -> None:
        if path is None or path in self._files:
            return
        data = _file_bytes(path)
        if data is None:
            self.ok = False
            return
        self._files.add(path)
        self.h.update(f"file {path}\n".encode())
        self.h.update(hashlib.sha256(data).digest())

    def value(self, name: str, v: Any, names: set[str]) -> None:
        """One global (or closure cell) named ``name`` with value ``v``."""
        if _is_constant(v):
            self.h.update(f"const {name}={v!r}\n".encode())
        elif isinstance(v, np.ndarray):
            self.h.update(f"array {name} {v.dtype} {v.shape}\n".encode())
            self.h.update(hashlib.sha256(np.ascontiguousarray(v).tobytes()).digest())
        elif isinstance(v, types.ModuleType):
            top = v.__name__.split(".")[0]
            if top in _NOT_FOLLOWED or top in sys.builtin_module_names:
                self.h.update(f"module {v.__name__}\n".encode())
                return
            self.file(getattr(v, "__file__", None))
            for attr in sorted(names):  # ``module.attr`` reads: follow what they name
                if attr in vars(v):
                    a = vars(v)[attr]
                    if callable(a) and not isinstance(a, type):
                        self.function(a)
        elif isinstance(v, type):
            mod = sys.modules.get(v.__module__)
            top = v.__module__.split(".")[0]
            self.h.update(f"class {name} {v.__module__}.{v.__qualname__}\n".encode())
            if top not in _NOT_FOLLOWED and top != "typing" and mod is not None:
                self.file(getattr(mod, "__file__", None))
        elif callable(v):
            self.function(v)
        else:
            self.ok = False

    def function(self, fn: Any) -> None:
        """A function (or numba dispatcher) and everything it reaches."""
        py = getattr(fn, "py_func", fn)
        if isinstance(py, types.BuiltinFunctionType):
            return
        if not isinstance(py, types.FunctionType):
            mod = getattr(fn, "__module__", "") or ""
            if mod.split(".")[0] in _NOT_FOLLOWED:  # e.g. a numpy ufunc
                self.h.update(f"callable {mod}.{getattr(fn, '__name__', '?')}\n".encode())
                return
            self.ok = False
            return
        if id(py) in self._seen:
            return
        self._seen.add(id(py))
        top = (py.__module__ or "").split(".")[0]
        if top in _NOT_FOLLOWED:
            return
        try:
            src = inspect.getsourcefile(py)
        except TypeError:
            src = None
        if src is None or not os.path.isfile(src):
            self.ok = False  # exec or an interactive session: nothing to key on
            return
        self.h.update(f"function {py.__module__}.{py.__qualname__}\n".encode())
        self.h.update(py.__code__.co_code)
        self.file(src)
        names = _all_names(py.__code__)
        for i, cell in enumerate(py.__closure__ or ()):
            self.value(f"<cell {i}>", cell.cell_contents, names)
        glb = py.__globals__
        for name in sorted(names):
            if name in glb:
                self.value(name, glb[name], names)


def code_digest(fn: Any) -> str | None:
    """sha256 (hex) of ``fn``'s code and everything it reaches, or None when that cannot be
    followed (see the module's docstring)."""
    d = _Digest()
    d.function(fn)
    return d.h.hexdigest() if d.ok else None


def part_key(source: str, fn: Any) -> str | None:
    """The key of the wrapper ``source`` around ``fn`` (None: not cacheable)."""
    digest = code_digest(fn)
    if digest is None:
        return None
    import numba

    h = hashlib.sha256()
    h.update(source.encode())
    h.update(f"numba {numba.__version__} python {sys.version}\n".encode())
    here = Path(__file__).parent
    for name in _OWN_FILES:
        h.update(hashlib.sha256(_file_bytes(str(here / name)) or b"").digest())
    h.update(digest.encode())
    return h.hexdigest()[:24]


def _write_once(path: Path, text: str) -> None:
    """Write ``path`` atomically unless it already holds ``text`` (its time stamp, which
    numba's cache checks, then stays)."""
    with contextlib.suppress(OSError):
        if path.read_text() == text:
            return
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def load_wrapper(kind: str, source: str, names: dict[str, Any]) -> Any | None:
    """The ``wrapper`` of the module ``source`` (a ``kind`` wrapper around ``names["fn"]``),
    loaded from the cache folder with ``names`` as its globals; None when it cannot be
    cached (no folder, not writable, or the part's code cannot be followed)."""
    root = cache_dir()
    if root is None:
        return None
    key = part_key(source, names["fn"])
    if key is None:
        return None
    module = load_module(root, f"{kind}_{key}", source, names)
    return None if module is None else module.wrapper


def load_module(root: Path, stem: str, source: str, names: dict[str, Any]) -> Any | None:
    """The module ``<root>/<stem>.py`` holding ``source`` (written once), run with
    ``names`` as its globals and kept in ``sys.modules`` (once per process and folder); None
    when it cannot be written. ``stem`` must carry a key of everything the module depends on."""
    path = root / f"{stem}.py"
    try:
        _write_once(path, source)
    except OSError:
        return None
    modname = f"carrynet_partcache_{stem}"
    loaded = sys.modules.get(modname)
    if loaded is not None and getattr(loaded, "__file__", None) == str(path):
        return loaded
    spec = importlib.util.spec_from_file_location(modname, path)
    if spec is None or spec.loader is None:
        return None
    module = importlib.util.module_from_spec(spec)
    module.__dict__.update(names)
    sys.modules[modname] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(modname, None)
        raise
    return module
