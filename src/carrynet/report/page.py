"""The report as a page of sections made of a few kinds of block, rendered to HTML
(self-contained, images embedded) and to Markdown (images linked). Every layout
(:mod:`carrynet.report.layouts`) returns sections; this module alone knows HTML and Markdown.

Blocks: :class:`Text` (a paragraph), :class:`Items` (a bullet list), :class:`Quote`,
:class:`Table` (written as Markdown and CSV; optionally collapsed), :class:`Fig` (a rendered
figure or why it is missing), :class:`Details` (collapsed blocks) and a nested
:class:`Section`. A table cell may hold a second line after ``"\\n"`` (shown smaller).
"""

from __future__ import annotations

import base64
import html
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from carrynet.report.claims import CONSISTENT, DIFFERS, REPRODUCED
from carrynet.store.files import atomic_write_text


@dataclass
class Text:
    """A paragraph of plain text; ``cls`` a CSS class (``meta``, ``na``, ``lead``)."""

    text: str
    cls: str = ""


@dataclass
class Items:
    """A bullet list of ``(bold head, text)``; an empty head gives a plain item."""

    items: list[tuple[str, str]]


@dataclass
class Quote:
    text: str


@dataclass
class Table:
    """A table written to ``report/tables/<name>.md`` and ``.csv`` (``csv`` when given, the
    full data behind a shortened view, else ``df``); ``collapsed``: the summary line of a
    ``<details>`` that hides it; ``verdict_col`` colours rows by verdict."""

    name: str
    df: pd.DataFrame
    title: str = ""
    csv: pd.DataFrame | None = None
    collapsed: str | None = None
    verdict_col: str | None = None
    note: str = ""
    paths: dict[str, Path] = field(default_factory=dict)


@dataclass
class Fig:
    """A figure entry: ``spec`` (:class:`carrynet.report.figures.FigureSpec`), the ``png`` and
    ``pdf`` paths and ``size_px``, or ``missing`` (why it could not be drawn)."""

    spec: Any
    png: Path | None = None
    pdf: Path | None = None
    size_px: tuple[int, int] = (0, 0)
    missing: str | None = None


@dataclass
class Details:
    summary: str
    blocks: list[Any]


@dataclass
class Section:
    id: str
    title: str
    blocks: list[Any]
    level: int = 2


def caption(spec: Any) -> str:
    """The plain-words caption of a figure: the first paragraph of its function's docstring."""
    para = (spec.fn.__doc__ or "").strip().split("\n\n")[0]
    return " ".join(line.strip() for line in para.splitlines())


def write_tables(sections: list[Section], out_dir: Path) -> None:
    """Write every table of ``sections`` (Markdown and CSV) and record the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for t in walk(sections, Table):
        md, csv = out_dir / f"{t.name}.md", out_dir / f"{t.name}.csv"
        atomic_write_text(md, to_markdown(t.df))  # whole or not at all
        atomic_write_text(csv, (t.df if t.csv is None else t.csv).to_csv(index=False))
        t.paths = {"md": md, "csv": csv}


def walk(blocks: list[Any], kind: type) -> list[Any]:
    out = []
    for b in blocks:
        if isinstance(b, kind):
            out.append(b)
        if isinstance(b, (Section, Details)):
            out += walk(b.blocks, kind)
    return out


def _cell_text(v: Any) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.4g}"
    return str(v)


# ---- Markdown ----------------------------------------------------------------------------------
def md_text(text: Any) -> str:
    """``text`` safe in Markdown prose: HTML escaped as report.html escapes it (``<script>``
    shows as text, never runs), on one line."""
    return html.escape(str(text), quote=False).replace("\n", " ")


def md_code(text: Any) -> str:
    """``text`` as a Markdown code span that holds it whatever it contains: fenced by more
    backticks than its longest run of them, padded when it starts or ends with one."""
    s = str(text).replace("\n", " ")
    longest = max((len(r) for r in re.findall("`+", s)), default=0)
    fence = "`" * (longest + 1)
    pad = " " if s.startswith("`") or s.endswith("`") or not s.strip(" ") else ""
    return f"{fence}{pad}{s}{pad}{fence}"


def to_markdown(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table (a second line of a cell after ``<br>``); cells
    escaped by :func:`md_text` (and ``|``)."""
    cols = [md_text(c) for c in df.columns]

    def cell(v: Any) -> str:
        return "<br>".join(md_text(x).replace("|", "\\|") for x in _cell_text(v).split("\n"))

    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def markdown(title: str, header: list[Text], sections: list[Section], root: Path) -> str:
    lines = [f"# {title}", ""]
    for t in header:
        lines += [md_text(t.text), ""]
    for s in sections:
        lines += _md_section(s, root)
    return "\n".join(lines)


def _md_section(s: Section, root: Path) -> list[str]:
    lines = [f"{'#' * s.level} {md_text(s.title)}", ""]
    for b in s.blocks:
        lines += _md_block(b, root)
    return lines


def _md_block(b: Any, root: Path) -> list[str]:
    if isinstance(b, Section):
        return _md_section(b, root)
    if isinstance(b, Text):
        text = md_text(b.text)
        return [f"*{text}*" if b.cls == "na" else text, ""]
    if isinstance(b, Items):
        items = [(md_text(h), md_text(t)) for h, t in b.items]
        return [*(f"- **{h}.** {t}" if h else f"- {t}" for h, t in items), ""]
    if isinstance(b, Quote):
        return [f"> {md_text(b.text)}", ""]
    if isinstance(b, Table):
        csv = b.paths["csv"].relative_to(root).as_posix()
        body = [to_markdown(b.df), f"[CSV]({csv}){' · ' + b.note if b.note else ''}", ""]
        head = [f"### {b.title}", ""] if b.title else []
        if b.collapsed:
            return [*head, f"<details><summary>{b.collapsed}</summary>", "", *body,
                    "</details>", ""]  # fmt: skip
        return [*head, *body]
    if isinstance(b, Fig):
        lines = [f"**{b.spec.title}** ({b.spec.paper_ref})", ""]
        if b.missing:
            return [*lines, f"*{b.missing}*", ""]
        png, pdf = (p.relative_to(root).as_posix() for p in (b.png, b.pdf))
        return [*lines, f"![{b.spec.title}]({png})", "", f"{caption(b.spec)} ([PDF]({pdf}))", ""]
    if isinstance(b, Details):
        inner = [line for x in b.blocks for line in _md_block(x, root)]
        return [f"<details><summary>{b.summary}</summary>", "", *inner, "</details>", ""]
    raise TypeError(f"unknown block {type(b).__name__}")


# ---- HTML --------------------------------------------------------------------------------------
CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1280px;
margin:1em auto;padding:0 1em;color:#222;line-height:1.4}
h1{font-size:1.6em;margin-bottom:.2em} h2{border-bottom:1px solid #ccc;padding-bottom:.2em;
margin-top:1.6em} h3{margin-bottom:.3em}
p.lead{font-size:15px;max-width:70em}
table{border-collapse:collapse;font-size:12px;margin:.5em 0}
th,td{border:1px solid #ddd;padding:3px 6px;text-align:left;vertical-align:top}
td small{color:#555} th{background:#f3f3f3} td.num{text-align:right;white-space:nowrap}
tr.reproduced td.verdict{background:#dff0d8}
tr.differs td.verdict{background:#f8e0c8} tr.consistent td.verdict{background:#fdf3c8}
tr.missing td.verdict{background:#eee}
figure{margin:1em 0} figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:13px;color:#444} .na{color:#a00;font-style:italic}
.meta{color:#555;font-size:13px;margin:.2em 0}
blockquote{margin:.4em 1em;padding:.2em .8em;border-left:3px solid #ccc;color:#444;
font-style:italic} details{margin:.4em 0} summary{cursor:pointer;color:#345}
"""
_VERDICT_CLASS = {REPRODUCED: "reproduced", CONSISTENT: "consistent", DIFFERS: "differs"}


def _html_cell(v: Any) -> str:
    first, _, rest = _cell_text(v).partition("\n")
    out = html.escape(first)
    if rest:
        out += "<br><small>" + "<br>".join(html.escape(x) for x in rest.split("\n")) + "</small>"
    return out


def table_html(df: pd.DataFrame, verdict_col: str | None = None) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    rows = []
    for rec in df.to_dict("records"):
        cls = _VERDICT_CLASS.get(rec.get(verdict_col, ""), "missing") if verdict_col else ""
        tds = "".join(
            f'<td class="{"verdict" if c == verdict_col else ""}">{_html_cell(x)}</td>'
            for c, x in rec.items()
        )
        rows.append(f'<tr class="{cls}">{tds}</tr>')
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def html_page(title: str, header: list[Text], sections: list[Section], root: Path) -> str:
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        *(_html_block(t, root) for t in header),
    ]
    parts += [_html_section(s, root) for s in sections]
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _html_section(s: Section, root: Path) -> str:
    h = f"h{s.level}"
    body = "\n".join(_html_block(b, root) for b in s.blocks)
    return f'<section id="{s.id}"><{h}>{html.escape(s.title)}</{h}>\n{body}</section>'


def _html_block(b: Any, root: Path) -> str:
    if isinstance(b, Section):
        return _html_section(b, root)
    if isinstance(b, Text):
        cls = f' class="{b.cls}"' if b.cls else ""
        return f"<p{cls}>{html.escape(b.text)}</p>"
    if isinstance(b, Items):
        lis = "".join(
            f"<li>{f'<b>{html.escape(h)}.</b> ' if h else ''}{html.escape(t)}</li>"
            for h, t in b.items
        )
        return f"<ul>{lis}</ul>"
    if isinstance(b, Quote):
        return f"<blockquote>{html.escape(b.text)}</blockquote>"
    if isinstance(b, Table):
        return _table_block_html(b, root)
    if isinstance(b, Fig):
        return _figure_html(b, root)
    if isinstance(b, Details):
        inner = "\n".join(_html_block(x, root) for x in b.blocks)
        return f"<details><summary>{html.escape(b.summary)}</summary>{inner}</details>"
    raise TypeError(f"unknown block {type(b).__name__}")


def _table_block_html(b: Table, root: Path) -> str:
    csv = b.paths["csv"].relative_to(root).as_posix()
    link = f'<p class="meta"><a href="{html.escape(csv)}">CSV</a>'
    link += f" · {html.escape(b.note)}</p>" if b.note else "</p>"
    title = f"<h3>{html.escape(b.title)}</h3>" if b.title else ""
    body = table_html(b.df, b.verdict_col) + link
    if b.collapsed:
        return f"{title}<details><summary>{html.escape(b.collapsed)}</summary>{body}</details>"
    return title + body


def _figure_html(f: Fig, root: Path) -> str:
    spec = f.spec
    title = html.escape(spec.title)
    ref = html.escape(spec.paper_ref)
    if f.missing:
        return (
            f'<figure id="fig-{spec.name}"><figcaption><b>{title}</b> ({ref}): '
            f'<span class="na">{html.escape(f.missing)}</span></figcaption></figure>'
        )
    data = base64.b64encode(f.png.read_bytes()).decode("ascii")
    w, h = f.size_px
    pdf = f.pdf.relative_to(root).as_posix()
    return (
        f'<figure id="fig-{spec.name}"><img alt="{title}" width="{w}" height="{h}" '
        f'src="data:image/png;base64,{data}"><figcaption><b>{title}</b> ({ref}). '
        f'{html.escape(caption(spec))} (<a href="{pdf}">PDF</a>)</figcaption></figure>'
    )
