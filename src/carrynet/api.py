"""The Python API: ``carrynet.run(...)`` returns a :class:`RunResult` (DESIGN §6)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from carrynet import __version__
from carrynet.config import RunConfig
from carrynet.experiments.scenarios import scenario_config
from carrynet.metrics import comm_metrics, control_metrics, force_imbalance, lyapunov
from carrynet.network import PacketLog, simulate_network
from carrynet.simulate import robot_commands


@dataclass
class RunResult:
    """One run: its resolved configuration, summary metrics, packet log and trace."""

    config: RunConfig
    summary: dict[str, Any]
    log: PacketLog
    trace: pd.DataFrame = field(repr=False)

    @property
    def packets(self) -> pd.DataFrame:
        """One row per packet (see :meth:`PacketLog.to_frame`)."""
        return self.log.to_frame()

    @property
    def summary_frame(self) -> pd.DataFrame:
        """The summary as a one-row DataFrame (lists stay as list cells)."""
        return pd.DataFrame([self.summary])


_PLANTS: dict[tuple, Any] = {}


def _plant(cfg: RunConfig):
    """One :class:`Plant` per (plant parameters, team size, mission), reused across runs."""
    from carrynet.physics.plant import Plant

    key = (cfg.plant, cfg.n_robots, cfg.mission)
    if key not in _PLANTS:
        _PLANTS.clear()
        _PLANTS[key] = Plant(cfg)
    return _PLANTS[key]


def _step_values(t_s: np.ndarray, at_s: np.ndarray, v: np.ndarray, before: float) -> np.ndarray:
    """Sample the step function ``(at_s, v)`` at ``t_s``."""
    idx = np.searchsorted(at_s, t_s, side="right") - 1
    return np.where(idx >= 0, v[np.maximum(idx, 0)], before)


def _comm_trace(log: PacketLog, cfg: RunConfig, t_s: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "time_s": t_s,
        "leader": log.leader_at(t_s),
        "ts_s": _step_values(t_s, log.ts_time_s, log.ts_s, log.ts_s[0]),
        "dhat_s": _step_values(t_s, log.dhat_time_s, log.dhat_s, np.nan),
    }


def run_config(cfg: RunConfig, *, comm_only: bool = False) -> RunResult:
    """Run one fully resolved configuration."""
    wall0 = time.perf_counter()
    log = simulate_network(cfg)
    summary: dict[str, Any] = {
        "scenario": cfg.scenario,
        "profile": cfg.channel.profile,
        "n_robots": cfg.n_robots,
        "seed": cfg.seed,
        "mac": cfg.mac,
        "comm_only": comm_only,
        "carrynet_version": __version__,
    }
    summary.update(comm_metrics(log, cfg))
    if comm_only:
        n = int(round(cfg.horizon_s / cfg.sim.trace_dt_s))
        trace = pd.DataFrame(_comm_trace(log, cfg, np.arange(n) * cfg.sim.trace_dt_s))
    else:
        plant = _plant(cfg)
        t_steps = np.arange(plant.n_steps) * plant.timestep_s
        u_steps, age_steps = robot_commands(log, cfg, t_steps)
        pt = plant.simulate(u_steps, cfg.sim.trace_dt_s)
        summary.update(control_metrics(pt.time_s, pt.force_n, pt.pos_err_m, pt.vel_err_m_s, cfg))
        trace = pd.DataFrame(_plant_trace(log, cfg, pt, age_steps, plant.timestep_s))
        summary["sim_time_s"] = cfg.horizon_s
    summary["wall_s"] = time.perf_counter() - wall0
    return RunResult(config=cfg, summary=summary, log=log, trace=trace)


def _plant_trace(
    log: PacketLog, cfg: RunConfig, pt, age_steps: np.ndarray, timestep_s: float
) -> dict[str, np.ndarray]:
    """Trace columns; ``age_steps (n_steps, N)`` is sampled at the trace times (which are
    physics step starts)."""
    cols = _comm_trace(log, cfg, pt.time_s)
    age = age_steps[np.rint(pt.time_s / timestep_s).astype(np.int64)]
    for k, name in enumerate(("x_m", "y_m", "yaw_rad")):
        cols[f"payload_{name}"] = pt.payload_pose[:, k]
    for k, name in enumerate(("vx_m_s", "vy_m_s", "wz_rad_s")):
        cols[f"payload_{name}"] = pt.payload_vel[:, k]
    for i in range(cfg.n_robots):
        cols[f"r{i}_x_m"] = pt.robot_pos_m[:, i, 0]
        cols[f"r{i}_y_m"] = pt.robot_pos_m[:, i, 1]
        cols[f"r{i}_fx_n"] = pt.force_n[:, i, 0]
        cols[f"r{i}_fy_n"] = pt.force_n[:, i, 1]
        cols[f"r{i}_cmd_age_s"] = age[:, i]
    cols["J_imb_n2"] = force_imbalance(pt.force_n)
    cols["V"] = lyapunov(pt.pos_err_m, pt.vel_err_m_s)
    return cols


def run(
    scenario: str | RunConfig = "S2",
    *,
    profile: str | None = None,
    n_robots: int | None = None,
    seed: int | None = None,
    overrides: dict[str, Any] | None = None,
    config_file: str | Path | None = None,
    comm_only: bool = False,
) -> RunResult:
    """Run a named scenario (or a :class:`RunConfig`) once.

    >>> res = run("S2", profile="harsh", seed=1, comm_only=True)  # doctest: +SKIP
    >>> res.summary["loss_rate"], res.packets.head(), res.trace.head()  # doctest: +SKIP
    """
    if isinstance(scenario, RunConfig):
        cfg = scenario.with_overrides(overrides)
    else:
        cfg = scenario_config(
            scenario,
            n_robots=n_robots,
            profile=profile,
            seed=seed,
            overrides=overrides,
            config_file=config_file,
        )
    return run_config(cfg, comm_only=comm_only)
