"""The layout of a store of the paper's experiments (``carrynet reproduce``).

Order: what the study shows (a paragraph of findings with intervals, the claims not reproduced
by root cause, the main tables, the key figures), the paper's claims (each shared cause
explained once, the full table collapsed), the readings of the paper (the claims they move),
the studies beyond the paper, the other figures, the other tables (the parameters that differ
between scenarios; all of them collapsed).
"""

from __future__ import annotations

from typing import Any

import pandas as pd

from carrynet.report import figures, tables
from carrynet.report.claims import VERDICT_RULE, load_causes
from carrynet.report.headline import cause_counts, headline_paragraph, verdict_counts
from carrynet.report.layouts import ReportContext, register_layout
from carrynet.report.page import Details, Items, Quote, Section, Table, Text
from carrynet.report.readings import ReadingResult, readings_report
from carrynet.report.studies import studies_section

#: the figures of the headline, in this order (the rest follow the readings)
KEY_FIGURES = ("overall", "comm_cost_breakdown", "fairness", "scalability")
HEADLINE_TABLES = ("main_nominal", "main_harsh")
READINGS_INTRO = (
    "Where the paper's text admits another reading than the one carrynet implements "
    "(docs/model.md), the claims are evaluated again under it. Each reading follows from the "
    "paper's words quoted below; none is fitted to its numbers. Listed: the claims whose "
    "verdict moves."
)


def _table(name: str, ctx: ReportContext) -> tuple[str, pd.DataFrame]:
    for n, title, fn in tables.TABLES:
        if n == name:
            return title, (fn(ctx.store) if n != "claims" else _claims_full(ctx))
    raise KeyError(name)


def _claims_full(ctx: ReportContext) -> pd.DataFrame:
    return tables.claims_frame(ctx.store, table=ctx.claims)


def headline(ctx: ReportContext) -> Section:
    by_cause = cause_counts(ctx.claims).drop(columns="id")
    blocks: list[Any] = [
        Text(headline_paragraph(ctx.store, ctx.claims), "lead"),
        Table(
            "claims_by_cause",
            by_cause,
            title=f"The paper's claims not reproduced, by cause ({verdict_counts(ctx.claims)})",
            note='each cause is explained under "Claims of the paper"',
        ),  # fmt: skip
    ]
    for name in HEADLINE_TABLES:
        title, df = _table(name, ctx)
        blocks.append(Table(name, df, title=title))
    blocks += [ctx.figure(s) for n in KEY_FIGURES for s in figures.FIGURES if s.name == n]
    return Section("headline", "What the study shows", blocks)


def claims_section(ctx: ReportContext) -> Section:
    causes = load_causes()
    used = set(ctx.claims["cause"])
    items = [(c.title, c.text.removeprefix("known: ")) for cid, c in causes.items() if cid in used]
    full = _claims_full(ctx)
    short = tables.claims_frame(ctx.store, full=False, table=ctx.claims)
    blocks: list[Any] = [
        Text(f"Verdict rule. {VERDICT_RULE}"),
        Text(f"{verdict_counts(ctx.claims)}. The known causes shared by several claims:"),
        Items(items),
        Table(
            "claims",
            short,
            csv=full,
            verdict_col="verdict",
            collapsed=f"All {len(short)} claims, one row each (a shared cause by its title)",
            note="the CSV has every reason in full",
        ),  # fmt: skip
    ]
    return Section("claims", "Claims of the paper", blocks)


def plain_title(summary: str) -> str:
    """A reading's title: its summary up to "instead of", capitalised."""
    head = summary.split(" instead of ")[0].split(" (")[0].strip()
    return head[:1].upper() + head[1:]


def readings_section(results: list[ReadingResult]) -> Section | None:
    if not results:
        return None
    subs: list[Any] = [Text(READINGS_INTRO)]
    for r in results:
        rd = r.reading
        blocks: list[Any] = [Text(f"Reading {rd.name}: {rd.summary}.", "meta"),
                             Quote(f"{rd.sentence} ({rd.where})")]  # fmt: skip
        if r.status:
            blocks.append(Text(r.status, "na"))
        else:
            blocks.append(Text(r.counts + "."))
            if r.moved.empty:
                blocks.append(Text("No claim changes verdict."))
            else:
                blocks.append(Table(f"reading_{rd.name}_moved", r.moved,
                                    title=f"Claims that change verdict ({len(r.moved)})",
                                    verdict_col="reading verdict"))  # fmt: skip
            blocks.append(Details(f"All {len(r.affected)} affected claims",
                                  [Table(f"reading_{rd.name}", r.affected,
                                         verdict_col="reading verdict")]))  # fmt: skip
        subs.append(Section(f"reading-{rd.name}", plain_title(rd.summary), blocks, level=3))
    return Section("readings", "Readings of the paper", subs)


def tables_section(ctx: ReportContext) -> Section:
    blocks: list[Any] = []
    for name, title, fn in tables.TABLES:
        if name in ("claims", *HEADLINE_TABLES):
            continue
        df = fn(ctx.store)
        if name == "parameters" and "differs" in df:
            differ = df[df["differs"] == "yes"].drop(columns="differs")
            blocks += [
                Table("parameters_differing", differ,
                      title=f"Parameters that differ between scenarios ({len(differ)} of "
                      f"{len(df)}; stored configuration, main nominal, first run)"),
                Details(f"All {len(df)} parameters (— : the scenario's part has no such field)",
                        [Table(name, df, title=title)]),
            ]  # fmt: skip
            continue
        blocks.append(Table(name, df, title=title))
    return Section("tables", "Tables", blocks)


@register_layout("reproduce")
def paper_sections(ctx: ReportContext) -> list[Section]:
    """The sections of a ``carrynet reproduce`` store (see the module docstring)."""
    out = [headline(ctx), claims_section(ctx)]
    readings = readings_section(readings_report(ctx.store))
    studies = studies_section(ctx)
    out += [s for s in (readings, studies) if s is not None]
    rest = [ctx.figure(s) for s in figures.FIGURES if s.name not in KEY_FIGURES]
    out += [Section("figures", "Figures", rest), tables_section(ctx)]
    return out
