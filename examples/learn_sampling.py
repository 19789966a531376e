"""Learn a sampling policy with CMA-ES on ``carrynet/SamplingPeriod-v0`` and compare it, paired
by seed, with the FF+PI controller (S1) and the fixed period (S0).

The policy is ``T_s = clip(a + b * D_hat + c * loss_recent, T_min, T_max)`` (then rounded up
to whole slots by the environment), three numbers tuned by CMA-ES (``cma``) to minimise the
mean ``J_combined`` over training seeds, run in the batched communication-only environment.
It is then evaluated on held-out seeds; FF+PI and the fixed period run ``carrynet.run`` with
the same seeds, which the environment reproduces exactly (``tests/test_gym.py``), so the
differences are paired (common random numbers). Output: a table on stdout and, with
``--out PATH``, a figure ``PATH.png`` and ``PATH.pdf``.

    python examples/learn_sampling.py --out results/learn_sampling      # about 30 s
    python examples/learn_sampling.py --quick                           # a few seconds

Hook for a schedule computed elsewhere (an "oracle"): ``--oracle module:function`` with
``function(cfg, seed) -> (n_decisions,)`` periods in seconds, played through the same
environment and added to the comparison.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from pathlib import Path

import cma
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import carrynet  # noqa: E402
from carrynet.gym import SamplingPeriodVecEnv  # noqa: E402
from carrynet.store.stats import mean_ci, paired_diff  # noqa: E402

SCALE = np.array([0.03, 1.0, 0.1])  # a (s), b (s/s), c (s per unit loss) per unit of x
OFFSET = np.array([0.06, 0.0, 0.0])


def policy_params(x: np.ndarray) -> np.ndarray:
    """CMA-ES coordinates ``(C, 3)`` -> ``(a, b, c)`` per candidate."""
    return OFFSET + SCALE * np.atleast_2d(x)


class Evaluator:
    """Mean ``J_combined`` of candidate policies over fixed seeds, in one batched env."""

    def __init__(self, n_candidates: int, seeds: list[int], env_kwargs: dict) -> None:
        self.seeds, self.n_cand = list(seeds), n_candidates
        self.env = SamplingPeriodVecEnv(n_candidates * len(seeds), **env_kwargs)
        s = self.env.opts.cfg.sampling
        self.t_min, self.t_max = s.t_min_s, s.t_max_s

    def run(self, periods_of: Callable[[np.ndarray, int], np.ndarray]) -> np.ndarray:
        """``J_combined (n_candidates, n_seeds)``; ``periods_of(obs, step) -> (B,)``."""
        env, n = self.env, self.env.num_envs
        obs, _ = env.reset(seed=[self.seeds[b % len(self.seeds)] for b in range(n)])
        ret, done, k = np.zeros(n), np.zeros(n, dtype=bool), 0
        while not done.all():
            obs, r, term, _, _ = env.step(periods_of(obs, k)[:, None])
            ret += np.where(done, 0.0, r)
            done |= term
            k += 1
        return (-ret).reshape(self.n_cand, len(self.seeds))

    def policies(self, params: np.ndarray) -> np.ndarray:
        """``J_combined`` of the parametric policies ``params (n_candidates, 3)``."""
        per_env = np.repeat(params, len(self.seeds), axis=0)
        a, b, c = per_env[:, 0], per_env[:, 1], per_env[:, 2]
        return self.run(lambda obs, k: np.clip(a + b * obs[:, 0] + c * obs[:, 1],
                                               self.t_min, self.t_max))  # fmt: skip


def tune(args: argparse.Namespace, env_kwargs: dict) -> tuple[np.ndarray, list[float]]:
    """CMA-ES on the training seeds; the best parameters and the best mean per generation."""
    rng = np.random.default_rng(args.seed)  # CMA-ES samples from this generator only
    opts = {"popsize": args.popsize, "maxiter": args.generations, "verbose": -9,
            "seed": float("nan"), "randn": lambda *shape: rng.standard_normal(shape)}  # fmt: skip
    es = cma.CMAEvolutionStrategy(np.zeros(3), 0.5, opts)
    ev = Evaluator(args.popsize, list(range(args.train_seeds)), env_kwargs)
    curve = []
    while not es.stop():
        xs = es.ask()
        j = ev.policies(policy_params(np.array(xs))).mean(axis=1)
        es.tell(xs, j.tolist())
        curve.append(float(es.result.fbest))
        print(f"generation {len(curve):3d}: best mean J_combined {curve[-1]:.5f}", flush=True)
    return policy_params(es.result.xbest)[0], curve


def baselines(seeds: list[int], env_kwargs: dict) -> dict[str, np.ndarray]:
    """FF+PI (S1), the fixed period (S0) and the oracle schedule (``sampling.policy =
    "oracle"``, which knows the phases in advance) on ``seeds`` with the environment's mission:
    J_combined per seed."""
    cfg = SamplingPeriodVecEnv(1, **env_kwargs).opts.cfg
    ov = {"mission.n_segments": cfg.mission.n_segments}
    out = {}
    oracle = {**ov, "sampling.policy": "oracle"}  # knows the channel's phases in advance
    for name, sc, o in (("FF+PI (S1)", "S1", ov), ("fixed (S0)", "S0", ov),
                        ("oracle schedule", "S1", oracle)):  # fmt: skip
        runs = [carrynet.run(sc, seed=s, comm_only=True, profile=cfg.channel.profile,
                             overrides=o) for s in seeds]  # fmt: skip
        out[name] = np.array([r.summary["J_combined"] for r in runs])
    return out


def oracle_row(spec: str, seeds: list[int], env_kwargs: dict) -> np.ndarray:
    """J_combined per seed of the schedule ``module:function(cfg, seed)`` (the hook)."""
    module, _, name = spec.partition(":")
    fn = getattr(importlib.import_module(module), name)
    ev = Evaluator(1, seeds, env_kwargs)
    cfg = ev.env.opts.cfg
    plans = [np.asarray(fn(cfg.replace(seed=s), s), dtype=float) for s in seeds]
    return ev.run(lambda obs, k: np.array([p[min(k, p.size - 1)] for p in plans]))[0]


def report(rows: dict[str, np.ndarray], seeds: list[int], ref_names: list[str]) -> list:
    """Print mean J_combined per policy and the paired differences of the first row."""
    print(f"\nheld-out seeds {seeds[0]}..{seeds[-1]} ({len(seeds)}), mean J_combined, 95 % CI:")
    for name, j in rows.items():
        ci = mean_ci(j)
        print(f"  {name:22s} {ci.mean:.5f}  [{ci.lo:.5f}, {ci.hi:.5f}]")
    first = next(iter(rows))
    diffs = []
    for ref in ref_names:
        d = paired_diff(dict(zip(seeds, rows[first], strict=True)),
                        dict(zip(seeds, rows[ref], strict=True)))  # fmt: skip
        diffs.append((ref, d))
        print(f"  {first} - {ref}: {d.mean:+.5f}  [{d.lo:+.5f}, {d.hi:+.5f}] (paired)")
    return diffs


def figure(rows: dict, diffs: list, curve: list[float], out: Path) -> None:
    """Three panels: mean J per policy, paired differences, the training curve."""
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True)
    cis = [mean_ci(j) for j in rows.values()]
    y = np.arange(len(cis))
    ax[0].errorbar([c.mean for c in cis], y, xerr=[[c.mean - c.lo for c in cis],
                   [c.hi - c.mean for c in cis]], fmt="o", capsize=4)  # fmt: skip
    ax[0].set(yticks=y, yticklabels=list(rows), xlabel="mean J_combined (held-out seeds)")
    y = np.arange(len(diffs))
    ax[1].errorbar([d.mean for _, d in diffs], y, xerr=[[d.mean - d.lo for _, d in diffs],
                   [d.hi - d.mean for _, d in diffs]], fmt="o", capsize=4, color="C1")  # fmt: skip
    ax[1].axvline(0.0, color="0.5", lw=0.8)
    ax[1].set(yticks=y, yticklabels=[f"tuned - {r}" for r, _ in diffs],
              xlabel="paired difference of J_combined, 95 % CI")  # fmt: skip
    ax[2].plot(np.arange(1, len(curve) + 1), curve, marker=".")
    ax[2].set(xlabel="CMA-ES generation", ylabel="best mean J_combined (training)")
    out.parent.mkdir(parents=True, exist_ok=True)
    for ext in (".png", ".pdf"):
        fig.savefig(out.with_suffix(ext), dpi=150)
    plt.close(fig)
    print(f"figure: {out.with_suffix('.png')} and {out.with_suffix('.pdf')}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a reduced run (tests)")
    ap.add_argument("--out", type=Path, help="figure path, written as PATH.png and PATH.pdf")
    ap.add_argument("--profile", default="nominal")
    ap.add_argument("--train-seeds", type=int, default=16)
    ap.add_argument("--eval-seeds", type=int, default=40)
    ap.add_argument("--generations", type=int, default=25)
    ap.add_argument("--popsize", type=int, default=8)
    ap.add_argument("--seed", type=int, default=1, help="seed of CMA-ES's own sampling")
    ap.add_argument("--oracle", help="module:function giving a schedule per seed (hook)")
    args = ap.parse_args(argv)
    env_kwargs = {"scenario": "S1", "profile": args.profile}
    if args.quick:
        args.train_seeds, args.eval_seeds, args.generations, args.popsize = 3, 4, 3, 4
        env_kwargs["horizon_s"] = 20.0
    best, curve = tune(args, env_kwargs)
    print(f"tuned: T_s = clip({best[0]:.4f} + {best[1]:.3f} D_hat + {best[2]:.4f} loss)")
    seeds = list(range(1000, 1000 + args.eval_seeds))
    rows = {"tuned": Evaluator(1, seeds, env_kwargs).policies(best[None, :])[0]}
    rows.update(baselines(seeds, env_kwargs))
    ev = Evaluator(1, seeds, env_kwargs)
    rows[f"fixed T_max ({ev.t_max:g} s)"] = ev.run(lambda obs, k: np.full(len(seeds), ev.t_max))[0]
    if args.oracle:
        rows["oracle"] = oracle_row(args.oracle, seeds, env_kwargs)
    diffs = report(rows, seeds, [k for k in rows if k != "tuned"])
    if args.out is not None:
        figure(rows, diffs, curve, args.out)


if __name__ == "__main__":
    main()
