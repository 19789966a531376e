"""Throughput across runs: several plant episodes in one process on threads, against one
process per core (what ``carrynet reproduce`` does), measured in one run.

    python bench/batch.py [--episodes 8] [--n 4]

Each episode is the 200 s plant of S2 (the default compiled-callback coupling) under the
mission's commands. Rows: sequential in one process (the floor per episode), a thread pool of 2
(``mj_step`` releases the GIL; each episode has its own ``MjData``, the callback is shared), and
a pool of 2 processes. Measured here (2 cores, N=4, 8 episodes): threads 1.4x, processes
2.2x the sequential speed, so the study keeps one process per core. ``mujoco.rollout`` and
``mujoco.batch`` step many states of one model on thread pools of their own; they were not
measured with the callback coupling, which finds each episode's context through the ``MjData``
userdata that carrynet sets on the ``MjData`` it steps itself.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

from carrynet.physics.plant import Plant, mission_commands
from carrynet.scenarios import scenario_config


def _episode(n_robots: int) -> float:
    cfg = scenario_config("S2", n_robots=n_robots)
    plant = Plant(cfg)
    plant.simulate(mission_commands(cfg, plant.timestep_s))
    return 1.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--n", type=int, default=4)
    a = ap.parse_args()
    _episode(a.n)  # compile and warm up
    t0 = time.perf_counter()
    for _ in range(a.episodes):
        _episode(a.n)
    seq = time.perf_counter() - t0
    rows = {"sequential, 1 process": seq}
    with ThreadPoolExecutor(2) as ex:
        list(ex.map(_episode, [a.n] * 2))
        t0 = time.perf_counter()
        list(ex.map(_episode, [a.n] * a.episodes))
        rows["2 threads, 1 process"] = time.perf_counter() - t0
    with ProcessPoolExecutor(2) as ex:
        list(ex.map(_episode, [a.n] * 2))  # warm the workers
        t0 = time.perf_counter()
        list(ex.map(_episode, [a.n] * a.episodes))
        rows["2 processes"] = time.perf_counter() - t0
    for name, t in rows.items():
        print(f"{name:24s} {t:7.2f} s for {a.episodes} episodes (N={a.n}), speed-up {seq / t:.2f}")


if __name__ == "__main__":
    main()
