"""One figure style for every carrynet figure (same scenario colours everywhere,
readable in greyscale, labelled axes with units).

Each scenario has a fixed colour (Okabe-Ito, colour-blind safe), a line style, a marker and a
hatch, so lines and bars stay distinguishable when printed in greyscale.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")  # headless; the report never opens a window

import matplotlib.pyplot as plt  # noqa: E402


@dataclass(frozen=True)
class ScenarioStyle:
    """How one scenario is drawn."""

    color: str
    linestyle: str | tuple
    marker: str
    hatch: str


SCENARIO_ORDER: tuple[str, ...] = ("S0", "S1", "S2", "Baseline", "S2-RR")
PAPER_SCENARIOS: tuple[str, ...] = ("S0", "S1", "S2", "Baseline")

SCENARIO_STYLES: dict[str, ScenarioStyle] = {
    "S0": ScenarioStyle("#000000", "-", "o", ""),
    "S1": ScenarioStyle("#E69F00", "--", "s", "//"),
    "S2": ScenarioStyle("#0072B2", "-.", "^", "\\\\"),
    "Baseline": ScenarioStyle("#CC79A7", (0, (1, 1.5)), "D", "xx"),
    "S2-RR": ScenarioStyle("#009E73", (0, (5, 1, 1, 1, 1, 1)), "v", ".."),
}
_FALLBACK = ScenarioStyle("#777777", ":", "x", "++")

#: Shading of the congestion phase (and other non-first phases) in time-series plots.
PHASE_SHADE = {"color": "0.85", "alpha": 0.6, "lw": 0, "zorder": 0}
PROFILE_HATCH = {"nominal": "", "harsh": "oo"}
PROFILE_ALPHA = {"nominal": 1.0, "harsh": 0.55}

#: Figure sizes in inches (single column of a two-column paper, and full width).
COLUMN_IN = (6.4, 3.4)
WIDE_IN = (12.8, 3.4)
DPI = 120

RC = {
    "figure.dpi": DPI,
    "savefig.dpi": DPI,
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "legend.frameon": False,
    "axes.grid": True,
    "grid.color": "0.9",
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.4,
    "pdf.fonttype": 42,  # embed TrueType: text stays editable in the PDF
    "svg.fonttype": "none",
}


def scenario_style(name: str) -> ScenarioStyle:
    """Style of ``name`` (an unknown scenario gets a neutral grey)."""
    return SCENARIO_STYLES.get(name, _FALLBACK)


def line_kw(name: str) -> dict:
    """Keyword arguments for ``Axes.plot`` of scenario ``name``."""
    s = scenario_style(name)
    return {"color": s.color, "linestyle": s.linestyle, "label": name}


def bar_kw(name: str) -> dict:
    """Keyword arguments for ``Axes.bar`` of scenario ``name`` (colour plus hatch)."""
    s = scenario_style(name)
    return {"color": s.color, "hatch": s.hatch, "edgecolor": "white", "linewidth": 0.0}


def order_scenarios(names) -> list[str]:
    """``names`` in the canonical order S0, S1, S2, Baseline, S2-RR, then the rest sorted."""
    names = list(dict.fromkeys(names))
    known = [s for s in SCENARIO_ORDER if s in names]
    return known + sorted(n for n in names if n not in SCENARIO_ORDER)


@contextmanager
def figure_style() -> Iterator[None]:
    """Apply :data:`RC` for the duration of a block (does not leak into the caller)."""
    with plt.rc_context(RC):
        plt.rcParams["hatch.linewidth"] = 0.8
        plt.rcParams["hatch.color"] = "white"
        yield
