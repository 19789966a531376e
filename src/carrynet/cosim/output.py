"""What a co-simulated run gives back: its summary metrics (:func:`summarize`), the errors
against the state each robot last received (:func:`received_state_errors`) and its time series
(:func:`trace_columns`), from the :class:`~carrynet.cosim.loop.CoSimResult` of any loop.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from carrynet.config import RunConfig
from carrynet.cosim.loop import CoSimResult
from carrynet.metrics import (
    comm_metrics,
    control_metrics,
    every_packet_late,
    force_imbalance,
    lyapunov,
    phase_comm_metrics,
    reading_comm_metrics,
    stability_metrics,
    switch_lags_s,
    switch_times_s,
)
from carrynet.net.packets import PacketLog
from carrynet.physics.geometry import own_attachment


def summarize(cfg: RunConfig, res: CoSimResult) -> dict[str, Any]:
    """The run's summary metrics: the network's (:func:`carrynet.metrics.comm_metrics`, and
    the flag :func:`carrynet.metrics.every_packet_late`) and,
    with the plant, the control metrics (:func:`carrynet.metrics.control_metrics`) and the
    mean time from a direction switch until every robot applies the new command
    (``switch_lag_s``, :func:`carrynet.metrics.switch_lags_s`)."""
    out = comm_metrics(res.log, cfg)
    out["every_packet_late"] = every_packet_late(out)
    if res.trace is not None:
        pt = res.trace
        out.update(control_metrics(pt.time_s, pt.force_n, pt.pos_err_m, pt.vel_err_m_s, cfg))
        if res.age_steps is not None:  # the command ages of every physics step
            t_steps = np.arange(res.age_steps.shape[0]) * res.plant.timestep_s
            lags = switch_lags_s(t_steps, res.age_steps, switch_times_s(cfg),
                                 cfg.metrics.switch_window_s)  # fmt: skip
            out["switch_lag_s"] = float(np.mean(lags)) if lags.size else float("nan")
        out["sim_time_s"] = cfg.horizon_s
    # the alternative readings (docs/model.md §5, "Readings"), after the default metrics
    out.update(reading_comm_metrics(res.log, cfg, out))
    if cfg.metrics.per_phase:  # the network's metrics per channel phase (<metric>@<phase>)
        out.update(phase_comm_metrics(res.log, cfg))
    if res.trace is not None:
        pos_err, vel_err = received_state_errors(res)
        out.update(stability_metrics(res.trace.time_s, pos_err, vel_err, cfg, "_received"))
    return out


def received_state_errors(res: CoSimResult) -> tuple[np.ndarray, np.ndarray]:
    """The errors of eqs. ``dxi``-``dvi`` against the payload state each robot last received
    (docs/model.md §5, "Readings"): ``x_i - x_i^des`` and ``v_i - v_att,i`` with ``x_i^des``,
    ``v_att,i`` from the payload pose and velocity at the generation time ``t - age`` of the
    packet robot ``i`` uses at each trace sample (the true state for the leader, age 0, and
    before a robot's first packet, infinite age). The payload state at that time is
    interpolated linearly between trace samples. Returns two ``(T, N, 2)`` arrays."""
    pt, plant = res.trace, res.plant
    age = res.age_steps[np.rint(pt.time_s / plant.timestep_s).astype(np.int64)]  # (T, N)
    t_gen = pt.time_s[:, None] - np.where(np.isfinite(age), age, 0.0)
    state = np.concatenate((pt.payload_pose, pt.payload_vel), axis=1)  # (T, 6)
    got = np.stack([np.interp(t_gen, pt.time_s, state[:, k]) for k in range(6)], axis=-1)
    x_des, v_des = own_attachment(plant.geometry, got[..., :3], got[..., 3:])  # (T, N, 2)
    return pt.robot_pos_m - x_des, pt.robot_vel_m_s - v_des


def _step_values(t_s: np.ndarray, at_s: np.ndarray, v: np.ndarray, before: float) -> np.ndarray:
    """Sample the step function ``(at_s, v)`` at ``t_s`` (``before`` ahead of its first point,
    and everywhere when it has none: no packet arrived)."""
    if at_s.size == 0:
        return np.full(t_s.shape, before)
    idx = np.searchsorted(at_s, t_s, side="right") - 1
    return np.where(idx >= 0, v[np.maximum(idx, 0)], before)


def _comm_columns(log: PacketLog, t_s: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "time_s": t_s,
        "leader": log.leader_at(t_s),
        "ts_s": _step_values(t_s, log.ts_time_s, log.ts_s, log.ts_s[0]),
        "dhat_s": _step_values(t_s, log.dhat_time_s, log.dhat_s, np.nan),
    }


def trace_columns(cfg: RunConfig, res: CoSimResult) -> dict[str, np.ndarray]:
    """The run's time series, every ``sim.trace_dt_s``: ``time_s, leader, ts_s, dhat_s`` and,
    with the plant, the payload pose and velocity, each robot's position, velocity, force and
    command age, ``J_imb_n2`` and ``V``. Each column (T,)."""
    if res.trace is None:
        n = int(round(cfg.horizon_s / cfg.sim.trace_dt_s))
        return _comm_columns(res.log, np.arange(n) * cfg.sim.trace_dt_s)
    pt, plant = res.trace, res.plant
    cols = _comm_columns(res.log, pt.time_s)
    age = res.age_steps[np.rint(pt.time_s / plant.timestep_s).astype(np.int64)]
    for k, name in enumerate(("x_m", "y_m", "yaw_rad")):
        cols[f"payload_{name}"] = pt.payload_pose[:, k]
    for k, name in enumerate(("vx_m_s", "vy_m_s", "wz_rad_s")):
        cols[f"payload_{name}"] = pt.payload_vel[:, k]
    for i in range(cfg.n_robots):
        cols[f"r{i}_x_m"] = pt.robot_pos_m[:, i, 0]
        cols[f"r{i}_y_m"] = pt.robot_pos_m[:, i, 1]
        cols[f"r{i}_vx_m_s"] = pt.robot_vel_m_s[:, i, 0]
        cols[f"r{i}_vy_m_s"] = pt.robot_vel_m_s[:, i, 1]
        cols[f"r{i}_fx_n"] = pt.force_n[:, i, 0]
        cols[f"r{i}_fy_n"] = pt.force_n[:, i, 1]
        cols[f"r{i}_cmd_age_s"] = age[:, i]
    cols["J_imb_n2"] = force_imbalance(pt.force_n)
    cols["V"] = lyapunov(pt.pos_err_m, pt.vel_err_m_s)
    return cols
