"""Many environments stepped together, one process per core: the batched form of
``Leadership-v0``, of any leadership policy (dynamic ones included) and of any plant (with the
plant in the compiled closed loop ``make_vec`` gives the faster threaded form,
:mod:`carrynet.gym.plant_batched`, unless ``workers`` is given).

    envs = gymnasium.make_vec("carrynet/SamplingPeriod-v0", num_envs=8, workers=2,
                              vectorization_mode="vector_entry_point", comm_only=False)

Each worker process holds a contiguous share of the environments (the single environments of
:mod:`carrynet.gym.sampling_env` and :mod:`carrynet.gym.leadership_env`, whose plant runs in the
compiled closed loop) and steps its whole share per message, so one round trip serves many
environments. The parent merges the results in environment order exactly as
``gymnasium.vector.SyncVectorEnv`` does (next-step autoreset, its info merging), so both give
the same observations, rewards, terminations and infos for the same seeds and actions,
bit for bit (tested). Workers start by ``fork`` where the platform has it (the compiled code
is inherited), else ``spawn`` (they load it from numba's disk cache).
"""

from __future__ import annotations

import functools
import multiprocessing as mp
import os
from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array, iterate

from carrynet.gym.batched import SamplingPeriodVecEnv
from carrynet.gym.leadership_env import LeadershipEnv
from carrynet.gym.options import resolve_config, vector_seeds
from carrynet.gym.plant_batched import NotBatchable, PlantVecEnv
from carrynet.gym.sampling_env import SamplingPeriodEnv
from carrynet.net.leadership import is_dynamic


def _worker(conn, env_fn: Callable[[], gymnasium.Env], count: int) -> None:
    """Serve ``count`` environments of ``env_fn``: reset, step (with next-step autoreset),
    close. Answers ``("ok", results)`` or ``("error", message)``."""
    envs = [env_fn() for _ in range(count)]
    autoreset = [False] * count
    while True:
        cmd, arg = conn.recv()
        try:
            if cmd == "reset":
                seeds, options = arg
                pairs = zip(envs, seeds, strict=True)
                out = [env.reset(seed=s, options=options) for env, s in pairs]
                autoreset = [False] * count
            elif cmd == "step":
                out = []
                for i, (env, action) in enumerate(zip(envs, arg, strict=True)):
                    if autoreset[i]:
                        obs, info = env.reset()
                        out.append((obs, 0.0, False, False, info))
                    else:
                        out.append(env.step(action))
                    autoreset[i] = bool(out[-1][2] or out[-1][3])
            else:  # close
                for env in envs:
                    env.close()
                conn.send(("ok", None))
                conn.close()
                return
        except Exception as exc:  # noqa: BLE001 - reported to the parent, which raises it
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
            continue
        conn.send(("ok", out))


class ParallelVecEnv(VectorEnv):
    """``num_envs`` environments made by ``env_fn``, over ``workers`` processes (default: the
    cores, at most ``num_envs``); ``reset`` and ``step`` as ``SyncVectorEnv([env_fn] *
    num_envs)``. An error inside a worker is raised here as ``RuntimeError`` with its
    message; :meth:`close` stops the workers."""

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, env_fn: Callable[[], gymnasium.Env], num_envs: int,
                 workers: int | None = None) -> None:  # fmt: skip
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} is out of range: allowed [1, inf)")
        if workers is None:
            workers = min(num_envs, os.cpu_count() or 1)
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers={workers!r} is out of range: allowed [1, num_envs]")
        workers = min(workers, num_envs)
        probe = env_fn()  # the spaces (and the options checked here, before any process)
        self.num_envs = num_envs
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        probe.close()
        counts = [num_envs // workers + (1 if w < num_envs % workers else 0)
                  for w in range(workers)]  # fmt: skip
        self._bounds = np.cumsum([0, *counts])
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(method)
        self._conns, self._procs = [], []
        for count in counts:
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(child, env_fn, count), daemon=True)
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)
        self._obs = create_empty_array(self.single_observation_space, num_envs)
        self._closed = False

    def _call(self, cmd: str, args: list[Any]) -> list[Any]:
        """Send each worker its share and gather the answers, in environment order."""
        for conn, arg in zip(self._conns, args, strict=True):
            conn.send((cmd, arg))
        out, errors = [], []
        for conn in self._conns:
            status, value = conn.recv()
            if status == "error":
                errors.append(value)
            else:
                out.extend(value)
        if errors:
            raise RuntimeError(errors[0])
        return out

    def _shares(self, items: list[Any]) -> list[list[Any]]:
        b = self._bounds
        return [items[b[w] : b[w + 1]] for w in range(len(self._conns))]

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None):  # fmt: skip
        """Reset every environment (seed ``seed + i``, or ``seed[i]``)."""
        n = self.num_envs
        seeds = vector_seeds(seed, n)
        results = self._call("reset", [(s, options) for s in self._shares(seeds)])
        infos: dict[str, Any] = {}
        for i, (_, info) in enumerate(results):
            infos = self._add_info(infos, info, i)
        self._obs = concatenate(self.single_observation_space, [r[0] for r in results],
                                self._obs)  # fmt: skip
        return self._obs.copy(), infos

    def step(self, actions: Any):
        """One step of every environment (an environment that ended at the previous step is
        reset instead: reward 0, its action ignored)."""
        acts = list(iterate(self.action_space, actions))
        results = self._call("step", self._shares(acts))
        n = self.num_envs
        rewards, terms, truncs = np.zeros(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        infos: dict[str, Any] = {}
        for i, (_, r, term, trunc, info) in enumerate(results):
            rewards[i], terms[i], truncs[i] = r, term, trunc
            infos = self._add_info(infos, info, i)
        self._obs = concatenate(self.single_observation_space, [r[0] for r in results],
                                self._obs)  # fmt: skip
        return self._obs.copy(), rewards, terms, truncs, infos

    def close_extras(self, **kwargs: Any) -> None:
        if self._closed:
            return
        self._closed = True
        for conn in self._conns:
            try:
                conn.send(("close", None))
                conn.recv()
            except (BrokenPipeError, EOFError, OSError):
                pass
        for proc in self._procs:
            proc.join(timeout=5)


def batchable(cfg: Any) -> bool:
    """True when the batched form runs ``cfg`` as the single environment does: the parametric
    channel, a leader schedule drawn in advance and ``leadership.handover = "shared"``."""
    return (
        cfg.network.simulator == "parametric"
        and not is_dynamic(cfg.leadership.part)
        and cfg.leadership.handover == "shared"
    )


def sampling_vec(num_envs: int = 1, scenario: str = "S1", *, workers: int | None = None,
                 threads: int | None = None, **options: Any) -> VectorEnv:  # fmt: skip
    """The ``vector_entry_point`` of ``SamplingPeriod-v0``: the batched compiled form
    (:class:`~carrynet.gym.batched.SamplingPeriodVecEnv`) for communication only over the
    parametric channel with a leader schedule and one shared controller state
    (:func:`batchable`); with the plant in the compiled closed loop
    (:func:`~carrynet.gym.plant_batched.plant_batchable`) the threaded batched form
    (:class:`~carrynet.gym.plant_batched.PlantVecEnv`, ``threads``); else (ns-3, a per-robot
    handover or a dynamic leadership policy without the plant, ``reference=True``, or
    ``workers`` given) :class:`ParallelVecEnv`."""

    comm_only = options.get("comm_only", True)
    if workers is None:
        cfg = resolve_config(scenario, profile=options.get("profile"),
                             n_robots=options.get("n_robots"), horizon_s=None,
                             overrides=options.get("overrides"), sampling_policy=None)  # fmt: skip
        if comm_only is True and batchable(cfg):
            return SamplingPeriodVecEnv(num_envs, scenario, **options)
        if comm_only is False and not options.get("reference", False):
            try:
                return PlantVecEnv(num_envs, scenario, threads=threads, **options)
            except NotBatchable:
                pass
    return ParallelVecEnv(functools.partial(SamplingPeriodEnv, scenario, **options), num_envs,
                          workers)  # fmt: skip


def leadership_vec(num_envs: int = 1, scenario: str = "S2", *, workers: int | None = None,
                   **options: Any) -> VectorEnv:  # fmt: skip
    """The ``vector_entry_point`` of ``Leadership-v0``: :class:`ParallelVecEnv`."""
    return ParallelVecEnv(functools.partial(LeadershipEnv, scenario, **options), num_envs,
                          workers)  # fmt: skip
