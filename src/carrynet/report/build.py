"""Build the report of a result store: ``DIR/report/`` (figures as PNG + PDF, tables as Markdown +
CSV), ``DIR/report.html`` (self-contained, images embedded) and ``DIR/report.md``.

Order: the headline first (the verdict counts, the main tables, the key figures, the findings
of the studies beyond the paper), then the readings of the paper and the claims they move,
then the full claims table, the other figures and the other tables.

The report reads the store only (:class:`carrynet.store.reader.StoreReader`: the statistics
are those of ``summary.parquet``, as the study wrote them); it never simulates.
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
from carrynet.report import figures, tables
from carrynet.report.claims import CONSISTENT, DIFFERS, MISSING, REPRODUCED, VERDICT_RULE
from carrynet.report.findings import findings
from carrynet.report.optimize import build_optimize_report, is_optimize_store
from carrynet.report.readings import ReadingResult, readings_report
from carrynet.store.reader import StoreReader

#: the figures and tables of the headline, in this order (the rest follow the claims)
KEY_FIGURES = ("overall", "comm_cost_breakdown", "fairness", "scalability")
HEADLINE_TABLES = ("main_nominal", "main_harsh")


def build_report(out_dir: str | Path, *, progress: Callable[[str], None] | None = None) -> Path:
    """Write the report of the store in ``out_dir``; returns the path of ``report.html``.

    A directory that is not a store, or a store without ``summary.parquet``, raises
    :class:`carrynet.errors.ConfigError` before anything is written. ``progress`` gets one
    line per figure and table.
    """
    if is_optimize_store(out_dir):  # carrynet optimize's store has its own report
        return build_optimize_report(out_dir, progress=progress)
    say = progress or (lambda _m: None)
    t0 = time.perf_counter()
    store = StoreReader(out_dir)
    store.summary  # noqa: B018 - fail now, in one line, when the store has no summary
    root = store.root
    fig_dir, tab_dir = root / "report" / "figures", root / "report" / "tables"
    figs: list[dict[str, Any]] = []
    for spec in figures.FIGURES:
        t = time.perf_counter()
        entry: dict[str, Any] = {"spec": spec, "png": None, "pdf": None, "missing": None}
        try:
            fig = figures.render(spec, store)
            entry["png"], entry["pdf"] = figures.save(fig, fig_dir, spec.name)
            entry["size_px"] = tuple(int(round(v)) for v in fig.get_size_inches() * fig.dpi)
        except figures.NotAvailable as exc:
            entry["missing"] = str(exc)
        figs.append(entry)
        say(f"figure {spec.name}: {entry['missing'] or 'ok'} ({time.perf_counter() - t:.2f} s)")
    studies = []
    for spec in figures.STUDY_FIGURES:  # only the studies the store holds
        try:
            fig = figures.render(spec, store)
        except figures.NotAvailable:
            continue
        png, pdf = figures.save(fig, fig_dir, spec.name)
        size = tuple(int(round(v)) for v in fig.get_size_inches() * fig.dpi)
        studies.append({"spec": spec, "png": png, "pdf": pdf, "missing": None, "size_px": size})
        say(f"figure {spec.name}: ok")
    tabs: list[dict[str, Any]] = []
    for name, title, fn in tables.TABLES:
        df = fn(store)
        md, csv = tables.write(df, tab_dir, name)
        tabs.append({"name": name, "title": title, "df": df, "md": md, "csv": csv})
        say(f"table {name}: {len(df)} rows")
    claims = next(t["df"] for t in tabs if t["name"] == "claims")
    meta = {
        "store": str(root),
        "version": __version__,
        "n_runs": len(store.runs),
        "plant": store.has_plant,
        "manifest": store.manifest,
        "built_s": time.perf_counter() - t0,
        "studies": studies,
        "findings": findings(store),
        "readings": readings_report(store),
    }
    (root / "report.md").write_text(_markdown(figs, tabs, claims, meta, root))
    out = root / "report.html"
    out.write_text(_html(figs, tabs, claims, meta))
    say(f"report: {out} ({time.perf_counter() - t0:.1f} s)")
    return out


def versions_line(manifest: dict[str, Any]) -> str:
    """What made the results, from the manifest: the carrynet and MuJoCo versions, Python and
    the platform; every version when the store's sessions used several, and the mix that
    ``--allow-mixed`` let in."""

    def seen(key: str) -> str:
        vals = [s.get(key) for s in manifest.get("sessions", [])] or [manifest.get(key)]
        return ", ".join("unknown" if v is None else str(v) for v in dict.fromkeys(vals))

    line = (
        f"Results made by carrynet {seen('carrynet_version')} · MuJoCo "
        f"{seen('mujoco_version')} · Python {seen('python')} · {seen('platform')}"
    )
    mixed = manifest.get("mixed") or []
    return line + (f" · mixed store: {'; '.join(mixed)}" if mixed else "")


def _counts(claims: pd.DataFrame) -> str:
    v = claims["verdict"].value_counts()
    return (
        f"{len(claims)} claims: {int(v.get(REPRODUCED, 0))} reproduced, "
        f"{int(v.get(CONSISTENT, 0))} consistent with one run, "
        f"{int(v.get(DIFFERS, 0))} differ, {int(v.get(MISSING, 0))} not available"
    )


# ---- Markdown ----------------------------------------------------------------------------------
def _split(figs: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(key figures in :data:`KEY_FIGURES` order, the others in theirs)."""
    by = {f["spec"].name: f for f in figs}
    key = [by[n] for n in KEY_FIGURES if n in by]
    return key, [f for f in figs if f["spec"].name not in KEY_FIGURES]


def _figure_markdown(f: dict[str, Any], root: Path) -> list[str]:
    spec = f["spec"]
    lines = [f"### {spec.title} ({spec.paper_ref})", ""]
    if f["missing"]:
        return [*lines, f"*{f['missing']}*", ""]
    rel = f["png"].relative_to(root).as_posix()
    pdf = f["pdf"].relative_to(root).as_posix()
    return [*lines, f"![{spec.title}]({rel})", "", f"{_caption(spec)} ([PDF]({pdf}))", ""]


def _markdown(figs, tabs, claims, meta, root: Path) -> str:
    key, rest = _split(figs)
    lines = [
        "# carrynet report",
        "",
        f"Store `{meta['store']}` · carrynet {meta['version']} · {meta['n_runs']} runs · "
        f"{'with' if meta['plant'] else 'without'} plant · built in "
        f"{meta['built_s']:.1f} s",
        "",
        versions_line(meta["manifest"]),
        "",
        "## What the study shows",
        "",
        f"The paper's quantitative claims: {_counts(claims)} (the full table and the verdict "
        "rule follow the readings below).",
        "",
    ]
    for t in tabs:
        if t["name"] in HEADLINE_TABLES:
            lines += [f"### {t['title']}", "", tables.to_markdown(t["df"]), ""]
    for f in key:
        lines += _figure_markdown(f, root)
    lines += _studies_markdown(meta, root)
    lines += _readings_markdown(meta["readings"])
    lines += [
        "## Claims of the paper",
        "",
        f"**Verdict rule.** {VERDICT_RULE}",
        "",
        _counts(claims),
        "",
        tables.to_markdown(claims),
        "",
        "## Figures",
        "",
    ]
    for f in rest:
        lines += _figure_markdown(f, root)
    lines += ["## Tables", ""]
    for t in tabs:
        if t["name"] == "claims" or t["name"] in HEADLINE_TABLES:
            continue
        lines += [f"### {t['title']}", "", tables.to_markdown(t["df"]), ""]
    return "\n".join(lines)


READINGS_INTRO = (
    "Where the paper's text admits another reading than the one carrynet implements "
    "(docs/model.md), the claims are evaluated again under it. Each reading follows from the "
    "paper's words quoted below; none is fitted to its numbers. Listed: the claims whose "
    "verdict moves."
)


def _readings_markdown(results: list[ReadingResult]) -> list[str]:
    if not results:
        return []
    lines = ["## Readings of the paper", "", READINGS_INTRO, ""]
    for r in results:
        rd = r.reading
        lines += [f"### {rd.name}: {rd.summary}", "", f"> {rd.sentence} ({rd.where})", ""]
        if r.status:
            lines += [f"*{r.status}*", ""]
            continue
        lines += [r.counts + ".", ""]
        if r.moved.empty:
            lines += ["No claim changes verdict.", ""]
        else:
            lines += [f"Claims that change verdict ({len(r.moved)}):", "",
                      tables.to_markdown(r.moved), ""]  # fmt: skip
    return lines


def _studies_markdown(meta: dict[str, Any], root: Path) -> list[str]:
    """The section of the studies beyond the paper (empty when the store has none)."""
    if not meta["findings"] and not meta["studies"]:
        return []
    lines = ["## Studies beyond the paper", ""]
    lines += [f"- **{name}.** {text}" for name, text in meta["findings"]]
    lines.append("")
    for f in meta["studies"]:
        spec = f["spec"]
        rel, pdf = (f[k].relative_to(root).as_posix() for k in ("png", "pdf"))
        lines += [f"### {spec.title} ({spec.paper_ref})", "", f"![{spec.title}]({rel})", "",
                  f"{_caption(spec)} ([PDF]({pdf}))", ""]  # fmt: skip
    return lines


def _caption(spec: figures.FigureSpec) -> str:
    doc = (spec.fn.__doc__ or "").strip().splitlines()[0]
    return doc


# ---- HTML --------------------------------------------------------------------------------------
_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1600px;
margin:1em auto;padding:0 1em;color:#222}
h1{font-size:1.6em} h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;font-size:12px;margin:.5em 0}
th,td{border:1px solid #ddd;padding:3px 6px;text-align:left;vertical-align:top}
th{background:#f3f3f3} tr.reproduced td.verdict{background:#dff0d8}
tr.differs td.verdict{background:#f8e0c8} tr.consistent td.verdict{background:#fdf3c8}
tr.missing td.verdict{background:#eee}
figure{margin:1em 0} figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:13px;color:#444} .na{color:#a00;font-style:italic}
.meta{color:#555;font-size:13px}
blockquote{margin:.4em 1em;padding:.2em .8em;border-left:3px solid #ccc;color:#444;
font-style:italic} details{margin:.4em 0} summary{cursor:pointer;color:#345}
"""


def _table_html(df: pd.DataFrame, verdict_col: str | None = None) -> str:
    def cell(v: Any) -> str:
        if isinstance(v, float):
            v = "-" if math.isnan(v) else f"{v:.4g}"
        return html.escape(str(v))

    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    rows = []
    for rec in df.to_dict("records"):
        cls = ""
        if verdict_col:
            v = rec.get(verdict_col, "")
            cls = {REPRODUCED: "reproduced", CONSISTENT: "consistent", DIFFERS: "differs"}.get(
                v, "missing"
            )
        tds = "".join(
            f'<td class="{"verdict" if c == verdict_col else ""}">{cell(x)}</td>'
            for c, x in rec.items()
        )
        rows.append(f'<tr class="{cls}">{tds}</tr>')
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def _figure_html(f: dict[str, Any]) -> str:
    spec = f["spec"]
    title = html.escape(f"{spec.title} ({spec.paper_ref})")
    data = base64.b64encode(f["png"].read_bytes()).decode("ascii")
    w, h = f["size_px"]
    rel_pdf = f"report/figures/{f['pdf'].name}"
    return (
        f'<figure id="fig-{spec.name}"><img alt="{html.escape(spec.title)}" '
        f'width="{w}" height="{h}" src="data:image/png;base64,{data}">'
        f"<figcaption><b>{title}</b>. {html.escape(_caption(spec))} "
        f'(<a href="{rel_pdf}">PDF</a>)</figcaption></figure>'
    )


def _studies_html(meta: dict[str, Any]) -> list[str]:
    if not meta["findings"] and not meta["studies"]:
        return []
    items = "".join(
        f"<li><b>{html.escape(n)}.</b> {html.escape(t)}</li>" for n, t in meta["findings"]
    )
    return [
        '<h2 id="studies">Studies beyond the paper</h2>',
        f"<ul>{items}</ul>",
        *(_figure_html(f) for f in meta["studies"]),
    ]


def _readings_html(results: list[ReadingResult]) -> list[str]:
    if not results:
        return []
    parts = [
        '<h2 id="readings">Readings of the paper</h2>',
        f"<p>{html.escape(READINGS_INTRO)}</p>",
    ]
    for r in results:
        rd = r.reading
        parts += [
            f'<h3 id="reading-{rd.name}">{html.escape(rd.name)}: {html.escape(rd.summary)}</h3>',
            f"<blockquote>{html.escape(rd.sentence)} ({html.escape(rd.where)})</blockquote>",
        ]
        if r.status:
            parts.append(f'<p class="na">{html.escape(r.status)}</p>')
            continue
        parts.append(f"<p>{html.escape(r.counts)}.</p>")
        if r.moved.empty:
            parts.append("<p>No claim changes verdict.</p>")
        else:
            parts += [f"<p>Claims that change verdict ({len(r.moved)}):</p>",
                      _table_html(r.moved, "reading verdict")]  # fmt: skip
        parts.append(
            f"<details><summary>All {len(r.affected)} affected claims</summary>"
            f"{_table_html(r.affected, 'reading verdict')}</details>"
        )
    return parts


def _figure_or_missing_html(f: dict[str, Any]) -> str:
    if not f["missing"]:
        return _figure_html(f)
    spec = f["spec"]
    title = html.escape(f"{spec.title} ({spec.paper_ref})")
    return (
        f'<figure id="fig-{spec.name}"><figcaption><b>{title}</b>: '
        f'<span class="na">{html.escape(f["missing"])}</span></figcaption></figure>'
    )


def _html(figs, tabs, claims, meta) -> str:
    key, rest = _split(figs)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        "<title>carrynet report</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>carrynet report</h1>",
        f'<p class="meta">Store <code>{html.escape(meta["store"])}</code> · carrynet '
        f"{html.escape(meta['version'])} · {meta['n_runs']} runs · "
        f"{'with' if meta['plant'] else 'without'} plant (MuJoCo) · built in "
        f"{meta['built_s']:.1f} s</p>",
        f'<p class="meta">{html.escape(versions_line(meta["manifest"]))}</p>',
        '<h2 id="headline">What the study shows</h2>',
        f"<p>The paper's quantitative claims: {html.escape(_counts(claims))} "
        '(<a href="#claims">full table and verdict rule</a>, after the '
        '<a href="#readings">readings</a>).</p>',
    ]
    for t in tabs:
        if t["name"] in HEADLINE_TABLES:
            parts += [f"<h3>{html.escape(t['title'])}</h3>", _table_html(t["df"])]
    parts += [_figure_or_missing_html(f) for f in key]
    parts += _studies_html(meta)
    parts += _readings_html(meta["readings"])
    parts += [
        '<h2 id="claims">Claims of the paper</h2>',
        f"<p><b>Verdict rule.</b> {html.escape(VERDICT_RULE)}</p>",
        f"<p>{html.escape(_counts(claims))}</p>",
        _table_html(claims, "verdict"),
        '<h2 id="figures">Figures</h2>',
    ]
    parts += [_figure_or_missing_html(f) for f in rest]
    parts.append('<h2 id="tables">Tables</h2>')
    for t in tabs:
        if t["name"] == "claims" or t["name"] in HEADLINE_TABLES:
            continue
        parts += [f"<h3>{html.escape(t['title'])}</h3>", _table_html(t["df"])]
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


__all__ = ["build_report"]
