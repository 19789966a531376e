"""The read-only view: what it refuses, what it returns, configuration look-ups."""

import pandas as pd
import pytest

from carrynet.errors import ConfigError
from carrynet.store.reader import StoreReader, config_get
from carrynet.store.writer import StoreWriter


def _runs(comm_only):
    return pd.DataFrame(
        {
            "experiment": ["e", "e"],
            "cell": ["a", "a"],
            "param": [None, "k"],
            "seed": [0, 1],
            "run_id": ["r0", "r1"],
            "status": ["ok", "failed"],
            "comm_only": comm_only,
        }
    )


def test_not_a_store(tmp_path):
    with pytest.raises(ConfigError, match="not a carrynet result store"):
        StoreReader(tmp_path)


def test_missing_summary_is_a_one_line_config_error(tmp_path):
    _runs([True, True]).to_parquet(tmp_path / "runs.parquet")
    store = StoreReader(tmp_path)
    with pytest.raises(ConfigError, match="no summary.parquet") as exc:
        store.summary  # noqa: B018
    assert "\n" not in str(exc.value)


def test_runs_are_the_ok_rows_and_plant_comes_from_comm_only(tmp_path):
    _runs([True, False]).to_parquet(tmp_path / "runs.parquet")
    store = StoreReader(tmp_path)
    assert list(store.runs["run_id"]) == ["r0"] and store.runs["param"].tolist() == [""]
    assert not store.has_plant  # the only plant run failed
    _runs([False, True]).to_parquet(tmp_path / "runs.parquet")
    assert StoreReader(tmp_path).has_plant
    assert StoreReader(tmp_path).manifest == {}


def test_per_run_files(tmp_path):
    w = StoreWriter(tmp_path)
    w.create()
    trace = pd.DataFrame({"time_s": [0.0, 0.5], "a": [1.0, 2.0], "b": [3.0, 4.0]})
    w.write_run({"run_id": "r0", "status": "ok", "config": {"seed": 0}}, trace, trace)
    _runs([True, True]).to_parquet(tmp_path / "runs.parquet")
    store = StoreReader(tmp_path)
    assert list(store.trace("r0", ["a", "nope"]).columns) == ["a"]
    assert store.trace("r0", ["time_s", "b"])["b"].tolist() == [3.0, 4.0]
    assert store.trace("r9", ["a"]) is None and store.packets("r9") is None
    assert store.config("r0") == {"seed": 0} and store.record("r9") is None
    assert store.any_config("e") == {"seed": 0}


def test_config_get_finds_a_field_whatever_its_section():
    old = {"mac": "tdma", "tdma": {"slot_s": 0.004}, "sampling": {"policy": "fixed", "kp": 1}}
    new = {
        "mac": {"name": "tdma", "params": {}},
        "frame": {"slot_s": 0.004},
        "sampling": {"policy": "fixed", "params": {"kp": 1}},
        "leadership": {"policy": "static"},
    }
    for cfg in (old, new):
        assert config_get(cfg, "slot_s") == 0.004
        assert config_get(cfg, "kp") == 1
        assert config_get(cfg, "policy", "sampling") == "fixed"
    assert config_get(old, "mac") == "tdma" and config_get(new, "name", "mac") == "tdma"
    assert config_get(new, "policy", "leadership") == "static"
    assert config_get(new, "nope") is None
    assert config_get({"c": {"phases": [{"start_s": 0}]}}, "phases") == [{"start_s": 0}]
