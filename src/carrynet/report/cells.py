"""The layouts of a sweep and of a named study (and of any kind without its own layout): the
store's own cells, each metric's mean ± 95 % CI over seeds with the paired difference against
the experiment's reference cell (a sweep's: the first value of every axis), and the figures
of the kind (one per swept parameter; the study's figures and finding)."""

from __future__ import annotations

from typing import Any

import pandas as pd

from carrynet.report import numbers
from carrynet.report.figures.grid import GRID_METRICS, cell_values, grid_specs
from carrynet.report.findings import findings
from carrynet.report.layouts import ReportContext, register_layout
from carrynet.report.page import Items, Section, Table, Text
from carrynet.report.studies import studies_section

#: the metrics of a cells table, those the store has
CELL_METRICS = ("J_combined", "loss_rate", "C_comm", "packets_attempted", "mean_ts_s", "jain",
                "J_imb_mean", "V_ss_mean")  # fmt: skip
_MCI = ("mean", "ci95_lo", "ci95_hi")


def _metrics(s: pd.DataFrame, wanted=CELL_METRICS) -> list[str]:
    have = set(s.loc[s["n"] > 0, "metric"])
    return [m for m in wanted if m in have]


def cells_table(ctx: ReportContext, experiment: str, keys: list[str] | None = None) -> pd.DataFrame:
    """One row per cell of ``experiment`` (its swept values when ``keys`` are given), one
    column per metric: mean ± 95 % CI, under it Δ, the paired difference against the
    reference cell on the same seeds ± its 95 % CI."""
    s = ctx.store.summary
    s = s[s["experiment"] == experiment]
    metrics = _metrics(s)
    vals = cell_values(ctx.store, experiment, keys).set_index("cell") if keys else None
    rows = []
    for cell in dict.fromkeys(s["cell"]):
        c = s[s["cell"] == cell]
        first = c.iloc[0]
        row: dict[str, Any] = {}
        if vals is not None and cell in vals.index:
            row.update({k: vals.loc[cell, k] for k in keys if k in vals})
        else:
            row.update(cell=cell, scenario=first["scenario"], profile=first["profile"],
                       N=int(first["n_robots"]))  # fmt: skip
        row["seeds"] = int(c["n"].max())
        for m in metrics:
            r = c[c["metric"] == m]
            if r.empty:
                row[numbers.info(m).heading] = "-"
                continue
            r = r.iloc[0]
            lines = [numbers.fmt_ci(*numbers.scaled(m, *(float(r[k]) for k in _MCI)))]
            if r["cell"] != r["ref_cell"] and int(r["diff_n"]) > 0:
                lines.append(f"Δ {numbers.diff_text(m, r)}")
            row[numbers.info(m).heading] = "\n".join(lines)
        rows.append(row)
    return pd.DataFrame(rows)


def _ref(s: pd.DataFrame) -> str:
    refs = [r for r in dict.fromkeys(s["ref_cell"]) if isinstance(r, str) and r]
    return refs[0] if refs else ""


def sweep_paragraph(ctx: ReportContext, experiment: str) -> str:
    """The sweep in words: its grid, its seeds, and per metric the cell that moves it most
    against the reference cell, with the paired 95 % interval."""
    m = ctx.store.manifest
    grid = m.get("grid") or {}
    s = ctx.store.summary
    s = s[s["experiment"] == experiment]
    axes = " × ".join(f"{k} ∈ {{{', '.join(str(v) for v in vs)}}}" for k, vs in grid.items())
    text = (
        f"Sweep of {m.get('scenario', '?')} ({m.get('profile', 'nominal')} channel, "
        f"N = {m.get('n_robots', 4)}) over {axes}: {s['cell'].nunique()} cells, "
        f"{len(m.get('seeds') or [])} seeds each. Δ is the paired difference against the "
        f"first cell ({_ref(s)}) on the same seeds, ± its 95 % interval."
    )
    parts = []
    for metric in _metrics(s, GRID_METRICS[:4]):
        r = s[(s["metric"] == metric) & (s["diff_n"] > 0) & (s["cell"] != s["ref_cell"])]
        if r.empty:
            continue
        best = r.loc[r["diff_mean"].abs().idxmax()]
        inf = numbers.info(metric)
        d = numbers.diff_text(metric, best)
        unit = "" if inf.diff_unit else inf.unit
        label = inf.label[:1].upper() + inf.label[1:]
        parts.append(f"{label} moves most at {best['cell']}: Δ {d}{' ' + unit if unit else ''}")
    if parts:
        text += " " + "; ".join(parts) + "."
    return text


@register_layout("sweep")
def sweep_sections(ctx: ReportContext) -> list[Section]:
    """Headline: the sweep in words and its cells; then one figure per swept parameter."""
    grid = ctx.store.manifest.get("grid") or {}
    keys = list(grid)
    experiments = list(dict.fromkeys(ctx.store.summary["experiment"]))
    blocks: list[Any] = []
    figs: list[Any] = []
    for exp in experiments:
        blocks += [Text(sweep_paragraph(ctx, exp), "lead"),
                   Table(f"cells_{exp}", cells_table(ctx, exp, keys or None),
                         title="The sweep's cells: mean ± 95 % CI over seeds; Δ against the "
                         "first cell")]  # fmt: skip
        figs += [ctx.figure(spec) for spec in grid_specs(ctx.store, exp, keys)]
    return [Section("headline", "What the study shows", blocks),
            Section("figures", "One figure per swept parameter", figs)]  # fmt: skip


@register_layout("study")
def study_sections(ctx: ReportContext) -> list[Section]:
    """Headline: the study's finding and the cells of each experiment with their paired
    differences against the reference cell; then the study's figures."""
    found = findings(ctx.store)
    blocks: list[Any] = [Items(found)] if found else []
    for exp in dict.fromkeys(ctx.store.summary["experiment"]):
        s = ctx.store.summary
        ref = _ref(s[s["experiment"] == exp])
        blocks.append(Table(f"cells_{exp}", cells_table(ctx, exp),
                            title=f"{exp}: mean ± 95 % CI over seeds; Δ: paired difference "
                            f"against {ref or 'the reference cell'}"))  # fmt: skip
    out = [Section("headline", "What the study shows", blocks)]
    studies = studies_section(ctx)
    if studies is not None:
        studies.blocks = [b for b in studies.blocks if not isinstance(b, Items)]  # said above
        if studies.blocks:
            out.append(studies)
    return out
