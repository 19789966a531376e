"""One page layout for every kind of store, chosen by the kind the manifest records.

Every report has the same frame (:func:`carrynet.report.build.build_report`): a title, the
store's line (its name, runs, versions) and then the sections of its kind, the headline
section (``id="headline"``, "What the study shows") first. A kind is the part before ``:`` of
the manifest's ``study`` (``reproduce``, ``sweep``, ``study:burst`` -> ``study``,
``reading:x`` -> ``reading``); a store without one (older or synthetic) is ``reproduce``.

A kind registers its layout from its own module (as ``optimize`` does in
:mod:`carrynet.report.optimize`)::

    from carrynet.report.layouts import ReportContext, register_layout

    @register_layout("optimize")
    def optimize_sections(ctx: ReportContext) -> list[Section]: ...

and adds the module's name to :data:`LAYOUT_MODULES`. A kind without a layout gets the
generic one of ``study`` (the cells, the paired differences, the findings it has).
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import pandas as pd

from carrynet.report import figures
from carrynet.report.claims import claims_table
from carrynet.report.page import Fig, Section
from carrynet.store.reader import StoreReader


@dataclass
class ReportContext:
    """What a layout reads: the store, where the figures go, and the claims once."""

    store: StoreReader
    say: Callable[[str], None] = field(default=lambda _m: None)
    t0: float = field(default_factory=time.perf_counter)
    _figs: dict[str, Fig] = field(default_factory=dict)

    @property
    def root(self) -> Path:
        return self.store.root

    @property
    def fig_dir(self) -> Path:
        return self.root / "report" / "figures"

    @property
    def kind(self) -> str:
        return store_kind(self.store.manifest)

    @cached_property
    def claims(self) -> pd.DataFrame:
        """The claims evaluated on the store (:func:`carrynet.report.claims.claims_table`)."""
        return claims_table(self.store)

    def figure(self, spec: figures.FigureSpec) -> Fig:
        """Render and save ``spec`` once; a :class:`Fig` with ``missing`` set when the store
        lacks its data."""
        if spec.name in self._figs:
            return self._figs[spec.name]
        t = time.perf_counter()
        try:
            fig = figures.render(spec, self.store)
            png, pdf = figures.save(fig, self.fig_dir, spec.name)
            size = tuple(int(round(v)) for v in fig.get_size_inches() * fig.dpi)
            out = Fig(spec, png, pdf, size)
        except figures.NotAvailable as exc:
            out = Fig(spec, missing=str(exc))
        self._figs[spec.name] = out
        self.say(f"figure {spec.name}: {out.missing or 'ok'} ({time.perf_counter() - t:.2f} s)")
        return out


Layout = Callable[[ReportContext], list[Section]]
_LAYOUTS: dict[str, Layout] = {}
#: Modules that register layouts (imported on first use).
LAYOUT_MODULES: tuple[str, ...] = (
    "carrynet.report.paper_layout",
    "carrynet.report.cells",
    "carrynet.report.optimize",
)
#: The kind whose layout serves a kind that has none.
FALLBACK_KIND = "study"


def register_layout(kind: str) -> Callable[[Layout], Layout]:
    """Decorator: ``fn`` lays out the stores of ``kind``."""

    def deco(fn: Layout) -> Layout:
        _LAYOUTS[kind] = fn
        return fn

    return deco


def store_kind(manifest: dict[str, Any]) -> str:
    """``reproduce``, ``sweep``, ``study``, ``reading`` ... from the manifest's ``study``."""
    return str(manifest.get("study") or "reproduce").split(":", 1)[0]


def layout_for(kind: str) -> Layout:
    for mod in LAYOUT_MODULES:
        importlib.import_module(mod)
    return _LAYOUTS.get(kind) or _LAYOUTS[FALLBACK_KIND]


#: The title of the report of each kind.
TITLES = {
    "reproduce": "carrynet report: the paper's experiments",
    "sweep": "carrynet report: sweep",
    "study": "carrynet report: study",
    "optimize": "carrynet report: optimisation",
}


def title_for(ctx: ReportContext) -> str:
    study = str(ctx.store.manifest.get("study") or "")
    base = TITLES.get(ctx.kind, f"carrynet report: {ctx.kind}")
    name = study.split(":", 1)[1] if ":" in study else ""
    return f"{base} {name}".rstrip()
