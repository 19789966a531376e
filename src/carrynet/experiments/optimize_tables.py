"""The tables of an optimisation store, from the Optuna study (every process's trials) and the
evaluations: ``trials.parquet``, ``pareto.parquet``, ``references.parquet`` (the paper's
designs on the training seeds), ``importances.parquet`` and ``verify.parquet`` (the front on
held-out seeds against the paper's design). Columns: docs/experiments.md, "Optimisation".

Per objective ``m`` a table has ``m`` (the mean over seeds) and ``m_ci95_lo``, ``m_ci95_hi``
(the 95 % Student-t interval of the mean, :func:`carrynet.store.stats.mean_ci`).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import optuna
import pandas as pd
from optuna.trial import TrialState

from carrynet.experiments.evaluate import CellResult, OptimizeSpec
from carrynet.experiments.pareto import dominates_95, non_dominated, paired_verdict

PARAM_PREFIX = "param."


def _stat_columns(stats: dict[str, Any], metrics: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for m in metrics:
        s = stats.get(m) or {}
        out[m] = _num(s.get("mean"))
        out[f"{m}_ci95_lo"] = _num(s.get("ci95_lo"))
        out[f"{m}_ci95_hi"] = _num(s.get("ci95_hi"))
    n = [s.get("n") for s in stats.values() if isinstance(s, dict) and s.get("n") is not None]
    out["n_seeds"] = int(min(n)) if n else 0
    return out


def _num(v: Any) -> float:
    return math.nan if v is None else float(v)


def trials_table(study: optuna.Study, spec: OptimizeSpec) -> pd.DataFrame:
    """One row per trial of the study: ``number``, ``state``, ``cell``, ``param.<key>``, per
    metric its mean and interval, ``n_seeds``, ``feasible``, ``fail_reason``, ``retry_of``,
    the worker's ``host`` and ``pid``, ``wall_s``, ``n_executed`` (runs this trial ran; 0 when
    the store had them all) and the start and end times."""
    rows = []
    for t in study.get_trials(deepcopy=False):
        ua = t.user_attrs
        worker = ua.get("carrynet_worker") or {}
        cons = ua.get("constraint") or []
        row: dict[str, Any] = {
            "number": t.number,
            "state": t.state.name,
            "cell": ua.get("cell"),
            **{f"{PARAM_PREFIX}{p.key}": t.params.get(p.key) for p in spec.params},
            **_stat_columns(ua.get("stats") or {}, spec.metrics),
            "feasible": bool(t.state == TrialState.COMPLETE and all(c <= 0 for c in cons)),
            "fail_reason": ua.get("fail_reason"),
            "retry_of": ua.get("retry_of"),
            "host": worker.get("host"),
            "pid": worker.get("pid"),
            "wall_s": ua.get("wall_s"),
            "n_executed": ua.get("n_executed"),
            "datetime_start": t.datetime_start,
            "datetime_complete": t.datetime_complete,
        }
        rows.append(row)
    df = pd.DataFrame(rows)
    for col in ("cell", "fail_reason", "host", "state"):
        if col in df:
            df[col] = df[col].astype("string")
    for p in spec.params:  # a categorical of mixed types is stored as text
        col = f"{PARAM_PREFIX}{p.key}"
        if col in df and p.kind == "categorical" and df[col].dtype == object:
            df[col] = df[col].astype("string")
    return df


def pareto_table(trials: pd.DataFrame, spec: OptimizeSpec) -> pd.DataFrame:
    """The non-dominated designs among the complete, feasible trials (on the objectives'
    means), one per design (the lowest trial number of equal designs), sorted by the first
    objective."""
    if trials.empty:
        return trials.copy()
    ok = trials[(trials["state"] == "COMPLETE") & trials["feasible"]]
    pcols = [f"{PARAM_PREFIX}{p.key}" for p in spec.params]
    ok = ok.sort_values("number").drop_duplicates(subset=pcols, keep="first")
    metrics = [o.metric for o in spec.objectives]
    mask = non_dominated(ok[metrics].to_numpy(dtype=float), [o.sign for o in spec.objectives])
    front = ok[mask]
    return front.sort_values([metrics[0], "number"]).reset_index(drop=True)


def references_table(results: dict[str, CellResult], spec: OptimizeSpec) -> pd.DataFrame:
    """The paper's designs (cell ``paper:<scenario>``) on the training seeds."""
    rows = []
    for name, res in results.items():
        row = {
            "cell": name,
            "scenario": name.split(":", 1)[-1],
            "status": res.status,
            "error": res.error,
            **_stat_columns(res.stats, spec.metrics),
        }
        rows.append(row)
    return pd.DataFrame(rows)


def importances_table(study: optuna.Study, spec: OptimizeSpec) -> pd.DataFrame:
    """Each parameter's importance (Optuna's PED-ANOVA, which needs no other package) over the
    complete trials: per objective (the importance of reaching its best 10 %, the objective
    sign-adjusted so that lower is better) and, with several objectives, ``objective`` =
    ``front`` (of reaching the Pareto front). Empty when fewer than two trials."""
    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    cols = ["objective", "param", "importance"]
    if len(done) < 2:
        return pd.DataFrame(columns=cols)
    targets: list[tuple[str, Any]] = [
        (o.metric, lambda t, j=j, s=o.sign: s * t.values[j]) for j, o in enumerate(spec.objectives)
    ]
    if len(spec.objectives) > 1:
        targets.append(("front", None))
    rows = []
    for name, target in targets:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                imp = optuna.importance.get_param_importances(
                    study,
                    target=target,
                    evaluator=optuna.importance.PedAnovaImportanceEvaluator(),
                )
        except (RuntimeError, ValueError, ZeroDivisionError):  # too few trials or no variance
            continue
        rows += [{"objective": name, "param": k, "importance": float(v)} for k, v in imp.items()]
    return pd.DataFrame(rows, columns=cols)


def verify_table(
    front: pd.DataFrame,
    results: dict[str, CellResult],
    reference: str,
    spec: OptimizeSpec,
) -> pd.DataFrame:
    """One row per (front design, objective) on the held-out seeds: the design's and the
    reference's means, the paired difference design - reference with its 95 % interval,
    ``better_95``, ``tie`` and ``dominates_95`` (:func:`carrynet.experiments.pareto.
    dominates_95`, the same on every row of a design). A design or reference that failed has
    no rows."""
    ref = results.get(reference)
    rows: list[dict[str, Any]] = []
    if ref is None or ref.status != "ok":
        return pd.DataFrame(rows)
    for _, d in front.iterrows():
        res = results.get(f"verify:{d['cell']}")
        if res is None or res.status != "ok":
            continue
        verdicts = [
            paired_verdict(res.by_seed[o.metric], ref.by_seed[o.metric], o.sign)
            for o in spec.objectives
        ]
        dom = dominates_95(verdicts)
        for o, v in zip(spec.objectives, verdicts, strict=True):
            rows.append(
                {
                    "number": int(d["number"]),
                    "cell": d["cell"],
                    **{c: d[c] for c in front.columns if c.startswith(PARAM_PREFIX)},
                    "objective": o.metric,
                    "direction": o.direction,
                    "mean": res.mean(o.metric),
                    "reference_mean": ref.mean(o.metric),
                    **v,
                    "dominates_95": dom,
                }
            )
    return pd.DataFrame(rows)


def summary_line(verify: pd.DataFrame, reference: str) -> str:
    """One sentence: which front designs dominate the reference on the held-out seeds."""
    if verify.empty:
        return f"no front design could be compared with {reference} on the held-out seeds"
    doms = verify[verify["dominates_95"]]
    n_front = verify["number"].nunique()
    if doms.empty:
        return (
            f"none of the {n_front} front designs dominates {reference} with 95 % "
            "confidence on the held-out seeds" + _partial(verify)
        )
    parts = []
    for num, g in doms.groupby("number", sort=True):
        diffs = ", ".join(
            f"{r.objective} {r.diff_mean:+.4g} [{r.diff_ci95_lo:+.4g}, {r.diff_ci95_hi:+.4g}]"
            for r in g.itertuples()
        )
        parts.append(f"trial {num} ({diffs})")
    return (
        f"{doms['number'].nunique()} of {n_front} front designs dominate {reference} "
        f"with 95 % confidence on the held-out seeds: " + "; ".join(parts)
    )


def worse_95(row: Any) -> bool:
    """The paired interval lies entirely on the bad side of 0."""
    sign = 1.0 if row.direction == "minimize" else -1.0
    return min(sign * row.diff_ci95_lo, sign * row.diff_ci95_hi) > 0


def _partial(verify: pd.DataFrame) -> str:
    """``"; 8 are better on J_combined, jain and not worse on J_imb_mean (95 %)"``: the
    designs better on some objectives and significantly worse on none, by what they win."""
    groups: dict[tuple[str, ...], list[int]] = {}
    for num, g in verify.groupby("number", sort=True):
        rows = list(g.itertuples())
        better = tuple(r.objective for r in rows if r.better_95)
        if better and not any(worse_95(r) for r in rows):
            groups.setdefault(better, []).append(int(num))
    parts = []
    for better, nums in sorted(groups.items(), key=lambda kv: -len(kv[1])):
        g = verify[verify["number"].isin(nums)]
        rest = [o for o in dict.fromkeys(verify["objective"]) if o not in better]
        wins = ", ".join(_best(gg, o) for o, gg in g.groupby("objective", sort=False))
        parts.append(
            f"{len(nums)} (trials {', '.join(map(str, nums))}) are better on "
            f"{', '.join(better)} and not significantly worse on {', '.join(rest) or 'any'} "
            f"(paired differences, best design: {wins})"
        )
    return ("; " + "; ".join(parts)) if parts else ""


def _best(g: pd.DataFrame, objective: str) -> str:
    """``"J_combined -0.0134 [-0.0143, -0.0126] (trial 30)"``: the design whose paired
    difference is best on ``objective``, with its interval."""
    sign = 1.0 if g["direction"].iloc[0] == "minimize" else -1.0
    r = g.loc[(sign * g["diff_mean"]).idxmin()]
    return (
        f"{objective} {r['diff_mean']:+.3g} [{r['diff_ci95_lo']:+.3g}, {r['diff_ci95_hi']:+.3g}]"
        f" (trial {int(r['number'])})"
    )
