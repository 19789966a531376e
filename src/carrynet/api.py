"""The Python API: ``carrynet.run(...)`` returns a :class:`RunResult`.

>>> import carrynet
>>> res = carrynet.run("S2", profile="harsh", seed=1, comm_only=True)  # doctest: +SKIP
>>> res.summary["loss_rate"], res.packets.head(), res.trace.head()  # doctest: +SKIP
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from carrynet._version import __version__
from carrynet.config import RunConfig
from carrynet.cosim import CoSimResult, Plants, cosimulate, summarize, trace_columns
from carrynet.errors import ConfigError
from carrynet.net.episode import check_comm_only
from carrynet.net.network import simulate_network
from carrynet.net.packets import PacketLog
from carrynet.profiles import REPLACED as REPLACED_PROFILES
from carrynet.scenarios import apply_run_options, scenario_config

if TYPE_CHECKING:
    import pandas as pd


@dataclass
class RunResult:
    """One run: its resolved configuration, summary metrics, packet log and trace.

    ``trace_columns``: the trace as columns ``{name: (T,) array}``; :attr:`trace` is the same
    as a pandas DataFrame, made (and pandas imported) when first asked for."""

    config: RunConfig
    summary: dict[str, Any]
    log: PacketLog
    trace_columns: dict[str, np.ndarray] = field(repr=False)
    _trace: pd.DataFrame | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def trace(self) -> pd.DataFrame:
        """The time series, one row per ``sim.trace_dt_s`` (see
        :func:`carrynet.cosim.trace_columns`)."""
        if self._trace is None:
            import pandas as pd

            self._trace = pd.DataFrame(self.trace_columns)
        return self._trace

    @property
    def packets(self) -> pd.DataFrame:
        """One row per packet (see :meth:`PacketLog.to_frame`; each robot's outcome too when
        the log has per-receiver outcomes, as over ns-3)."""
        return self.log.to_frame()

    @property
    def summary_frame(self) -> pd.DataFrame:
        """The summary as a one-row DataFrame (lists stay as list cells)."""
        import pandas as pd

        return pd.DataFrame([self.summary])


def check_call(what: str, overrides: Any = None, comm_only: Any = False) -> None:
    """The Python API's own arguments: ``overrides`` a mapping (or None) of dotted keys,
    ``comm_only`` a bool; else a one-line :class:`ConfigError` naming ``what``, before any
    work (``comm_only="no"`` would otherwise be true, a list of overrides an internal error)."""
    if overrides is not None and not isinstance(overrides, Mapping):
        raise ConfigError(
            f"{what}: overrides must be a mapping of dotted keys to values, like "
            f"{{'channel.p_loss': 0.1}}, got {type(overrides).__name__}"
        )
    if overrides is not None and not all(isinstance(k, str) for k in overrides):
        raise ConfigError(f"{what}: the keys of overrides must be strings (dotted settings)")
    if not isinstance(comm_only, (bool, np.bool_)):
        raise ConfigError(f"{what}: comm_only must be True or False, got {comm_only!r}")


def run_config(
    cfg: RunConfig, *, comm_only: bool = False, plants: Plants | None = None,
    one_shot: bool = False,
) -> RunResult:  # fmt: skip
    """Run one fully resolved configuration. ``plants`` keeps compiled plants for reuse
    across calls (hold one :class:`~carrynet.cosim.Plants` per worker); without it each call
    compiles its own. ``one_shot``: this process runs this one run and exits (``carrynet
    run``): a short comm-only episode may then run in the plain loop rather than start numba
    (:func:`carrynet.net.network.run_open_loop`; the same numbers either way)."""
    check_call("carrynet.run_config", None, comm_only)
    if not isinstance(cfg, RunConfig):
        raise ConfigError(f"carrynet.run_config: cfg must be a RunConfig, got {type(cfg).__name__}")
    check_comm_only(cfg, comm_only)
    wall0 = time.perf_counter()
    if one_shot and comm_only and cfg.network.simulator == "parametric":
        res = CoSimResult(simulate_network(cfg, one_shot=True))  # = cosimulate's comm-only
    else:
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
    provenance = part_provenance(cfg)
    if provenance:  # a user's part: every result names it (and what it replaced)
        summary["plugin_parts"] = provenance
    summary.update(summarize(cfg, res))
    columns = trace_columns(cfg, res)
    summary["wall_s"] = time.perf_counter() - wall0
    return RunResult(config=cfg, summary=summary, log=res.log, trace_columns=columns)


def late_warning(cfg: RunConfig, summary: dict[str, Any]) -> str | None:
    """The one-line warning of a run in which every packet missed the deadline (its summary's
    ``every_packet_late``), or None: such a configuration is valid, but its loss is 100 %."""
    if not summary.get("every_packet_late"):
        return None
    return (
        f"carrynet: warning: every packet missed the deadline (channel.d_max_s = "
        f"{cfg.channel.d_max_s:g} s; N = {cfg.n_robots}, TDMA frame {cfg.frame_s * 1e3:.0f} ms): "
        'the loss is 100 % (docs/experiments.md, "Large N")'
    )


def part_provenance(cfg: RunConfig) -> str:
    """The parts of ``cfg`` that a plugin put in place of a built-in one (``replace=True``),
    with the plugin's content hash, ``"; "``-separated (``"mac tdma: plugin evil.py (sha256
    ...), replacing the built-in"``); empty when no built-in name is replaced (a part under a
    name of its own is named by its name, and its plugin by the store's binding)."""
    sections = (("mac", cfg.mac), ("loss", cfg.channel), ("sampling", cfg.sampling),
                ("leadership", cfg.leadership))  # fmt: skip
    out = []
    for kind, section in sections:
        part = section.part
        if part.replaced is not None and part.provenance is not None:
            out.append(f"{kind} {part.name}: {part.provenance}")
    if cfg.channel.profile in REPLACED_PROFILES:
        out.append(f"profile {cfg.channel.profile}: replaced by a plugin")
    return "; ".join(out)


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
    check_call("carrynet.run", overrides, comm_only)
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
