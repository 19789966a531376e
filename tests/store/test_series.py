"""The binned series of a lean store gives the figures what the full trace gives them."""

import numpy as np
import pandas as pd
import pytest

import carrynet
from carrynet.store.series import SERIES_BIN_S, series_of


def test_series_by_hand():
    # 10 ms samples, 0.1 s bins: bin 0 holds samples 0..9, bin 1 samples 10..19
    t = np.arange(25) * 0.01
    v = np.arange(25, dtype=float)
    v[3] = np.nan
    se = series_of(pd.DataFrame({"time_s": t, "V": v, "other": v}))
    assert list(se.columns) == ["time_s", "V", "V_max"]  # only the series columns
    assert se["time_s"].tolist() == pytest.approx([0.0, 0.1])  # the partial bin is dropped
    # bin 0: (0+1+2+4+...+9)/9 = 42/9 (nan ignored); bin 1: (10+...+19)/10 = 14.5
    assert se["V"].tolist() == pytest.approx([42 / 9, 14.5])
    assert se["V_max"].tolist() == [9.0, 19.0]


@pytest.fixture(scope="module")
def run():
    return carrynet.run("S1", seed=1, overrides={"mission.n_segments": 2})


def test_rebinned_series_equals_the_binned_trace(run):
    tr = run.trace
    se = series_of(tr)
    assert len(se) == int(20.0 / SERIES_BIN_S)
    for col in ("ts_s", "J_imb_n2", "V"):
        k = 20  # 0.2 s bins: 20 trace samples, 2 series bins
        full = tr[col].to_numpy()[: (len(tr) // k) * k].reshape(-1, k)
        from_series = se[col].to_numpy().reshape(-1, 2).mean(axis=1)
        np.testing.assert_allclose(from_series, full.mean(axis=1), rtol=1e-12)
        np.testing.assert_array_equal(
            se[f"{col}_max"].to_numpy().reshape(-1, 2).max(axis=1), full.max(axis=1)
        )
