"""Where runs execute: in-process, a local process pool, or a Dask cluster.

The unit of work is :func:`execute_run` ``(config dict, comm_only, out_dir, plugins) -> small
record``:
it runs one configuration, writes the run's files to the store itself (results stream to
disk, nothing big travels back) and returns ``{run_id, status, error, wall_s, index}``
(``index``: the run's entry for the store's index, :mod:`carrynet.store.index`). A run that
raises is recorded as failed with its error message; it never stops the others.

Executors (``--executor``):

- ``local``: :class:`concurrent.futures.ProcessPoolExecutor` with ``jobs`` processes
  (``jobs=1`` runs in this process, which also sees policies registered at run time);
- ``dask``: a :class:`dask.distributed.LocalCluster` (processes, ``n_workers=jobs``,
  ``threads_per_worker=1``);
- ``dask://HOST:PORT`` or ``tcp://HOST:PORT``: a running scheduler (``dask scheduler``); its
  workers must see ``out_dir`` at the same path (a shared file system).

Results do not depend on the executor or the number of workers: every random stream is
derived from the seed inside the configuration.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from carrynet import interrupts
from carrynet._version import __version__
from carrynet.api import run_config
from carrynet.config import from_dict
from carrynet.errors import ConfigError
from carrynet.plugins import load_plugins
from carrynet.store.files import json_clean
from carrynet.store.index import index_entry
from carrynet.store.layout import run_key
from carrynet.store.series import series_of
from carrynet.store.writer import StoreWriter

Task = tuple[dict[str, Any], bool, str, tuple[str, ...], bool]


def execute_run(
    config: dict[str, Any],
    comm_only: bool,
    out_dir: str,
    plugins: tuple[str, ...] = (),
    keep_trace: bool = True,
) -> dict[str, Any]:
    """Run one configuration and store it; returns ``{run_id, status, error, wall_s, index}``
    (``index``: :func:`carrynet.store.index.index_entry` of the record written).

    Every run stores its packet log and its binned series (:mod:`carrynet.store.series`);
    ``keep_trace`` adds the full trace.

    Any exception of the run (bad configuration found at run time, a diverging plant) gives a
    record with ``status="failed"`` and ``error="<ExceptionType>: <message>"``.
    """
    store = StoreWriter(out_dir)
    run_id = run_key(config, comm_only)
    started = time.time()
    record: dict[str, Any] = {
        "run_id": run_id,
        "comm_only": bool(comm_only),
        "carrynet_version": __version__,
        "config": config,
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "started_unix_s": started,
    }
    trace = packets = series = None
    try:
        load_plugins(plugins)  # the user's parts, in this worker too (idempotent)
        res = run_config(from_dict(config), comm_only=comm_only)
        summary, packets, series = res.summary, res.packets, series_of(res.trace)
        trace = res.trace if keep_trace else None
        record.update(status="ok", error=None, summary=json_clean(summary))
    except Exception as exc:  # noqa: BLE001 - every failure is recorded, the study goes on
        msg = str(exc).splitlines()[0] if str(exc) else ""
        record.update(
            status="failed",
            error=f"{type(exc).__name__}: {msg}",
            summary={},
            traceback=traceback.format_exc(limit=20),
        )
    record["wall_s"] = time.time() - started
    stored = store.write_run(record, trace, packets, series)
    return {
        "run_id": run_id,
        "status": record["status"],
        "error": record["error"],
        "wall_s": record["wall_s"],
        # what the study indexes and its row needs: no record is read back
        "index": index_entry(store, stored),
    }


class Executor:
    """Runs tasks and yields ``(task index, result or exception)`` as they finish."""

    name = "executor"

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, kind: type[BaseException] | None, *exc: object) -> None:
        if kind is not None and not issubclass(kind, Exception):
            self.abort()  # Ctrl-C, SIGTERM: stop the workers now, wait for none
        else:
            self.close()

    def close(self) -> None:
        """Release workers."""

    def abort(self) -> None:
        """Stop the workers at once (an interrupt): a run cut short leaves no record, so the
        next study redoes it."""
        self.close()

    def run(
        self, fn: Callable[..., dict[str, Any]], tasks: Iterable[Task]
    ) -> Iterator[tuple[int, dict[str, Any] | BaseException]]:
        raise NotImplementedError


class InlineExecutor(Executor):
    """Runs tasks one by one in this process (``--jobs 1``)."""

    name = "inline"

    def run(self, fn, tasks):
        for i, task in enumerate(tasks):
            try:
                yield i, fn(*task)
            except OSError:
                raise  # the store cannot be written (a full disk): the study stops here
            except Exception as exc:  # noqa: BLE001 - the run's own failure: it is recorded
                yield i, exc


def _die_with_parent() -> None:
    """Pool worker initializer: on Linux ask the kernel to SIGKILL this worker when the parent
    dies (a SIGKILLed study leaves no orphan still writing to the store)."""
    interrupts.worker_signals()
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass


class ProcessPoolRunner(Executor):
    """A local :class:`ProcessPoolExecutor` with ``jobs`` worker processes."""

    name = "local"

    def __init__(self, jobs: int):
        from concurrent.futures import ProcessPoolExecutor

        self.jobs = jobs
        self.pool = ProcessPoolExecutor(max_workers=jobs, initializer=_die_with_parent)

    def run(self, fn, tasks):
        """At most :meth:`window` tasks are in the pool at a time (each one finished makes
        room for the next), so that a study of many runs does not hold a future, its
        arguments and its result for each of them at once. A pool that breaks (a worker
        killed) gives its exception for every task not yet finished."""
        from concurrent.futures import FIRST_COMPLETED, wait

        todo = iter(enumerate(tasks))
        futures: dict[Any, int] = {}
        broken: BaseException | None = None
        try:
            while True:
                while broken is None and len(futures) < self.window:
                    nxt = next(todo, None)
                    if nxt is None:
                        break
                    try:
                        futures[self.pool.submit(fn, *nxt[1])] = nxt[0]
                    except Exception as exc:  # noqa: BLE001 - a broken pool: every task left
                        broken = exc
                        yield nxt[0], exc
                if broken is not None:
                    for i, _task in todo:
                        yield i, broken
                if not futures:
                    return
                done, _ = wait(futures, return_when=FIRST_COMPLETED)
                for fut in done:
                    i = futures.pop(fut)  # a finished future (and its result) is not kept
                    exc = fut.exception()
                    if isinstance(exc, OSError):
                        raise exc  # the store cannot be written (a full disk): the study stops
                    yield i, (exc if exc is not None else fut.result())
                del done
        finally:
            for fut in futures:
                fut.cancel()

    @property
    def window(self) -> int:
        """How many tasks are in the pool at once: four a worker (enough that none waits)."""
        return max(4 * self.jobs, 8)

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)

    def abort(self) -> None:
        procs = list(getattr(self.pool, "_processes", None) or {})  # pids (CPython's pool)
        self.pool.shutdown(wait=False, cancel_futures=True)
        interrupts.kill_pids(procs)


class DaskRunner(Executor):
    """A Dask client: on a new ``LocalCluster`` or connected to ``address``."""

    name = "dask"

    def __init__(self, jobs: int, address: str | None = None):
        from dask.distributed import Client, LocalCluster

        self.cluster = None
        self.before = interrupts.child_pids()
        self._quiet = contextlib.ExitStack()
        if address is None:
            # the workers ignore a terminal's Ctrl-C: abort() stops them, without tracebacks
            self._quiet.enter_context(interrupts.spawned_children_ignore_sigint())
            try:
                with warnings.catch_warnings():  # a busy port 8787: Dask picks another
                    warnings.filterwarnings("ignore", message="Port .* is already in use")
                    self.cluster = LocalCluster(
                        n_workers=jobs, threads_per_worker=1, processes=True,
                        dashboard_address=None,
                    )  # fmt: skip
                self.client = Client(self.cluster)
            except BaseException:
                self._quiet.close()
                raise
        else:
            try:
                self.client = Client(address, timeout="10s")
            except OSError as exc:
                raise ConfigError(
                    f"cannot connect to the Dask scheduler at {address}: {exc}"
                ) from None

    def run(self, fn, tasks):
        from dask.distributed import as_completed

        futures = {}
        for i, task in enumerate(tasks):
            # pure=False: never let Dask deduplicate or cache; the store does that.
            fut = self.client.submit(fn, *task, pure=False)
            futures[fut] = i
        interrupted = False
        try:
            for fut in as_completed(futures):
                if fut.status == "error":
                    if isinstance(fut.exception(), OSError):
                        raise fut.exception()  # the store cannot be written: stop
                    yield futures[fut], fut.exception()
                else:
                    yield futures[fut], fut.result()
        except (KeyboardInterrupt, interrupts.Interrupted):
            interrupted = True  # abort() kills the workers: a cancel would make them log
            raise
        finally:
            if not interrupted:
                self.client.cancel(list(futures))

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self._quiet.close()

    def abort(self) -> None:
        # the cluster's worker processes (started by this runner) are killed; closing the
        # client or the cluster would wait for them; Dask's warnings about it are not shown
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
        with contextlib.suppress(Exception):  # no nanny restarts the workers killed here
            from distributed.core import Status

            for nanny in (self.cluster.workers if self.cluster is not None else {}).values():
                nanny.status = Status.closing
        interrupts.kill_pids(sorted(interrupts.child_pids() - self.before), timeout_s=0.0)
        self._quiet.close()


def describe_executor(spec: str, jobs: int) -> str:
    """Human-readable executor name for the manifest."""
    return f"{spec} (jobs={jobs})" if spec in ("local", "dask") else spec


def make_executor(spec: str, jobs: int | None = None) -> Executor:
    """``local`` | ``dask`` | ``dask://HOST:PORT`` | ``tcp://HOST:PORT`` -> an Executor."""
    jobs = jobs or os.cpu_count() or 1
    if jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {jobs}")
    if spec == "local":
        return InlineExecutor() if jobs == 1 else ProcessPoolRunner(jobs)
    if spec == "dask":
        return DaskRunner(jobs)
    if spec.startswith("dask://"):
        return DaskRunner(jobs, "tcp://" + spec[len("dask://") :])
    if spec.startswith("tcp://"):
        return DaskRunner(jobs, spec)
    raise ConfigError(
        f"unknown executor {spec!r}; use local, dask, dask://HOST:PORT or tcp://HOST:PORT"
    )


class SharedExecutor(Executor):
    """One executor for every stage of a command (a study and its readings): made by
    :func:`make_executor` at the first :meth:`run` that has tasks (a command that finds
    everything done starts no workers, no Dask cluster), kept until :meth:`close`."""

    def __init__(self, spec: str, jobs: int | None = None):
        self.spec, self.jobs = spec, jobs
        self.inner: Executor | None = None
        self.name = spec

    def run(self, fn, tasks):
        if self.inner is None:
            self.inner = make_executor(self.spec, self.jobs)
        return self.inner.run(fn, tasks)

    def close(self) -> None:
        if self.inner is not None:
            self.inner.close()
            self.inner = None
