"""The Optuna side of ``carrynet optimize``: the storage (the coordinator of every process on
the study), the study bound to what it searches, the sampler, and the trial bookkeeping that
holds ``--trials N`` across processes and takes back the trials of a killed one.

- Storage: ``DIR/optuna.db`` (SQLite) by default; ``--storage`` any Optuna RDB URL
  (``sqlite:///``, ``postgresql://``, ``mysql+pymysql://``) or a journal file
  (``journal:PATH``, or a path ending in ``.log``/``.journal``).
- The study records what it searches (the spec: scenario, parameters, objectives, seeds, ...)
  in its user attribute ``carrynet_spec``; another spec under the same name is refused unless
  ``allow_mixed``.
- Holding the total: under a file lock in the result directory (the processes that share it),
  count the RUNNING and COMPLETE trials, then ask only as many as are missing; a process that
  does not share the lock finds a trial it asked beyond the total (more RUNNING or COMPLETE
  trials with lower numbers than N) and tells it FAIL (``surplus``), unevaluated.
- A killed process leaves its trial RUNNING. Each trial records its worker (host, pid); a
  RUNNING trial whose worker on this host is gone (or, with ``reclaim``, any RUNNING trial) is
  told FAIL (``stale``) and its design enqueued again, so that the next ask takes it; its runs
  already in the store are not run again.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import optuna
from filelock import FileLock
from optuna.trial import FrozenTrial, Trial, TrialState

from carrynet.errors import ConfigError
from carrynet.experiments.space import SAMPLERS, Param

SPEC_ATTR = "carrynet_spec"
WORKER_ATTR = "carrynet_worker"
PROCESSES_ATTR = "carrynet_processes"
LOCK_NAME = ".optuna.lock"
_JOURNAL_SUFFIXES = (".log", ".journal", ".jsonl")
_OPEN_ATTEMPTS = 4


def quiet_optuna() -> None:
    """Optuna's per-trial INFO lines and experimental warnings off (carrynet reports)."""
    optuna.logging.set_verbosity(logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)


def default_storage(out_dir: str | Path) -> str:
    """``sqlite:///DIR/optuna.db`` (absolute)."""
    return f"sqlite:///{(Path(out_dir).absolute() / 'optuna.db').as_posix()}"


def _journal_path(url: str) -> str | None:
    if url.startswith("journal:"):
        return url[len("journal:") :]
    if "://" not in url and url.endswith(_JOURNAL_SUFFIXES):
        return url
    return None


def check_storage_url(url: str) -> None:
    """The form of a ``--storage`` value (an RDB URL or a journal file), before any work."""
    path = _journal_path(url)
    if path is not None:
        parent = Path(path).absolute().parent
        if not path or not parent.is_dir():
            raise ConfigError(f"--storage {url}: directory {parent} does not exist")
        return
    if "://" not in url:
        raise ConfigError(
            f"--storage {url!r}: give an Optuna RDB URL (sqlite:///PATH, postgresql://...) "
            "or a journal file (journal:PATH or PATH.log)"
        )


def open_storage(url: str) -> optuna.storages.BaseStorage:
    """The storage at ``url``; one that cannot be opened is a one-line ConfigError."""
    check_storage_url(url)
    path = _journal_path(url)
    for attempt in range(_OPEN_ATTEMPTS):
        try:
            if path is not None:
                from optuna.storages.journal import JournalFileBackend

                return optuna.storages.JournalStorage(JournalFileBackend(path))
            return optuna.storages.RDBStorage(url, engine_kwargs=_engine_kwargs(url))
        except Exception as exc:  # noqa: BLE001 - SQLAlchemy, drivers, OS: all one line
            msg = (str(exc).splitlines() or [type(exc).__name__])[0]
            # another process is creating the same new database's tables: wait, then read them
            racing = "alembic_version" in msg or "already exists" in msg
            if racing and attempt + 1 < _OPEN_ATTEMPTS:
                time.sleep(1.0 + attempt)
                continue
            raise ConfigError(f"--storage {url}: cannot be opened ({msg[:200]})") from None
    raise AssertionError("unreachable")  # pragma: no cover


def _engine_kwargs(url: str) -> dict[str, Any]:
    # SQLite from several processes: wait for the other's write instead of failing at once
    return {"connect_args": {"timeout": 60}} if url.startswith("sqlite") else {}


def existing_spec(storage: optuna.storages.BaseStorage, name: str) -> dict[str, Any] | None:
    """The spec recorded by the study ``name`` in ``storage``, ``{}`` for a study without one,
    None when there is no such study."""
    try:
        sid = storage.get_study_id_from_name(name)
    except KeyError:
        return None
    return dict(storage.get_study_user_attrs(sid).get(SPEC_ATTR) or {})


def spec_differences(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """The keys of two specs that differ, one phrase each."""
    return [f"{k}" for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]


def check_study(
    storage: optuna.storages.BaseStorage, name: str, spec: dict[str, Any], allow_mixed: bool
) -> None:
    """Refuse a study ``name`` that exists with another spec (unless ``allow_mixed``)."""
    old = existing_spec(storage, name)
    if old is None:
        return
    diffs = spec_differences(old, spec) if old else ["it records no carrynet spec"]
    if diffs and not allow_mixed:
        raise ConfigError(
            f"study {name!r} exists with other {', '.join(diffs)}: not resumed; use another "
            "--study-name, or --allow-mixed to add these trials to it"
        )


def make_sampler(name: str, seed: int, n_trials: int, constrained: bool) -> Any:
    """``tpe`` (multivariate, ``max(4, N // 5)`` random startup trials), ``nsga2`` /
    ``nsga3`` (population ``max(4, min(50, N // 4))``) or ``random``, seeded with ``seed``;
    with constraints, each reads the trial's ``constraint`` user attribute."""
    cf = _constraints if constrained else None
    if name == "tpe":
        return optuna.samplers.TPESampler(
            seed=seed,
            multivariate=True,
            n_startup_trials=max(4, n_trials // 5),
            constraints_func=cf,
        )
    pop = max(4, min(50, n_trials // 4))
    if name == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed, population_size=pop, constraints_func=cf)
    if name == "nsga3":
        return optuna.samplers.NSGAIIISampler(seed=seed, population_size=pop, constraints_func=cf)
    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    raise ConfigError(f"--sampler {name!r}: choose one of {', '.join(SAMPLERS)}")


def _constraints(trial: FrozenTrial) -> list[float]:
    return list(trial.user_attrs.get("constraint", []))


def load_study(
    storage: optuna.storages.BaseStorage,
    name: str,
    directions: list[str],
    sampler: Any,
    spec: dict[str, Any],
) -> optuna.Study:
    """Create or load the study ``name``; a new one records ``spec``."""
    study = optuna.create_study(
        storage=storage,
        study_name=name,
        directions=directions,
        sampler=sampler,
        load_if_exists=True,
    )
    if SPEC_ATTR not in study.user_attrs:
        study.set_user_attr(SPEC_ATTR, spec)
    return study


def join(study: optuna.Study) -> int:
    """Record this process among the study's (``carrynet_processes``); returns how many came
    before it (call under :func:`study_lock`)."""
    procs = list(study.user_attrs.get(PROCESSES_ATTR, []))
    study.set_user_attr(PROCESSES_ATTR, [*procs, worker()])
    return len(procs)


@contextlib.contextmanager
def study_lock(out_dir: str | Path) -> Iterator[None]:
    """The lock of the processes that share the result directory (count, ask and tell)."""
    with FileLock(str(Path(out_dir) / LOCK_NAME), timeout=600):
        yield


def worker() -> dict[str, Any]:
    """This process, as a trial records it."""
    return {"host": socket.gethostname(), "pid": os.getpid()}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def is_stale(trial: FrozenTrial, reclaim: bool = False) -> bool:
    """A RUNNING trial whose worker is gone: on this host with a dead pid (or any RUNNING
    trial with ``reclaim``; never this process's own). A RUNNING trial that records no worker
    is stale too: processes ask and record under :func:`study_lock`, which the caller holds,
    so its process died in between (a process outside the lock, on another machine, records
    its worker within milliseconds of the ask; if it loses that race, its tell is refused and
    its design is evaluated by whoever takes the retry)."""
    w = trial.user_attrs.get(WORKER_ATTR) or {}
    me = worker()
    if w == me:
        return False
    if reclaim or not w:
        return True
    return w.get("host") == me["host"] and isinstance(w.get("pid"), int) and not _alive(w["pid"])


def recover_stale(study: optuna.Study, reclaim: bool = False) -> list[int]:
    """Tell FAIL (``stale``) every stale RUNNING trial and enqueue its design again (with
    ``retry_of``); returns their numbers."""
    out = []
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        if not is_stale(t, reclaim):
            continue
        try:
            study._storage.set_trial_user_attr(t._trial_id, "fail_reason", "stale")
            study._storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
        except RuntimeError:  # finished meanwhile by another process
            continue
        if t.params:  # killed before its design was drawn: nothing to take back
            study.enqueue_trial(dict(t.params), user_attrs={"retry_of": t.number})
        out.append(t.number)
    return out


def n_taken(study: optuna.Study) -> int:
    """The study's RUNNING and COMPLETE trials: what counts towards ``--trials``."""
    return len(study.get_trials(deepcopy=False, states=(TrialState.RUNNING, TrialState.COMPLETE)))


def suggest(trial: Trial, params: tuple[Param, ...]) -> dict[str, Any]:
    """The trial's design: one value per parameter, suggested by the sampler."""
    out: dict[str, Any] = {}
    for p in params:
        if p.kind == "categorical":
            out[p.key] = trial.suggest_categorical(p.key, list(p.choices))
        elif p.kind == "int":
            out[p.key] = trial.suggest_int(p.key, int(p.low), int(p.high), log=p.log)
        else:
            out[p.key] = trial.suggest_float(p.key, float(p.low), float(p.high), log=p.log)
    return out


def is_surplus(study: optuna.Study, trial: Trial, n_trials: int) -> bool:
    """Whether ``trial`` was asked beyond the total: at least ``n_trials`` RUNNING or COMPLETE
    trials have a lower number."""
    lower = [
        t
        for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING, TrialState.COMPLETE))
        if t.number < trial.number
    ]
    return len(lower) >= n_trials


def ask_trials(
    study: optuna.Study, params: tuple[Param, ...], n_trials: int, batch: int
) -> list[tuple[Trial, dict[str, Any]]]:
    """Ask up to ``batch`` trials, no more than the total still misses (call under
    :func:`study_lock`); each records this worker."""
    out: list[tuple[Trial, dict[str, Any]]] = []
    for _ in range(max(0, min(batch, n_trials - n_taken(study)))):
        trial = study.ask()
        trial.set_user_attr(WORKER_ATTR, worker())
        design = suggest(trial, params)
        if is_surplus(study, trial, n_trials):
            trial.set_user_attr("fail_reason", "surplus")
            study.tell(trial, state=TrialState.FAIL)
            break
        out.append((trial, design))
    return out
