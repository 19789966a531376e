"""Run keys and atomic writes of the result store."""

import json

import pandas as pd

from carrynet.experiments.store import Store, atomic_write_json, run_key
from carrynet.scenarios import scenario_config


def test_run_key_depends_on_config_seed_and_mode():
    a = scenario_config("S2", seed=0).to_dict()
    assert run_key(a, True) == run_key(scenario_config("S2", seed=0).to_dict(), True)
    assert len(run_key(a, True)) == 16
    assert run_key(a, True) != run_key(a, False)
    assert run_key(a, True) != run_key(scenario_config("S2", seed=1).to_dict(), True)
    assert run_key(a, True) != run_key(a, True, version="0.0.0")
    b = scenario_config("S2", seed=0, overrides={"channel.p_loss": 0.05}).to_dict()
    assert run_key(a, True) == run_key(b, True)  # the default value: the same run
    # key order of the dict does not matter (canonical JSON)
    assert run_key(dict(reversed(list(a.items()))), True) == run_key(a, True)


def test_atomic_write_leaves_no_temp_file(tmp_path):
    atomic_write_json(tmp_path / "x.json", {"a": float("nan"), "b": [1, 2]})
    assert json.loads((tmp_path / "x.json").read_text()) == {"a": None, "b": [1, 2]}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]


def test_record_is_done_only_when_complete(tmp_path):
    store = Store(tmp_path)
    store.create()
    assert not store.is_done("abc")
    (store.runs_dir / "abc.json").write_text('{"run_id": "abc", "status": "ok"')  # torn
    assert not store.is_done("abc")
    df = pd.DataFrame({"t": [0.0]})
    store.write_run({"run_id": "abc", "status": "ok"}, df, df)
    assert store.is_done("abc")
    store.trace_path("abc").unlink()  # an ok record without its trace is not done
    assert not store.is_done("abc")
    store.write_run({"run_id": "bad", "status": "failed", "error": "x"}, None, None)
    assert store.is_done("bad") and not store.is_done("bad", retry_failed=True)
    (store.runs_dir / ".abc.json.123.tmp").write_text("partial")
    assert store.clean_temp() == 1
