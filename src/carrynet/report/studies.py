"""The section of the studies beyond the paper: each study's finding in a sentence or two with
its 95 % interval (:mod:`carrynet.report.findings`) and its figures
(:data:`carrynet.report.figures.STUDY_FIGURES`), for the studies the store holds.

More blocks (for example a validation against another simulator) join through
:data:`STUDY_BLOCKS`: functions ``ReportContext -> list of blocks`` (empty when the store has
nothing for them), appended in order after the findings and figures.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from carrynet.report import figures
from carrynet.report.findings import findings
from carrynet.report.layouts import ReportContext
from carrynet.report.ns3_receivers import independence_blocks
from carrynet.report.page import Items, Section

STUDIES_ID = "studies"
STUDIES_TITLE = "Studies beyond the paper"
#: further blocks of the section (see the module docstring)
STUDY_BLOCKS: list[Callable[[ReportContext], list[Any]]] = [
    lambda ctx: independence_blocks(ctx.store),  # the ns-3 study's receivers table
]


def studies_section(ctx: ReportContext) -> Section | None:
    """The section, or None when the store holds no study beyond the paper."""
    found = findings(ctx.store)
    blocks: list[Any] = [Items(found)] if found else []
    for spec in figures.STUDY_FIGURES:
        f = ctx.figure(spec)
        if not f.missing:  # only the studies the store holds
            blocks.append(f)
    for fn in STUDY_BLOCKS:
        blocks += fn(ctx)
    return Section(STUDIES_ID, STUDIES_TITLE, blocks) if blocks else None
