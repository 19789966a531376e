"""A lean store (``--traces first``: full traces for seed 0 only) gives the same report as one
that keeps every trace: the same figures, the same tables, and time-series figures drawn from
the binned series of the other seeds."""

from __future__ import annotations

import numpy as np
import pytest

import carrynet
from carrynet.report.build import build_report
from carrynet.report.figures.timeseries import _binned
from carrynet.store import StoreReader


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    out = {}
    for traces in ("all", "first"):
        res = carrynet.reproduce(
            tmp_path_factory.mktemp(traces), seeds=2, only=["main"], horizon_s=20, jobs=2,
            traces=traces,
        )  # fmt: skip
        assert res.n_failed == 0
        build_report(res.out_dir)
        out[traces] = res.out_dir
    return out


def test_lean_store_keeps_seed_zero_traces_only(stores):
    full, lean = (sorted(p.name for p in (stores[k] / "traces").iterdir()) for k in stores)
    assert len(full) == 16 and len(lean) == 8  # 8 main cells x 2 seeds; seed 0 only
    assert set(lean) < set(full)


def test_same_figures_and_tables(stores):
    full, lean = stores["all"] / "report", stores["first"] / "report"
    names = sorted(p.name for p in (full / "figures").iterdir())
    assert names == sorted(p.name for p in (lean / "figures").iterdir())
    assert {n.removesuffix(".png") for n in names if n.endswith(".png")} >= {
        "ts_time", "delay", "force_imb", "stability", "payload_path", "airtime",
    }  # fmt: skip
    for table in sorted((full / "tables").iterdir()):
        assert table.read_text() == (lean / "tables" / table.name).read_text(), table.name
    md = [(stores[k] / "report.md").read_text().splitlines() for k in stores]
    strip = [[line for line in m if "built in" not in line and "Store" not in line] for m in md]
    assert strip[0] == strip[1]


@pytest.mark.parametrize(("column", "how"), [("ts_s", "mean"), ("V", "mean"), ("J_imb_n2", "max")])
def test_binned_series_match_the_traces(stores, column, how):
    full, lean = StoreReader(stores["all"]), StoreReader(stores["first"])
    ids = full.select("main", scenario="S1", profile="nominal")["run_id"]
    t_a, a = _binned(full, ids, column, 0.5, how)
    t_b, b = _binned(lean, ids, column, 0.5, how)
    np.testing.assert_allclose(t_a, t_b)
    # the stored trace is float32 and the series is binned from the run's float64 trace, so
    # they agree to float32 precision (seed 0 is read from the trace in both stores)
    np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-12)
    np.testing.assert_array_equal(a[0], b[0])
