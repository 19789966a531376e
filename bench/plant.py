"""Benchmark of the plant: bare MuJoCo stepping vs carrynet's Plant vs the plain reference.

Run: ``python bench/plant.py [--horizon-s 200] [--ref-horizon-s 10] [--repeat 3]``.

(a) bare: ``mujoco.mj_step(m, d, nstep=n)`` in one call, zero control, same model and timestep;
(b) carrynet: ``Plant.simulate`` for an N=4 episode of the full mission where the leader
    applies ``u_d(t)`` and each follower the ``u_d`` of its newest received packet (packets every
    60 ms, delay U[20, 120] ms, 5 % loss: stale per-robot copies, as the network would give);
(c) reference: the per-robot Python loop of ``carrynet.physics.reference`` on the same commands,
    over a shorter horizon, scaled linearly to the full one (its cost per step is constant).
Times are the best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from carrynet.config import MissionConfig, RunConfig
from carrynet.mission import command
from carrynet.physics.plant import Plant
from carrynet.physics.reference import ReferencePlant


def stale_commands(cfg: RunConfig, rng: np.random.Generator, period_s: float = 0.06) -> np.ndarray:
    """(n_steps, N, 2) commands: robot 0 applies u_d(t), followers the u_d of the newest packet
    received (by generation time), zero before the first one."""
    dt = cfg.plant.timestep_s
    n = int(round(cfg.horizon_s / dt))
    t = np.arange(n) * dt
    u = np.zeros((n, cfg.n_robots, 2))
    u[:, 0] = command(t, cfg.mission)
    gen = np.arange(0.0, cfg.horizon_s, period_s)
    for i in range(1, cfg.n_robots):
        ok = rng.random(gen.size) >= 0.05
        g = gen[ok]
        arrive = g + rng.uniform(0.02, 0.12, g.size)
        order = np.argsort(arrive, kind="stable")
        arrive, newest_gen = arrive[order], np.maximum.accumulate(g[order])
        j = np.searchsorted(arrive, t, side="right") - 1
        have = j >= 0
        u[have, i] = command(newest_gen[j[have]], cfg.mission)
    return u


def numpy_style_run(ref: ReferencePlant, u_steps: np.ndarray) -> None:
    """The same loop written the common way, with small numpy arrays per robot (R @ r_i^b)."""
    geo, m, d = ref.geometry, ref.model, ref.data
    mujoco.mj_resetData(m, d)
    for k in range(u_steps.shape[0]):
        p_b, psi, v_b, w = d.qpos[0:2], d.qpos[2], d.qvel[0:2], d.qvel[2]
        rot = np.array([[np.cos(psi), -np.sin(psi)], [np.sin(psi), np.cos(psi)]])
        f_b, tau = np.zeros(2), -geo.kpsi_n_m_per_rad * psi - geo.kd_n_s_per_m * w
        for i in range(geo.n_robots):
            r_w = rot @ geo.attach_b_m[i]
            x_i, v_i = d.qpos[3 + 2 * i : 5 + 2 * i], d.qvel[3 + 2 * i : 5 + 2 * i]
            v_att = v_b + w * np.array([-r_w[1], r_w[0]])
            f = -geo.kp_n_per_m * (x_i - p_b - r_w) - geo.kd_n_s_per_m * (v_i - v_att)
            d.qfrc_applied[3 + 2 * i : 5 + 2 * i] = f + geo.prop_per_robot_n * u_steps[k, i]
            f_b -= f
            tau -= r_w[0] * f[1] - r_w[1] * f[0]
        d.qfrc_applied[0:2], d.qfrc_applied[2] = f_b, tau
        mujoco.mj_step(m, d)


def best_of(repeat: int, fn) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizon-s", type=float, default=200.0)
    ap.add_argument("--ref-horizon-s", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cfg = RunConfig(mission=MissionConfig(n_segments=int(round(args.horizon_s / 10.0))))
    plant = Plant(cfg)
    n = plant.n_steps
    u = stale_commands(cfg, np.random.default_rng(0))

    m = plant.model
    d = mujoco.MjData(m)

    def bare() -> None:
        mujoco.mj_resetData(m, d)
        mujoco.mj_step(m, d, nstep=n)

    t_bare = best_of(args.repeat, bare)
    t_plant = best_of(args.repeat, lambda: plant.simulate(u))

    n_ref = int(round(args.ref_horizon_s / cfg.plant.timestep_s))
    ref = ReferencePlant(cfg.plant, cfg.n_robots)
    t_ref_short = best_of(max(1, args.repeat - 1), lambda: ref.run(u[:n_ref], stride=10))
    t_ref = t_ref_short * n / n_ref

    t_np_short = best_of(1, lambda: numpy_style_run(ref, u[:n_ref]))
    t_np = t_np_short * n / n_ref

    print(f"N=4, {args.horizon_s:g} s at dt={plant.timestep_s:g} s ({n} steps)")
    print(f"(a) bare mj_step(nstep)      {t_bare:8.3f} s  ({1e6 * t_bare / n:.2f} us/step)")
    print(f"(b) carrynet Plant.simulate  {t_plant:8.3f} s  ({1e6 * t_plant / n:.2f} us/step)")
    print(
        f"(c) reference (Python loop)  {t_ref:8.3f} s  (measured {t_ref_short:.3f} s over "
        f"{args.ref_horizon_s:g} s, scaled x{n / n_ref:g})"
    )
    print(f"(c') reference, numpy-per-robot style {t_np:8.3f} s (scaled the same way)")
    print(f"carrynet / bare      = {t_plant / t_bare:6.3f}   (target <= 1.25)")
    print(f"reference / carrynet = {t_ref / t_plant:6.1f}   (target >= 8)")
    print(f"numpy-style reference / carrynet = {t_np / t_plant:6.1f}")


if __name__ == "__main__":
    main()
