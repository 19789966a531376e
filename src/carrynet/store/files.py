"""Atomic files and plain JSON: every file of the store is written to a temporary file in the
same directory, fsynced and moved into place with :func:`os.replace`, so a reader never sees
half a file and a writer killed at any moment leaves at most a ``.<name>.<random>.tmp`` file
(``.<name>.<pid>-<k>.tmp`` for a file written without fsync, :func:`atomic_write_bytes`).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import itertools
import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from carrynet import interrupts
from carrynet.store.oserrors import with_path
from carrynet.store.safeio import UnsafeFile, read_bytes

if TYPE_CHECKING:  # pandas is imported where a frame is written: writing JSON needs none
    import pandas as pd

TMP_SUFFIX = ".tmp"
_UMASK = os.umask(0)
os.umask(_UMASK)


def _json_default(o: Any) -> Any:
    if hasattr(o, "item"):  # numpy scalars
        return o.item()
    if hasattr(o, "tolist"):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def canonical_json(obj: Any) -> str:
    """Canonical JSON: sorted keys, no whitespace, floats by ``repr`` (shortest round trip)."""
    return json.dumps(
        obj, sort_keys=True, separators=(",", ":"), allow_nan=True, default=_json_default
    )


_PLAIN = (str, int, bool, type(None))


def json_clean(v: Any) -> Any:
    """Plain JSON values: numpy -> Python, non-finite floats -> None, tuples -> lists."""
    t = type(v)  # the plain kinds first (exact types: numpy's float64 is a float subclass)
    if t in _PLAIN:
        return v
    if t is float:
        return v if math.isfinite(v) else None
    if t is dict:
        return {(k if type(k) is str else str(k)): json_clean(x) for k, x in v.items()}
    if t is list:
        return [json_clean(x) for x in v]
    if hasattr(v, "item") and not isinstance(v, (list, dict, str)):
        v = v.item() if getattr(v, "ndim", 0) == 0 else v.tolist()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {str(k): json_clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_clean(x) for x in v]
    return v


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def atomic_write(
    path: str | Path, write: Callable[[IO[bytes]], Any], *, durable: bool = True
) -> None:
    """Write ``path`` atomically: ``write(binary file object)`` fills a temporary file in the
    same directory, which is fsynced and then moved over ``path`` with :func:`os.replace`.

    ``durable=False`` skips the two fsyncs (file and directory): the move stays atomic (a
    killed writer leaves the old file or the new one, never half of one), but after a power
    loss the file may be missing or torn. For a run's own files, whose record carries their
    sizes and checksums (:mod:`carrynet.store.integrity`), that is found and the run redone."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TMP_SUFFIX, dir=path.parent)
    interrupts.remove_on_exit(tmp)  # a second Ctrl-C ends the process: no temp file left
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600; results are for sharing
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            if durable:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:  # a full disk, a size limit: name the file being written
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise with_path(exc, path) from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    finally:
        interrupts.forget(tmp)
    if durable:
        _fsync_dir(path.parent)


def atomic_write_text(path: str | Path, text: str, *, durable: bool = True) -> None:
    """:func:`atomic_write` of UTF-8 ``text`` (:func:`atomic_write_bytes`)."""
    atomic_write_bytes(path, text.encode(), durable=durable)


def atomic_write_json(
    path: str | Path, obj: Any, *, durable: bool = True, clean: bool = True, indent: bool = True
) -> None:
    """:func:`atomic_write` of ``obj`` as indented JSON (:func:`json_clean` first: NaN -> null;
    ``clean=False``: ``obj`` is clean already; ``indent=False``: on one line, which the C
    encoder writes several times faster, for the run records)."""
    obj = json_clean(obj) if clean else obj
    if indent:
        text = json.dumps(obj, indent=1, sort_keys=False, allow_nan=False)
    else:
        text = json.dumps(obj, separators=(",", ":"), sort_keys=False, allow_nan=False)
    atomic_write_text(path, text + "\n", durable=durable)


def _arrow_table(df: pd.DataFrame, columns: list[Any] | None = None) -> Any:
    """``df`` (numeric and categorical columns, a plain index) as a pyarrow Table, column by
    column: what ``Table.from_pandas`` gives without its per-column inspection (most of a
    small frame's write), and without the pandas metadata (the frame reads back the same:
    categorical columns are dictionary columns, the index is not stored). None when a column
    is of another kind."""
    import pandas as pd
    import pyarrow as pa

    cols = {}
    for c, values in zip(_names(df), columns or _columns(df), strict=True):
        dtype = values.dtype
        if isinstance(dtype, pd.CategoricalDtype):
            cats = pa.array([str(x) for x in values.categories], type=pa.string())
            cols[c] = pa.DictionaryArray.from_arrays(pa.array(values.codes), cats)
        elif dtype.kind in "fiub":
            cols[c] = pa.array(values)
        else:
            return None
    return pa.table(cols)


def _names(df: pd.DataFrame) -> list[str]:
    """The column names as strings (through an object array: iterating a string Index
    of pandas 3 boxes each name through Arrow, a millisecond a frame)."""
    return [str(c) for c in df.columns.to_numpy(dtype=object).tolist()]


def _columns(df: pd.DataFrame) -> list[Any]:
    """Each column's values (a numpy array, or a Categorical) as the frame holds them:
    pandas' own block accessor where it has one (``df[c]`` and ``df.dtypes`` build Series,
    most of a small frame's conversion), else each column's ``.array``."""
    get = getattr(df, "_get_column_array", None)
    if get is not None:
        return [get(i) for i in range(df.shape[1])]
    return [df.iloc[:, i].array for i in range(df.shape[1])]  # pragma: no cover


def parquet_bytes(df: pd.DataFrame, *, floats_split: bool = False) -> bytes:
    """``df`` as zstd Parquet bytes. ``floats_split``: float columns without dictionary
    encoding and with byte-stream-split encoding, which lets zstd compress float series about
    three times better (the per-run traces, series and packet logs)."""
    kw: dict[str, Any] = {}
    columns = _columns(df) if floats_split else None
    if columns is not None:  # a run's own file: read whole, never filtered (no statistics)
        names = _names(df)
        floats = [c for c, v in zip(names, columns, strict=True) if v.dtype.kind == "f"]
        kw = {"use_dictionary": [c for c in names if c not in floats],
              "use_byte_stream_split": floats or False, "write_statistics": False}  # fmt: skip
    table = _arrow_table(df, columns) if columns is not None else None
    if table is None:
        buf = io.BytesIO()
        df.to_parquet(buf, index=False, compression="zstd", **kw)
        return buf.getvalue()
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = pa.BufferOutputStream()  # Arrow's own buffer: no Python file object written to
    pq.write_table(table, out, compression="zstd", **kw)
    return out.getvalue().to_pybytes()


def atomic_write_bytes(path: str | Path, data: bytes, *, durable: bool = True) -> None:
    """:func:`atomic_write` of ``data``; ``durable=False`` (a run's own files) in the fewest
    system calls (:func:`_replace_fast`), with the same guarantees."""
    if durable or not _replace_fast(path, data):
        atomic_write(path, lambda fh: fh.write(data), durable=durable)


_counter = itertools.count()


def _replace_fast(path: str | Path, data: bytes) -> bool:
    """:func:`atomic_write` of ``data`` without its fsyncs, in four system calls: the
    temporary file ``.<name>.<pid>-<k>.tmp`` (this process's own name, so no random name
    is drawn) opened exclusively with its mode at once (``0666`` less the umask, what
    :func:`atomic_write` sets), written, closed and moved over ``path``. Returns False,
    having written nothing, when that name is taken or the directory is missing (then
    :func:`atomic_write` does it)."""
    path = os.fspath(path)
    head, name = os.path.split(path)
    tmp = os.path.join(head, f".{name}.{os.getpid()}-{next(_counter)}{TMP_SUFFIX}")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _O_CLOEXEC, 0o666)
    except (FileExistsError, FileNotFoundError):
        return False
    except OSError as exc:
        raise with_path(exc, Path(path)) from None
    interrupts.remove_on_exit(tmp)  # a second Ctrl-C ends the process: no temp file left
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view) :]
        os.close(fd)
        fd = -1
        os.replace(tmp, path)
    except BaseException as exc:
        if fd >= 0:
            os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):  # a full disk, a size limit: name the file being written
            raise with_path(exc, Path(path)) from None
        raise
    finally:
        interrupts.forget(tmp)
    return True


_O_CLOEXEC = getattr(os, "O_CLOEXEC", 0)


def atomic_write_parquet(path: str | Path, df: pd.DataFrame, *, floats_split: bool = False) -> str:
    """Write ``df`` as zstd Parquet (:func:`parquet_bytes`), atomically; returns the sha256
    (hex) of the bytes written."""
    data = parquet_bytes(df, floats_split=floats_split)
    atomic_write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()


def read_json(path: Path) -> Any | None:
    """The JSON in ``path``, or None when it is missing, does not parse (a torn file) or is
    not a regular file of a sane size (a FIFO, a device: never opened to wait or read without
    end; :mod:`carrynet.store.safeio`)."""
    try:
        return json.loads(read_bytes(path))
    except (OSError, ValueError, UnsafeFile):
        return None
