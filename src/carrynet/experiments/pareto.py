"""Pareto fronts and the held-out test of dominance, on plain arrays and per-seed values.

- :func:`non_dominated`: the designs no other design dominates (on the means).
- :func:`dominates_95`: whether a design dominates a reference with 95 % confidence on
  held-out seeds, paired per seed: on every objective the 95 % t interval of the per-seed
  difference (design - reference, sign-adjusted so that lower is better) lies below zero, or
  the difference is zero on every seed (a tie, e.g. Jain of the same rotation), and on at
  least one objective it lies below zero. This is an intersection-union test (Berger 1982):
  requiring each objective's level-0.05 test to reject gives a level-0.05 test of the
  intersection, with no multiplicity correction.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from carrynet.store.stats import paired_diff


def non_dominated(values: np.ndarray, signs: Sequence[float]) -> np.ndarray:
    """Mask ``(n,)`` of the rows of ``values`` ``(n, m)`` that no other row dominates, with
    objective ``j`` minimised when ``signs[j] = +1`` and maximised when ``-1``. A row with a
    non-finite value is never on the front; equal rows are both on it."""
    v = np.asarray(values, dtype=float) * np.asarray(signs, dtype=float)[None, :]
    ok = np.all(np.isfinite(v), axis=1)
    mask = ok.copy()
    for i in np.flatnonzero(ok):
        others = v[ok]
        dom = np.all(others <= v[i], axis=1) & np.any(others < v[i], axis=1)
        if dom.any():
            mask[i] = False
    return mask


def paired_verdict(
    design: dict[int, float], reference: dict[int, float], sign: float
) -> dict[str, Any]:
    """One objective's held-out comparison: the paired difference ``design - reference`` per
    seed (its mean and 95 % interval, in the metric's unit) and whether it is better
    (interval entirely on the good side of 0), a tie (0 on every seed) or neither."""
    d = paired_diff(design, reference)
    good_lo, good_hi = sign * d.lo, sign * d.hi  # lower is better after the sign
    better = d.n >= 2 and math.isfinite(d.lo) and max(good_lo, good_hi) < 0
    tie = d.n >= 1 and d.std == 0.0 and d.mean == 0.0
    return {
        "n": d.n,
        "diff_mean": d.mean,
        "diff_ci95_lo": d.lo,
        "diff_ci95_hi": d.hi,
        "better_95": bool(better),
        "tie": bool(tie),
    }


def dominates_95(verdicts: Sequence[dict[str, Any]]) -> bool:
    """From :func:`paired_verdict` of each objective: every objective better or tied, at
    least one better."""
    return all(v["better_95"] or v["tie"] for v in verdicts) and any(
        v["better_95"] for v in verdicts
    )
