"""The Python API: ``carrynet.run(...)`` returns a :class:`RunResult`.

>>> import carrynet
>>> res = carrynet.run("S2", profile="harsh", seed=1, comm_only=True)  # doctest: +SKIP
>>> res.summary["loss_rate"], res.packets.head(), res.trace.head()  # doctest: +SKIP
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from carrynet._version import __version__
from carrynet.config import RunConfig
from carrynet.cosim import Plants, cosimulate, summarize, trace_columns
from carrynet.errors import ConfigError
from carrynet.net.episode import check_comm_only
from carrynet.net.packets import PacketLog
from carrynet.scenarios import apply_run_options, scenario_config


@dataclass
class RunResult:
    """One run: its resolved configuration, summary metrics, packet log and trace."""

    config: RunConfig
    summary: dict[str, Any]
    log: PacketLog
    trace: pd.DataFrame = field(repr=False)

    @property
    def packets(self) -> pd.DataFrame:
        """One row per packet (see :meth:`PacketLog.to_frame`; each robot's outcome too when
        the log has per-receiver outcomes, as over ns-3)."""
        return self.log.to_frame()

    @property
    def summary_frame(self) -> pd.DataFrame:
        """The summary as a one-row DataFrame (lists stay as list cells)."""
        return pd.DataFrame([self.summary])


def run_config(
    cfg: RunConfig, *, comm_only: bool = False, plants: Plants | None = None
) -> RunResult:
    """Run one fully resolved configuration. ``plants`` keeps compiled plants for reuse
    across calls (hold one :class:`~carrynet.cosim.Plants` per worker); without it each call
    compiles its own."""
    check_comm_only(cfg, comm_only)
    wall0 = time.perf_counter()
    res = cosimulate(cfg, comm_only=comm_only, plants=plants)
    summary: dict[str, Any] = {
        "scenario": cfg.scenario,
        "profile": cfg.channel.profile,
        "n_robots": cfg.n_robots,
        "seed": cfg.seed,
        "mac": cfg.mac.name,
        "comm_only": comm_only,
        "carrynet_version": __version__,
    }
    summary.update(summarize(cfg, res))
    trace = pd.DataFrame(trace_columns(cfg, res))
    summary["wall_s"] = time.perf_counter() - wall0
    return RunResult(config=cfg, summary=summary, log=res.log, trace=trace)


def run(
    scenario: str | RunConfig = "S2",
    *,
    profile: str | None = None,
    n_robots: int | None = None,
    seed: int | None = None,
    overrides: dict[str, Any] | None = None,
    config_file: str | Path | None = None,
    comm_only: bool = False,
    plants: Plants | None = None,
) -> RunResult:
    """Run a named scenario (or a :class:`RunConfig`) once. ``profile``, ``n_robots`` and
    ``seed`` apply to a :class:`RunConfig` too (before ``overrides``); ``config_file`` only
    to a named scenario."""
    if isinstance(scenario, RunConfig):
        if config_file is not None:
            raise ConfigError(
                "carrynet.run: config_file applies to a scenario name, not to a RunConfig"
            )
        cfg = apply_run_options(
            scenario, n_robots=n_robots, profile=profile, seed=seed, overrides=overrides
        )
    else:
        cfg = scenario_config(
            scenario,
            n_robots=n_robots,
            profile=profile,
            seed=seed,
            overrides=overrides,
            config_file=config_file,
        )
    return run_config(cfg, comm_only=comm_only, plants=plants)
