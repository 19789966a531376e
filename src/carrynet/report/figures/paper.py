"""The paper's printed values on carrynet's figures, as markers labelled "paper (one run)".

The values come from the claims (``claims.toml``, :func:`carrynet.report.claims.load_claims`),
not from a second copy: a value claim gives a point, a range claim a point at the middle of
its range with the range as an error bar.
"""

from __future__ import annotations

from decimal import Decimal

from carrynet.report.claims import Claim, load_claims

PAPER_LABEL = "paper (one run)"
PAPER_MARK = {
    "marker": "*", "ms": 10, "ls": "none", "color": "black", "mec": "white", "mew": 0.6,
    "zorder": 6, "capsize": 0, "elinewidth": 1.5,
}  # fmt: skip


def paper_points(
    *,
    experiment: str,
    metric: str,
    x: str,
    scale: float = 1.0,
    claims: list[Claim] | None = None,
    **cell: object,
) -> list[tuple[object, float, float]]:
    """``(x, y, half_range)`` of every value or range claim of ``metric`` in ``experiment``
    whose cell matches ``cell`` (e.g. ``scenario="S2"``); ``x`` names the claim field used as
    abscissa (``param_value``, ``n_robots``, ``scenario``); ``y`` in the metric's unit times
    ``scale`` (a claim printed in % with ``scale = 100`` gives ``y = paper / 100 * scale``)."""
    out = []
    for c in load_claims() if claims is None else claims:
        if c.experiment != experiment or c.metric != metric or c.kind not in ("value", "range"):
            continue
        if any(getattr(c, k) != v for k, v in cell.items()):
            continue
        if c.kind == "value":
            y, half = float(Decimal(c.paper)), 0.0
        else:
            lo, hi = float(Decimal(c.paper_lo)), float(Decimal(c.paper_hi))
            y, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        f = scale / c.scale
        out.append((getattr(c, x), y * f, half * f))
    return out


def mark_paper(
    ax, points: list[tuple[float, float, float]], label: str | None = PAPER_LABEL, **kw: object
) -> None:
    """Draw ``points`` (x, y, half range) as the paper's markers on ``ax`` (``kw`` overrides
    :data:`PAPER_MARK`, e.g. the colour of a second quantity on a twin axis)."""
    if not points:
        return
    xs, ys, hs = zip(*points, strict=True)
    ax.errorbar(xs, ys, yerr=[hs, hs] if any(hs) else None, label=label,
                **{**PAPER_MARK, **kw})  # fmt: skip
