"""How a study runs: one frozen :class:`StudyOptions`, validated once when it is made, passed
through :func:`~carrynet.experiments.study.reproduce`, :func:`~carrynet.experiments.study.sweep`,
:func:`~carrynet.experiments.study.run_named_study`, each reading's sub-study and
:func:`~carrynet.experiments.study.run_study`.

The command line builds it once from the command's options
(:func:`carrynet.cli.study_options.study_options`); the Python API takes the same fields as
keywords (``reproduce("results", seeds=2, comm_only=True)``), or an object
(``reproduce("results", StudyOptions(seeds=2), only=["main"])``).

>>> opts = StudyOptions(seeds=5, comm_only=True, horizon_s=20)
>>> opts.seed_list
range(0, 5)
>>> opts.replace(traces="none").traces
'none'
"""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from carrynet.api import check_call
from carrynet.errors import ConfigError
from carrynet.experiments.definitions import DEFAULT_SEEDS
from carrynet.experiments.planning import horizon_overrides, keeps_trace


class Progress(Protocol):
    """What a study reports while it runs (the CLI draws a rich progress bar)."""

    def start(self, total: int, already_done: int, *, label: str = "runs", reused: int = 0
              ) -> None: ...  # fmt: skip

    def advance(self, ok: bool) -> None: ...

    def stop(self) -> None: ...


@dataclass(frozen=True)
class StudyOptions:
    """The options every study takes, each once (the command line's names in brackets).

    What the store is bound to (a resume with other values is refused, ``allow_mixed``):

    - ``seeds`` (``--seeds``, R >= 1) and ``seed_start`` (``--seed-start``, S >= 0): the
      seeds S..S+R-1 of every cell, shared by all cells (paired differences);
    - ``comm_only`` (``--comm-only``): the communication layer only, no plant; None is the
      study's own choice (False for ``reproduce`` and ``sweep``, the named study's);
    - ``horizon_s`` (``--horizon-s``): the mission shortened to a positive multiple of
      10 s (``mission.n_segments``), None for the full mission;
    - ``plugins`` (``--plugin``): modules or files loaded in every worker (load them in this
      process first, so that the configurations resolve).

    How it runs (never part of the binding):

    - ``executor`` (``--executor``: local, dask, dask://HOST:PORT) and ``jobs`` (``--jobs``,
      >= 1; None: all cores);
    - ``retry_failed`` (``--retry-failed``): run again the runs whose record says failed;
    - ``traces`` (``--traces``): which runs keep their full trace, ``all``, ``first`` (seed S
      of each configuration) or ``none``;
    - ``allow_mixed`` (``--allow-mixed``): resume a store made differently, the mix recorded;
    - ``dry_run`` (``--dry-run``): plan and look in the store only, nothing run or written;
    - ``progress`` (a :class:`Progress`, or None), ``command`` (recorded in the manifest and
      the lock; None: ``sys.argv``) and ``notify`` (one-line messages; None: stderr).

    A wrong value is a one-line :class:`~carrynet.errors.ConfigError` when the object is made,
    before any work.
    """

    seeds: int = DEFAULT_SEEDS
    seed_start: int = 0
    comm_only: bool | None = None
    horizon_s: float | None = None
    plugins: tuple[str, ...] = ()
    executor: str = "local"
    jobs: int | None = None
    retry_failed: bool = False
    traces: str = "first"
    allow_mixed: bool = False
    dry_run: bool = False
    progress: Progress | None = field(default=None, compare=False, repr=False)
    command: list[str] | dict[str, Any] | None = field(default=None, compare=False, repr=False)
    notify: Callable[[str], None] | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("seeds", "seed_start"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                raise ConfigError(f"{name} must be an integer, got {v!r}")
        if self.seeds < 1:
            raise ConfigError(f"--seeds must be at least 1, got {self.seeds}")
        if self.seed_start < 0:
            raise ConfigError(f"--seed-start must be at least 0, got {self.seed_start}")
        if self.comm_only is not None:
            check_call("StudyOptions", None, self.comm_only)
        jobs = self.jobs
        if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, numbers.Integral)
                                 or jobs < 1):  # fmt: skip
            raise ConfigError(
                f"--jobs must be at least 1, got {self.jobs} (leave it out for all cores)"
            )
        horizon_overrides(self.horizon_s)  # a positive multiple of the segment
        keeps_trace(self.traces, {})  # one of the policies
        if isinstance(self.plugins, str):
            raise ConfigError(f"plugins must be a sequence of modules or files: {self.plugins!r}")
        object.__setattr__(self, "plugins", tuple(self.plugins or ()))

    @classmethod
    def of(cls, options: StudyOptions | None = None, **fields: Any) -> StudyOptions:
        """``options`` (default: all defaults) with ``fields`` replaced: the Python API's
        keywords (an unknown name is a TypeError, as for any function)."""
        base = options if options is not None else cls()
        return dataclasses.replace(base, **fields) if fields else base

    def replace(self, **fields: Any) -> StudyOptions:
        """A copy with ``fields`` replaced (validated again)."""
        return dataclasses.replace(self, **fields)

    def with_comm_only(self, default: bool) -> StudyOptions:
        """These options with ``comm_only`` set to ``default`` when it is the study's choice."""
        return self if self.comm_only is not None else self.replace(comm_only=default)

    @property
    def seed_list(self) -> range:
        """The seeds S..S+R-1."""
        return range(self.seed_start, self.seed_start + self.seeds)

    @property
    def horizon_overrides(self) -> dict[str, Any]:
        """``horizon_s`` as the override of ``mission.n_segments`` ({} for the full mission)."""
        return horizon_overrides(self.horizon_s)
