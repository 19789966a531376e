"""The layout of an optimisation store (``carrynet optimize``; ``carrynet report DIR``), on the
frame every report shares (:mod:`carrynet.report.layouts`, :mod:`carrynet.report.page`):

1. "What the study shows": the search and its finding in words (the best design on the front
   per objective, beside the paper's reference design, with 95 % intervals; the finding on
   the held-out seeds), then the Pareto front, each objective as mean [95 % CI];
2. the front on the held-out seeds, paired against the reference design;
3. the front's 2-D projections and the parameter importances;
4. the paper's designs on the training seeds;
5. every trial (collapsed), and how the search ran (its settings, the throughput per process).

It reads the store's tables only (``trials.parquet``, ``pareto.parquet``,
``references.parquet``, ``importances.parquet``, ``verify.parquet``, ``manifest.json``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd
from matplotlib.figure import Figure

from carrynet.errors import ConfigError
from carrynet.report.figures import optimize as figs
from carrynet.report.figures.common import FigureSpec
from carrynet.report.layouts import ReportContext, register_layout
from carrynet.report.page import Items, Section, Table, Text
from carrynet.store.reader import StoreReader

PARAM_PREFIX = figs.PARAM_PREFIX


def _read(root: Path, name: str) -> pd.DataFrame:
    p = root / f"{name}.parquet"
    if not p.is_file():
        return pd.DataFrame()
    try:
        return pd.read_parquet(p)
    except Exception as exc:  # noqa: BLE001 - a damaged table: one line
        raise ConfigError(f"{p} cannot be read ({exc}); rerun carrynet optimize") from None


def _ci(mean: float, lo: float, hi: float) -> str:
    if not math.isfinite(mean):
        return "n/a"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return f"{mean:.4g}"
    return f"{mean:.4g} [{lo:.4g}, {hi:.4g}]"


def front_table(front: pd.DataFrame, metrics: list[str]) -> pd.DataFrame:
    """The front as shown: trial, parameters, each objective as ``mean [lo, hi]``."""
    if front.empty:
        return pd.DataFrame(columns=["trial"])
    out = pd.DataFrame({"trial": front["number"].astype(int)})
    for c in front.columns:
        if c.startswith(PARAM_PREFIX):
            out[c[len(PARAM_PREFIX) :]] = front[c].map(_short)
    for m in metrics:
        out[m] = [_ci(r[m], r[f"{m}_ci95_lo"], r[f"{m}_ci95_hi"]) for _, r in front.iterrows()]
    return out


def _short(v: Any) -> Any:
    return f"{v:.4g}" if isinstance(v, float) else v


def references_view(refs: pd.DataFrame, metrics: list[str]) -> pd.DataFrame:
    if refs.empty:
        return pd.DataFrame(columns=["design"])
    out = pd.DataFrame({"design": refs["scenario"]})
    for m in metrics:
        out[m] = [_ci(r[m], r[f"{m}_ci95_lo"], r[f"{m}_ci95_hi"]) for _, r in refs.iterrows()]
    return out


def verify_view(verify: pd.DataFrame) -> pd.DataFrame:
    """Per front design and objective: design vs reference on the held-out seeds."""
    if verify.empty:
        return pd.DataFrame(columns=["trial"])
    return pd.DataFrame(
        {
            "trial": verify["number"].astype(int),
            "objective": verify["objective"],
            "design": verify["mean"].map(lambda v: f"{v:.4g}"),
            "reference": verify["reference_mean"].map(lambda v: f"{v:.4g}"),
            "paired diff [95 % CI]": [
                _ci(r.diff_mean, r.diff_ci95_lo, r.diff_ci95_hi) for r in verify.itertuples()
            ],
            "better (95 %)": verify["better_95"].map(lambda b: "yes" if b else "no"),
            "dominates": verify["dominates_95"].map(lambda b: "yes" if b else "no"),
        }
    )


def throughput_view(manifest: dict[str, Any]) -> pd.DataFrame:
    rows = manifest.get("runs_per_process") or []
    return pd.DataFrame(
        [
            {
                "host": r.get("host"),
                "executor": r.get("executor"),
                "trials": r.get("trials_evaluated"),
                "loop (s)": round(float(r.get("loop_s") or 0.0), 1),
                "trials / min": (
                    round(float(r["trials_per_min"]), 2)
                    if r.get("trials_per_min") is not None
                    else None
                ),
            }
            for r in rows
        ]
    )


def trials_view(trials: pd.DataFrame, front: pd.DataFrame, metrics: list[str]) -> pd.DataFrame:
    """Every trial: its state, parameters, each objective as ``mean [lo, hi]``, whether it
    is feasible and on the front."""
    if trials.empty:
        return pd.DataFrame(columns=["trial"])
    on_front = set(front["number"].astype(int)) if len(front) else set()
    out = pd.DataFrame({"trial": trials["number"].astype(int), "state": trials["state"]})
    for c in trials.columns:
        if c.startswith(PARAM_PREFIX):
            out[c[len(PARAM_PREFIX) :]] = trials[c].map(_short)
    for m in metrics:
        out[m] = [_ci(r[m], r[f"{m}_ci95_lo"], r[f"{m}_ci95_hi"]) for _, r in trials.iterrows()]
    if "feasible" in trials:
        out["feasible"] = trials["feasible"].map({True: "yes", False: "no"}).fillna("-")
    out["on the front"] = ["yes" if n in on_front else "" for n in out["trial"]]
    return out


def _params_text(spec: dict[str, Any]) -> str:
    return "; ".join(
        f"{p['key']} "
        + (
            f"in {{{', '.join(map(str, p['choices']))}}}"
            if p["kind"] == "categorical"
            else f"in [{p['low']:g}, {p['high']:g}]" + (" (log)" if p.get("log") else "")
        )
        for p in spec.get("params", [])
    )


def _seeds_text(seeds: list[int]) -> str:
    return f"{seeds[0]}..{seeds[-1]}" if seeds else "?"


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def headline_text(
    manifest: dict[str, Any], trials: pd.DataFrame, front: pd.DataFrame, refs: pd.DataFrame
) -> str:
    """The search and what it found, in words: what was searched, the front's size, and per
    objective the front's best design against the paper's reference design (mean [95 % CI]
    on the training seeds)."""
    spec = manifest.get("spec") or {}
    reference = _reference(manifest)
    done = int((trials["state"] == "COMPLETE").sum()) if len(trials) else 0
    objectives = spec.get("objectives", [])
    text = (
        f"{_plural(done, 'complete trial')} of {spec.get('scenario')} ({spec.get('profile')} "
        f"channel, N = {spec.get('n_robots')}, "
        f"{'communication only' if spec.get('comm_only') else 'with the plant'}) over "
        f"{_params_text(spec)}, each on seeds {_seeds_text(manifest.get('seeds') or [])}, "
        f"for {', '.join(f'{m} ({d[:3]})' for m, d in objectives)}: "
        f"{_plural(len(front), 'design')} on the Pareto front."
    )
    ref_row = refs[refs["scenario"] == reference] if len(refs) and reference else refs.iloc[:0]
    best = []
    for m, d in objectives:
        if front.empty or m not in front:
            continue
        r = front.loc[front[m].idxmin() if d == "minimize" else front[m].idxmax()]
        part = f"{m} {_ci(r[m], r[f'{m}_ci95_lo'], r[f'{m}_ci95_hi'])} (trial {int(r['number'])})"
        if len(ref_row) and m in ref_row:
            q = ref_row.iloc[0]
            part += f" against {_ci(q[m], q[f'{m}_ci95_lo'], q[f'{m}_ci95_hi'])} for {reference}"
        best.append(part)
    if best:
        text += " The front's best, mean [95 % CI] over the seeds: " + "; ".join(best) + "."
    return text


def verify_text(manifest: dict[str, Any]) -> str:
    """The finding on the held-out seeds, in words (or that there was none)."""
    verify = manifest.get("verify") or {}
    finding = verify.get("finding")
    if not finding:
        return "The front was not run on held-out seeds (carrynet optimize --verify-seeds K)."
    seeds = _seeds_text(verify.get("seeds") or [])
    return f"On the held-out seeds {seeds}, paired per seed: {finding}."


def _reference(manifest: dict[str, Any]) -> str | None:
    verify = manifest.get("verify") or {}
    return verify.get("reference") or (manifest.get("optuna") or {}).get("reference")


def setup_items(root: Path, manifest: dict[str, Any], trials: pd.DataFrame) -> list:
    """How the search ran: scenario and seeds, parameters, objectives and constraints, the
    Optuna study (its storage relative to the store when it lies in it), the verification."""
    spec = manifest.get("spec") or {}
    opt = manifest.get("optuna") or {}
    states = trials["state"].value_counts().to_dict() if len(trials) else {}
    storage = str(opt.get("storage") or "")
    path = storage.split("///", 1)[-1] if storage.startswith("sqlite:///") else ""
    if path and Path(path).absolute().parent == root.absolute():
        storage = f"{Path(path).name} in the store"
    items = [
        ("Scenario", f"{spec.get('scenario')} ({spec.get('profile')}, N={spec.get('n_robots')}, "
                     f"{'communication only' if spec.get('comm_only') else 'with the plant'}); "
                     f"seeds {_seeds_text(manifest.get('seeds') or [])} for every trial"),
        ("Parameters", _params_text(spec)),
        ("Objectives", ", ".join(f"{m} ({d[:3]})" for m, d in spec.get("objectives", []))
         + (f"; constraints {', '.join(spec['constraints'])}" if spec.get("constraints") else "")),
        ("Study", f"{opt.get('study_name')!r} ({opt.get('sampler')}, seed "
                  f"{opt.get('sampler_seed')}; Optuna {opt.get('version')}) in {storage}: "
                  + ", ".join(f"{int(v)} {str(k).lower()}" for k, v in states.items())),
    ]  # fmt: skip
    verify = manifest.get("verify") or {}
    if verify:
        items.append(("Held-out seeds", f"{_seeds_text(verify.get('seeds') or [])} against "
                                        f"the paper's {verify.get('reference')}"))  # fmt: skip
    return items


def _drawn(fn: Callable[[], Figure], doc: str) -> Callable[[StoreReader], Figure]:
    """A figure function of the report's kind (it takes the store) drawing ``fn()``, whose
    caption (its docstring's first paragraph) is ``doc``."""

    def draw(_store: StoreReader) -> Figure:
        return fn()

    draw.__doc__ = doc
    return draw


def figure_specs(
    trials: pd.DataFrame,
    front: pd.DataFrame,
    refs: pd.DataFrame,
    imps: pd.DataFrame,
    objectives: list[tuple[str, str]],
) -> list[FigureSpec]:
    """One figure per pair of objectives (``front_<a>_<b>``), then the importances."""
    out = []
    for a, b in figs.front_pairs(objectives):
        (mx, _), (my, _) = objectives[a], objectives[b]
        doc = (
            f"Every complete trial (grey) and the Pareto front (blue, numbered by trial, with "
            f"95 % intervals over the training seeds) in the plane of {mx} and {my}, with the "
            "paper's designs on the same seeds (open markers)."
        )
        fn = _drawn(lambda a=a, b=b: figs.front_figure(trials, front, refs, objectives, (a, b)),
                    doc)  # fmt: skip
        out.append(FigureSpec(f"front_{mx}_{my}", f"{my} against {mx}", "carrynet optimize", fn))
    doc = (
        "How much each parameter moves each objective over the complete trials (PED-ANOVA; "
        "the importances of one objective sum to 1)."
    )
    fn = _drawn(lambda: figs.importances_figure(imps), doc)
    out.append(FigureSpec("importances", "Which parameters matter", "carrynet optimize", fn))
    return out


@register_layout("optimize")
def optimize_sections(ctx: ReportContext) -> list[Section]:
    """The sections of an optimisation's report (see the module)."""
    root, manifest = ctx.root, ctx.store.manifest
    spec = manifest.get("spec") or {}
    objectives = [(m, d) for m, d in spec.get("objectives", [])]
    metrics = [m for m, _ in objectives]
    trials, front = _read(root, "trials"), _read(root, "pareto")
    if trials.empty:
        raise ConfigError(f"{root}: no trials.parquet; run carrynet optimize first")
    refs, imps, verify = (_read(root, n) for n in ("references", "importances", "verify"))
    ref = _reference(manifest) or "the reference"
    verified: list[Any] = (
        [Table("optimize_verify", verify_view(verify))]
        if len(verify)
        else [Text("Not run: the front is verified with --verify-seeds K (K >= 2).", "na")]
    )
    n = len(trials)
    return [
        Section("headline", "What the study shows", [
            Text(headline_text(manifest, trials, front, refs), "lead"),
            Text(verify_text(manifest), "lead"),
            Table("optimize_front", front_table(front, metrics),
                  title="The Pareto front (training seeds): mean [95 % CI] over seeds"),
        ]),
        Section("verify", f"The front on held-out seeds, paired against {ref}", verified),
        Section("figures", "The front and the parameters",
                [ctx.figure(s) for s in figure_specs(trials, front, refs, imps, objectives)]),
        Section("references", "The paper's designs (training seeds)",
                [Table("optimize_references", references_view(refs, metrics))]),
        Section("trials", "Every trial", [
            Table("optimize_trials", trials_view(trials, front, metrics),
                  collapsed=f"All {n} trials: state, parameters, objectives, front"),
        ]),
        Section("setup", "How the search ran", [
            Items(setup_items(root, manifest, trials)),
            Table("optimize_throughput", throughput_view(manifest),
                  title="Throughput per process"),
        ]),
    ]  # fmt: skip
