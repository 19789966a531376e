"""Build the report of a result store: ``DIR/report/`` (figures as PNG + PDF, tables as Markdown +
CSV), ``DIR/report.html`` (self-contained, images embedded) and ``DIR/report.md``.

One frame for every kind of store (:mod:`carrynet.report.layouts`): the title, the store's line,
then the sections of the store's layout, "What the study shows" first. The layout of the
paper's experiments is :mod:`carrynet.report.paper_layout`; a sweep's and a named study's are in
:mod:`carrynet.report.cells`; an optimisation's in :mod:`carrynet.report.optimize`. Paths in
the report are relative to the store.

The report reads the store only (:class:`carrynet.store.reader.StoreReader`: the statistics
are those of ``summary.parquet``, as the study wrote them); it never simulates.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from carrynet._version import __version__
from carrynet.report import page
from carrynet.report.layouts import ReportContext, layout_for, title_for
from carrynet.report.paper_layout import HEADLINE_TABLES, KEY_FIGURES
from carrynet.store.files import atomic_write_text
from carrynet.store.reader import StoreReader


def build_report(out_dir: str | Path, *, progress: Callable[[str], None] | None = None) -> Path:
    """Write the report of the store in ``out_dir``; returns the path of ``report.html``.

    A directory that is not a store, or a store without ``summary.parquet``, raises
    :class:`carrynet.errors.ConfigError` before anything is written. ``progress`` gets one
    line per figure and table.
    """
    say = progress or (lambda _m: None)
    store = StoreReader(out_dir)
    store.summary  # noqa: B018 - fail now, in one line, when the store has no summary
    ctx = ReportContext(store, say)
    sections = layout_for(ctx.kind)(ctx)
    root = store.root
    page.write_tables(sections, root / "report" / "tables")
    for t in page.walk(sections, page.Table):
        say(f"table {t.name}: {len(t.df)} rows")
    header = header_lines(ctx)
    title = title_for(ctx)
    atomic_write_text(root / "report.md", page.markdown(title, header, sections, root))
    out = root / "report.html"
    atomic_write_text(out, page.html_page(title, header, sections, root))
    say(f"report: {out} ({time.perf_counter() - ctx.t0:.1f} s)")
    return out


def header_lines(ctx: ReportContext) -> list[page.Text]:
    """The store's line (its directory's name, never an absolute path) and the versions."""
    store = ctx.store
    line = (
        f"Store {store.root.name}/ · carrynet {__version__} · {len(store.runs)} runs · "
        f"{'with' if store.has_plant else 'without'} plant (MuJoCo) · built in "
        f"{time.perf_counter() - ctx.t0:.1f} s"
    )
    return [page.Text(line, "meta"), page.Text(versions_line(store.manifest), "meta")]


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


__all__ = ["HEADLINE_TABLES", "KEY_FIGURES", "build_report", "header_lines", "versions_line"]
