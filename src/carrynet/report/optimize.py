"""The report of an optimisation store (``carrynet optimize``; ``carrynet report DIR``): the
finding on held-out seeds, the Pareto front with each objective's 95 % interval, the paper's
designs, the front's 2-D projections, the parameter importances and the throughput.

It reads the store's tables only (``trials.parquet``, ``pareto.parquet``,
``references.parquet``, ``importances.parquet``, ``verify.parquet``, ``manifest.json``) and
writes ``DIR/report.md``, ``DIR/report.html`` (images embedded) and ``DIR/report/``.
"""

from __future__ import annotations

import base64
import html
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd

from carrynet._version import __version__
from carrynet.errors import ConfigError
from carrynet.report import tables
from carrynet.report.figures import common
from carrynet.report.figures import optimize as figs
from carrynet.report.style import figure_style
from carrynet.store.files import read_json

PARAM_PREFIX = figs.PARAM_PREFIX


def is_optimize_store(root: str | Path) -> bool:
    """Whether ``root`` holds an optimisation (its manifest says ``study: optimize``)."""
    m = read_json(Path(root) / "manifest.json")
    return isinstance(m, dict) and m.get("study") == "optimize"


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


def build_optimize_report(
    out_dir: str | Path, *, progress: Callable[[str], None] | None = None
) -> Path:
    """Write the report of the optimisation store ``out_dir``; returns ``report.html``."""
    say = progress or (lambda _m: None)
    t0 = time.perf_counter()
    root = Path(out_dir).absolute()
    manifest = read_json(root / "manifest.json") or {}
    spec = manifest.get("spec") or {}
    objectives = [(m, d) for m, d in spec.get("objectives", [])]
    metrics = [m for m, _ in objectives]
    trials, front = _read(root, "trials"), _read(root, "pareto")
    if trials.empty:
        raise ConfigError(f"{root}: no trials.parquet; run carrynet optimize first")
    refs, imps, verify = (_read(root, n) for n in ("references", "importances", "verify"))
    fig_dir, tab_dir = root / "report" / "figures", root / "report" / "tables"
    shown: list[tuple[str, Path | None, str | None]] = []
    specs = [
        (
            f"front_{objectives[a][0]}_{objectives[b][0]}",
            lambda a=a, b=b: figs.front_figure(trials, front, refs, objectives, (a, b)),
        )
        for a, b in figs.front_pairs(objectives)
    ]
    specs.append(("importances", lambda: figs.importances_figure(imps)))
    for name, fn in specs:
        try:
            with figure_style():
                fig = fn()
            png, _pdf = common.save(fig, fig_dir, name)
            shown.append((name, png, None))
        except common.NotAvailable as exc:
            shown.append((name, None, str(exc)))
        say(f"figure {name}: {shown[-1][2] or 'ok'}")
    views = {
        "front": ("The Pareto front (training seeds)", front_table(front, metrics)),
        "verify": (
            "The front on held-out seeds, paired against the reference",
            verify_view(verify),
        ),
        "references": ("The paper's designs (training seeds)", references_view(refs, metrics)),
        "throughput": ("Throughput per process", throughput_view(manifest)),
    }
    for name, (_title, df) in views.items():
        tables.write(df, tab_dir, f"optimize_{name}")
    meta = _meta(root, manifest, trials, front)
    (root / "report.md").write_text(_markdown(meta, views, shown, root))
    out = root / "report.html"
    out.write_text(_html(meta, views, shown))
    say(f"report: {out} ({time.perf_counter() - t0:.1f} s)")
    return out


def _meta(root: Path, manifest: dict[str, Any], trials: pd.DataFrame, front: pd.DataFrame):
    spec = manifest.get("spec") or {}
    states = trials["state"].value_counts().to_dict()
    opt = manifest.get("optuna") or {}
    params = [
        f"{p['key']} "
        + (
            f"in {{{', '.join(map(str, p['choices']))}}}"
            if p["kind"] == "categorical"
            else f"in [{p['low']:g}, {p['high']:g}]" + (" (log)" if p.get("log") else "")
        )
        for p in spec.get("params", [])
    ]
    seeds = manifest.get("seeds") or []
    verify = manifest.get("verify") or {}
    lines = [
        f"Scenario {spec.get('scenario')} ({spec.get('profile')}, N={spec.get('n_robots')}, "
        f"{'communication only' if spec.get('comm_only') else 'with the plant'}); "
        f"seeds {seeds[0] if seeds else '?'}..{seeds[-1] if seeds else '?'} for every trial.",
        "Parameters: " + "; ".join(params) + ".",
        "Objectives: "
        + ", ".join(f"{m} ({d[:3]})" for m, d in spec.get("objectives", []))
        + (f"; constraints {', '.join(spec['constraints'])}" if spec.get("constraints") else "")
        + ".",
        f"Study {opt.get('study_name')!r} ({opt.get('sampler')}, seed "
        f"{opt.get('sampler_seed')}; Optuna {opt.get('version')}) in {opt.get('storage')}: "
        + ", ".join(f"{int(v)} {str(k).lower()}" for k, v in states.items())
        + f"; {len(front)} designs on the front.",
    ]
    if verify:
        vs = verify.get("seeds") or []
        lines.append(
            f"Held-out seeds {vs[0]}..{vs[-1]} against the paper's {verify.get('reference')}."
        )
    return {
        "root": str(root),
        "lines": lines,
        "finding": verify.get("finding"),
        "version": __version__,
    }


def _markdown(meta, views, shown, root: Path) -> str:
    out = [
        "# carrynet optimisation report",
        "",
        f"Store `{meta['root']}` · carrynet {meta['version']}",
        "",
    ]
    out += [f"- {line}" for line in meta["lines"]] + [""]
    if meta["finding"]:
        out += ["## Finding", "", meta["finding"][0].upper() + meta["finding"][1:] + ".", ""]
    for _name, (title, df) in views.items():
        out += [f"## {title}", "", tables.to_markdown(df) if len(df) else "(none)", ""]
    out += ["## Figures", ""]
    for name, png, missing in shown:
        out.append(
            f"![{name}]({png.relative_to(root).as_posix()})" if png else f"{name}: {missing}"
        )
        out.append("")
    return "\n".join(out)


def _html(meta, views, shown) -> str:
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        "<title>carrynet optimisation report</title>",
        "<style>body{font-family:system-ui,sans-serif;max-width:1400px;margin:1em auto;"
        "padding:0 1em}table{border-collapse:collapse;font-size:.85em}td,th{border:1px "
        "solid #ccc;padding:2px 6px}img{max-width:100%}</style></head><body>",
        "<h1>carrynet optimisation report</h1>",
        f"<p>Store <code>{html.escape(meta['root'])}</code> · carrynet "
        f"{html.escape(meta['version'])}</p><ul>",
    ]
    parts += [f"<li>{html.escape(line)}</li>" for line in meta["lines"]] + ["</ul>"]
    if meta["finding"]:
        parts += ["<h2>Finding</h2>", f"<p>{html.escape(meta['finding'])}.</p>"]
    for _name, (title, df) in views.items():
        body = df.to_html(index=False, escape=True, na_rep="n/a") if len(df) else "<p>(none)</p>"
        parts += [f"<h2>{html.escape(title)}</h2>", body]
    parts.append("<h2>Figures</h2>")
    for name, png, missing in shown:
        if png is None:
            parts.append(f"<p>{html.escape(name)}: {html.escape(missing or '')}</p>")
            continue
        data = base64.b64encode(png.read_bytes()).decode()
        parts.append(
            f'<figure><img alt="{html.escape(name)}" src="data:image/png;base64,'
            f'{data}"><figcaption>{html.escape(name)}</figcaption></figure>'
        )
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
