"""Environment steps per second of ``carrynet/SamplingPeriod-v0``, communication only (S1,
nominal, N=4, 200 s episodes with their resets), in every form:

- the single environment (:class:`carrynet.gym.SamplingPeriodEnv`: the reference event loop,
  plain Python), bare and as ``gymnasium.make`` returns it (with its checker wrappers);
- ``gymnasium.vector.SyncVectorEnv`` and ``AsyncVectorEnv`` (one process per core) of it;
- the batched compiled form (:class:`carrynet.gym.SamplingPeriodVecEnv`, ``make_vec(...,
  vectorization_mode="vector_entry_point")``) at several batch sizes.

and with the MuJoCo plant (``comm_only=False``, S1, N=4, 200 s episodes):

- the single environment in the plain closed loop (``reference=True``: the environment as it
  was before the compiled closed loop) and in the compiled one (the default);
- ``SyncVectorEnv`` and ``AsyncVectorEnv`` (one process per core) of it;
- the batched form with the plant in one process per core (:class:`carrynet.gym.ParallelVecEnv`,
  each stepping its share of the environments per message);
- the batched form with the plant in one process, threads over compiled steps
  (:class:`carrynet.gym.plant_batched.PlantVecEnv`, what ``make_vec`` gives): one thread (the
  gain of batching alone) and one per core.

    python bench/gym.py [--seconds 3] [--only comm|plant] [--repeat 1]

The load average is printed at the start and the end: the gain of a second core needs it idle.

Targets: at least 20,000 steps/s on a 2-core machine (communication only); with the plant,
the single environment at least 5x its plain form and the batched form at least 2x the single
environment (each measured in the same run).
"""

from __future__ import annotations

import argparse
import inspect
import os
import time

import gymnasium
import numpy as np

import carrynet.gym  # noqa: F401  (registers the environments)
from carrynet.cosim import Plants
from carrynet.gym import SAMPLING_ID, SamplingPeriodEnv
from floor import Stepper, best_of, floor_model

try:
    from carrynet.gym.plant_batched import PlantVecEnv
except ImportError:  # before the threaded batched form existed
    PlantVecEnv = None

TARGET = 20_000
PLANT_SINGLE, PLANT_BATCHED = 5.0, 2.0  # targets with the plant (ratios)


def _actions(n: int | None) -> np.ndarray:
    """A fixed random sequence of periods (s), ``(1000, n, 1)`` or ``(1000, 1)``."""
    rng = np.random.default_rng(0)
    shape = (1000, 1) if n is None else (1000, n, 1)
    return rng.uniform(0.024, 0.12, size=shape)


class Rate(float):
    """Steps/s, with ``cpu_us``: this process's CPU time per step (µs, all its threads; the
    work of other processes not counted)."""

    cpu_us: float


def _rate(steps: int, t0: float, c0: float) -> Rate:
    rate = Rate(steps / (time.perf_counter() - t0))
    rate.cpu_us = (time.process_time() - c0) / steps * 1e6
    return rate


def single_rate(env, seconds: float) -> Rate:
    """Steps/s of one environment, resetting at the end of each episode."""
    acts = _actions(None)
    env.reset(seed=0)
    for k in range(5):  # warm up (loads the compiled code)
        env.step(acts[k])
    env.reset(seed=0)
    steps, t0, c0 = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        for k in range(200):
            _, _, term, _, _ = env.step(acts[(steps + k) % 1000])
            if term:
                env.reset()
        steps += 200
    return _rate(steps, t0, c0)


def vector_rate(envs, seconds: float) -> Rate:
    """Steps/s (summed over the sub-environments) of a vector environment (autoreset)."""
    n = envs.num_envs
    acts = _actions(n)
    envs.reset(seed=0)
    envs.step(acts[0])  # warm up (compiles, starts workers)
    steps, t0, c0 = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        for k in range(20):
            envs.step(acts[k % 1000])
        steps += 20 * n
    rate = _rate(steps, t0, c0)
    envs.close()
    return rate


def comm_rows(sec: float, cores: int) -> None:
    make_one = lambda: SamplingPeriodEnv("S1")  # noqa: E731
    rows = {
        "single env (bare)": single_rate(make_one(), sec),
        "single env (gymnasium.make, with checkers)": single_rate(
            gymnasium.make(SAMPLING_ID, scenario="S1"), sec
        ),
        "SyncVectorEnv, 8 envs": vector_rate(gymnasium.vector.SyncVectorEnv([make_one] * 8), sec),
        f"AsyncVectorEnv, {cores} envs ({cores} processes)": vector_rate(
            gymnasium.vector.AsyncVectorEnv([make_one] * cores), sec
        ),
        f"AsyncVectorEnv, {8 * cores} envs ({8 * cores} processes)": vector_rate(
            gymnasium.vector.AsyncVectorEnv([make_one] * (8 * cores)), sec
        ),
    }
    for n in (1, 16, 64, 256, 1024):
        envs = gymnasium.make_vec(SAMPLING_ID, num_envs=n, vectorization_mode="vector_entry_point",
                                  scenario="S1")  # fmt: skip
        rows[f"batched (compiled), {n} envs"] = vector_rate(envs, sec)
    print("communication only (S1, N=4):")
    for name, rate in rows.items():
        print(f"  {name:52s} {rate:12,.0f} steps/s")
    best = max(rows.values())
    verdict = "met" if best >= TARGET else "NOT met"
    print(f"  target >= {TARGET:,} steps/s: best {best:,.0f} ({verdict})")


def plant_rows(sec: float, cores: int, repeat: int = 1) -> None:
    plants = Plants()
    has_ref = "reference" in inspect.signature(SamplingPeriodEnv).parameters

    def make(reference: bool = False):
        kw = {"reference": True} if reference and has_ref else {}
        return SamplingPeriodEnv("S1", comm_only=False, plants=plants, **kw)

    best = lambda f: max(f() for _ in range(repeat))  # noqa: E731
    rows: dict[str, float | None] = {
        "single env, plain closed loop": best(lambda: single_rate(make(True), sec)),
        "single env, compiled closed loop": (
            best(lambda: single_rate(make(), sec)) if has_ref else None
        ),
        "SyncVectorEnv, 4 envs": best(
            lambda: vector_rate(gymnasium.vector.SyncVectorEnv([make] * 4), sec)
        ),
        f"AsyncVectorEnv, {cores} envs ({cores} processes)": best(
            lambda: vector_rate(gymnasium.vector.AsyncVectorEnv([make] * cores), sec)
        ),
    }
    for n in (cores, 4 * cores, 16 * cores):  # one process per core (ParallelVecEnv)
        rows[f"batched with the plant, {n} envs ({cores} processes)"] = best(
            lambda n=n: vector_rate(gymnasium.make_vec(
                SAMPLING_ID, num_envs=n, comm_only=False, workers=cores,
                vectorization_mode="vector_entry_point"), sec)
        )  # fmt: skip
    if PlantVecEnv is not None:  # threads in one process (PlantVecEnv, what make_vec gives)
        for n, threads in ((4 * cores, 1), (cores, cores), (4 * cores, cores),
                           (16 * cores, cores)):  # fmt: skip
            rows[f"batched with the plant, {n} envs ({threads} thread(s))"] = best(
                lambda n=n, t=threads: vector_rate(
                    PlantVecEnv(n, "S1", comm_only=False, plants=plants, threads=t), sec
                )
            )
    env = make()
    plant = plants.get(env.opts.cfg)
    per_step = env.opts.tick_ns * 1e-9 / plant.timestep_s  # physics steps per env step
    stepper = Stepper(floor_model(env.opts.cfg), plant.n_steps)
    floor_us = best_of(3, stepper) / plant.n_steps * per_step * 1e6
    print("with the plant (S1, N=4):" + " " * 40 + "steps/s   CPU µs/step here")
    for name, rate in rows.items():
        shown = "n/a" if rate is None else f"{rate:12,.0f}"
        cpu = "" if rate is None or "process" in name else f"{rate.cpu_us:10,.0f}"
        print(f"  {name:52s} {shown:>12s} {cpu}")
    print(f"  floor: bare MuJoCo stepping of the bodies, {per_step:.0f} steps = one env step: "
          f"{floor_us:.0f} µs")  # fmt: skip
    threaded = [r for k, r in rows.items() if "thread" in k]
    if threaded and rows["single env, compiled closed loop"] is not None:
        lean = min(r.cpu_us for r in threaded)
        single_cpu = rows["single env, compiled closed loop"].cpu_us
        print(f"  CPU per env step, threaded batched form vs single env: {lean:.0f} vs "
              f"{single_cpu:.0f} µs ({single_cpu / lean:.2f}x less; a second idle core "
              "doubles the batched form's share)")  # fmt: skip
    plain, single = rows["single env, plain closed loop"], rows["single env, compiled closed loop"]
    batched = [r for k, r in rows.items() if k.startswith("batched") and r is not None]
    if single is not None:
        ok = "met" if single >= PLANT_SINGLE * plain else "NOT met"
        print(f"  target single >= {PLANT_SINGLE:g}x plain: {single / plain:.1f}x ({ok})")
    if batched and single is not None:
        ok = "met" if max(batched) >= PLANT_BATCHED * single else "NOT met"
        print(f"  target batched >= {PLANT_BATCHED:g}x single: {max(batched) / single:.2f}x ({ok})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="per measurement")
    ap.add_argument("--only", choices=("comm", "plant"), default=None)
    ap.add_argument("--repeat", type=int, default=1, help="with the plant: best of this many")
    a = ap.parse_args()
    sec, cores = a.seconds, os.cpu_count() or 1
    print(f"load average at the start: {os.getloadavg()[0]:.2f} ({cores} cores)")
    if a.only != "plant":
        comm_rows(sec, cores)
    if a.only != "comm":
        plant_rows(sec, cores, a.repeat)
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
