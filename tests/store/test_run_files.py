"""A run's files as the fast writer makes them (arrow columns straight from the frame's
arrays, no statistics) read back as pandas' own ``to_parquet`` does: the same frame,
exactly."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest

from carrynet.store.files import json_clean, parquet_bytes


def _frame() -> pd.DataFrame:
    rng = np.random.default_rng(7)
    return pd.DataFrame(
        {
            "time_s": np.arange(50) * 0.01,
            "x32": rng.normal(size=50).astype("float32"),
            "gap": np.where(rng.random(50) < 0.2, np.nan, rng.random(50)),
            "sender": rng.integers(0, 4, 50),
            "ok": rng.random(50) < 0.5,
            "status": pd.Categorical(
                rng.choice(["delivered", "late"], 50), categories=["delivered", "erased", "late"]
            ),
        }
    )


def _read(data: bytes) -> pd.DataFrame:
    return pd.read_parquet(io.BytesIO(data))


def test_the_fast_run_file_reads_back_as_pandas_own():
    df = _frame()
    reference = io.BytesIO()
    df.to_parquet(reference, index=False, compression="zstd")  # the plain path
    got = _read(parquet_bytes(df, floats_split=True))
    pd.testing.assert_frame_equal(got, _read(reference.getvalue()), check_exact=True)
    pd.testing.assert_frame_equal(got, df, check_exact=True, check_categorical=True)


def test_a_frame_with_another_kind_of_column_takes_pandas_path():
    df = _frame().assign(name=["a"] * 50)
    pd.testing.assert_frame_equal(_read(parquet_bytes(df, floats_split=True)), df,
                                  check_exact=True)  # fmt: skip


@pytest.mark.parametrize(
    "value",
    [
        {"a": (1, 2.5), "b": [float("nan"), np.float64(2.0)], 3: np.int64(4)},
        [np.array([1.0, np.inf]), True, None, "s", {"k": np.bool_(True)}],
    ],
)
def test_json_clean_fast_kinds_give_what_the_general_path_gives(value):
    # by hand: tuples and arrays -> lists, numpy -> Python, nan and inf -> None, keys -> str
    want = {
        0: {"a": [1, 2.5], "b": [None, 2.0], "3": 4},
        1: [[1.0, None], True, None, "s", {"k": True}],
    }
    got = json_clean(value)
    assert got == want[0 if isinstance(value, dict) else 1]
    assert type(got) is type(want[0 if isinstance(value, dict) else 1])
