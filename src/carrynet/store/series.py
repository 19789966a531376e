"""The per-run series that the figures need, at a fraction of the trace's size: the trace's
time series binned to ``SERIES_BIN_S``, the mean and the maximum of each bin.

A lean store (``--traces first``, the default) keeps the full 10 ms trace only for seed 0 of
each configuration and this series for every run; the report's time-series figures bin the
series further (their bins are multiples of ``SERIES_BIN_S``), which gives exactly the same
means as binning the trace.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

#: Width of a series bin (s); the report's time-series bins are multiples of it.
SERIES_BIN_S = 0.1
#: Trace columns kept in the series (those present).
SERIES_COLUMNS = ("ts_s", "dhat_s", "J_imb_n2", "V")


def series_of(trace: pd.DataFrame, bin_s: float = SERIES_BIN_S) -> pd.DataFrame:
    """Bin ``trace`` (rows every ``dt``, column ``time_s``): ``time_s`` the start of each bin,
    then ``<col>`` (mean over the bin, nan ignored) and ``<col>_max`` for each of
    :data:`SERIES_COLUMNS`; ``(n_bins, 1 + 2 k)``. A last, partial bin is dropped."""
    t = trace["time_s"].to_numpy()
    dt = float(t[1] - t[0]) if t.size > 1 else bin_s
    k = max(1, int(round(bin_s / dt)))
    n = (t.size // k) * k
    out = {"time_s": t[:n:k]}
    for col in SERIES_COLUMNS:
        if col not in trace:
            continue
        blk = trace[col].to_numpy(dtype=np.float64)[:n].reshape(-1, k)
        finite = np.isfinite(blk)
        count = finite.sum(axis=1)
        total = np.where(finite, blk, 0.0).sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            out[col] = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        out[f"{col}_max"] = np.where(count > 0, np.where(finite, blk, -np.inf).max(axis=1), np.nan)
    return pd.DataFrame(out)
