"""How the report writes a number: fixed notation where it reads well, engineering notation
(exponent a multiple of 3) otherwise, each metric in its display unit (loss in %, delays in
ms), a mean with its 95 % interval and a paired difference with its sign.

>>> fmt_num(3333.3), fmt_num(0.03521), fmt_num(1.02e-5), fmt_num(0.0)
('3333', '0.0352', '10.2e-6', '0')
>>> fmt_ci(0.0352, 0.0349, 0.0355)
'0.0352 ± 0.0003'
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class MetricInfo:
    """How one summary metric is shown: its label, display unit and the factor from the
    stored value (SI, fractions) to that unit (``loss_rate`` 0.12 -> 12 %)."""

    label: str
    unit: str = ""
    scale: float = 1.0
    #: the unit of a difference (a loss difference is in percentage points)
    diff_unit: str | None = None

    @property
    def heading(self) -> str:
        return f"{self.label} ({self.unit})" if self.unit else self.label


V_UNIT = "m², velocity term × 1 s²"
METRICS: dict[str, MetricInfo] = {
    "packets_attempted": MetricInfo("leader packets sent", "count"),
    "packets_delivered": MetricInfo("leader packets delivered", "count"),
    "loss_rate": MetricInfo("packet loss", "%", 100.0, "points"),
    "mean_delay_s": MetricInfo("mean delay", "ms", 1e3),
    "mean_dhat_s": MetricInfo("mean delay estimate D̂", "ms", 1e3),
    "mean_ts_s": MetricInfo("mean sampling period T_s", "ms", 1e3),
    "J_D": MetricInfo("delay cost J_D"),
    "J_rate": MetricInfo("rate cost J_rate"),
    "C_loss": MetricInfo("loss cost C_loss"),
    "C_delay": MetricInfo("delay cost C_delay"),
    "C_comm": MetricInfo("communication cost C_comm"),
    "J_combined": MetricInfo("combined objective J_combined"),
    "jain": MetricInfo("Jain index of airtime"),
    "gini": MetricInfo("Gini coefficient of airtime"),
    "cov": MetricInfo("CoV of airtime"),
    "leader_stints": MetricInfo("leadership stints", "count"),
    "J_imb_mean": MetricInfo("mean force imbalance J_imb", "N²"),
    "J_imb_peak_mean": MetricInfo("mean J_imb peak", "N²"),
    "V_ss_mean": MetricInfo("steady formation error V_ss,mean", V_UNIT),
    "V_ss_max": MetricInfo("steady formation error V_ss,max", V_UNIT),
    "switch_lag_s": MetricInfo("lag until all robots switch", "ms", 1e3),
}


def info(metric: str) -> MetricInfo:
    """The display of ``metric`` (an unknown metric is shown as stored)."""
    return METRICS.get(metric, MetricInfo(metric))


def fmt_num(x: float, digits: int = 3) -> str:
    """``x`` in ``digits`` significant figures: fixed notation for 1e-3 <= |x| < 1e5 (no
    exponent, integers without a decimal point), engineering notation otherwise."""
    if not math.isfinite(x):
        return "-"
    if x == 0:
        return "0"
    a = abs(x)
    if 1e-3 <= a < 1e5:
        decimals = max(0, digits - 1 - math.floor(math.log10(a)))
        s = f"{x:.{decimals}f}"
        return "0" if float(s) == 0 else s
    exp = 3 * math.floor(math.log10(a) / 3)
    mant = x / 10.0**exp
    if round(abs(mant), max(0, digits - 1 - math.floor(math.log10(abs(mant))))) >= 1000:
        exp, mant = exp + 3, mant / 1000
    decimals = max(0, digits - 1 - math.floor(math.log10(max(abs(mant), 1.0))))
    return f"{mant:.{decimals}f}e{exp}"


def _at(x: float, ref: float, digits: int) -> tuple[str, int | None]:
    """``x`` written to the precision of ``digits`` significant figures of ``ref`` (fixed
    notation, or the mantissa in ``ref``'s engineering exponent, returned second)."""
    if 1e-3 <= ref < 1e5:
        d = max(0, digits - 1 - math.floor(math.log10(ref)))
        s = f"{x:.{d}f}"
        return ("0" if float(s) == 0 else s), None
    exp = 3 * math.floor(math.log10(ref) / 3)
    d = max(0, digits - 1 - math.floor(math.log10(ref / 10.0**exp)))
    s = f"{x / 10.0**exp:.{d}f}"
    return ("0" if float(s) == 0 else s), exp


def fmt_ci(m: float, lo: float, hi: float, digits: int = 3, signed: bool = False) -> str:
    """``m ± h`` (symmetric interval) or ``m [lo, hi]``, both to the precision of the larger
    of |m| and the half-width; ``m`` alone when the interval is absent or zero; '-' when ``m``
    is absent. ``signed``: a leading '+' for a positive value (differences).

    >>> fmt_ci(-0.00028, -0.00224, 0.00168, signed=True)
    '-0.00028 ± 0.00196'
    >>> fmt_ci(10.2e-6, 10.0e-6, 10.4e-6)
    '10.2e-6 ± 0.2e-6'
    """
    if not math.isfinite(m):
        return "-"
    plus = "+" if signed and m > 0 else ""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi - lo <= 1e-12 * max(1.0, abs(m)):
        return plus + fmt_num(m, digits)
    half = 0.5 * (hi - lo)
    symmetric = abs((m - lo) - (hi - m)) <= 1e-6 * half
    if not symmetric:
        return f"{plus}{fmt_num(m, digits)} [{fmt_num(lo, digits)}, {fmt_num(hi, digits)}]"
    if abs(m) >= half:
        ref, hd = abs(m), digits
    else:  # a half-width larger than the mean: write both to its precision
        ref, hd = half, max(2, digits)
    s, exp = _at(m, ref, hd)
    h, _ = _at(half, ref, hd)
    if float(h) == 0:  # narrower than the last digit shown
        h = fmt_num(half, 1)
        return f"{plus if s != '0' else ''}{s}{'' if exp is None else f'e{exp}'} ± {h}"
    tail = "" if exp is None else f"e{exp}"
    return f"{plus if s != '0' else ''}{s}{tail} ± {h}{tail}"


def scaled(metric: str, m: float, lo: float, hi: float) -> tuple[float, float, float]:
    """``(m, lo, hi)`` in the display unit of ``metric``."""
    k = info(metric).scale
    return m * k, lo * k, hi * k


def diff_text(metric: str, row, key: str = "diff") -> str:
    """The paired difference of a summary ``row`` (``diff_mean``, ``diff_ci95_*``) in the
    display unit of ``metric``, signed, with its 95 % interval; a difference below 1e-9 of the
    cell's mean (rounding of equal values) is 0."""
    d = [float(row[f"{key}_{k}"]) for k in ("mean", "ci95_lo", "ci95_hi")]
    ref = abs(float(row["mean"])) if "mean" in row else 0.0
    if all(math.isfinite(v) and abs(v) <= 1e-9 * ref for v in d):
        d = [0.0, 0.0, 0.0]
    unit = info(metric).diff_unit
    text = fmt_ci(*scaled(metric, *d), signed=True)
    return f"{text} {unit}" if unit else text
