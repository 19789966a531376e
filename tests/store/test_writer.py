"""Run keys, atomic writes and what makes a run complete (the basis of resume)."""

import json
import os
import stat

import pandas as pd
import pytest

from carrynet.scenarios import scenario_config
from carrynet.store.files import atomic_write, atomic_write_json
from carrynet.store.layout import run_key
from carrynet.store.writer import StoreWriter

SMALL = {"seed": 0, "n_robots": 4, "channel": {"p_loss": 0.05, "phases": [{"start_s": 0.0}]}}


def test_run_key_is_stable():
    # sha256 of the canonical JSON {"carrynet_version":"0.1.0","comm_only":true,"config":{...},
    # "seed":0} (sorted keys, no spaces), first 16 hex digits: a stored store stays resumable
    assert run_key(SMALL, True, version="0.1.0") == "064f04314ec45679"
    reordered = {"channel": SMALL["channel"], "n_robots": 4, "seed": 0}
    assert run_key(reordered, True, version="0.1.0") == "064f04314ec45679"


def test_run_key_depends_on_config_seed_mode_and_version():
    a = scenario_config("S2", seed=0).to_dict()
    assert run_key(a, True) == run_key(scenario_config("S2", seed=0).to_dict(), True)
    assert len(run_key(a, True)) == 16
    assert run_key(a, True) != run_key(a, False)
    assert run_key(a, True) != run_key(scenario_config("S2", seed=1).to_dict(), True)
    assert run_key(a, True) != run_key(a, True, version="0.0.0")
    b = scenario_config("S2", seed=0, overrides={"channel.p_loss": 0.05}).to_dict()
    assert run_key(a, True) == run_key(b, True)  # the default value: the same run
    c = scenario_config("S2", seed=0, overrides={"channel.p_loss": 0.06}).to_dict()
    assert run_key(a, True) != run_key(c, True)


def test_atomic_write_leaves_no_temp_file(tmp_path):
    atomic_write_json(tmp_path / "x.json", {"a": float("nan"), "b": [1, 2]})
    assert json.loads((tmp_path / "x.json").read_text()) == {"a": None, "b": [1, 2]}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE((tmp_path / "x.json").stat().st_mode) == 0o666 & ~umask


def test_a_failed_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "x.txt"
    path.write_text("old")

    def half_then_fail(fh):
        fh.write(b"new but ")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(path, half_then_fail)
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.txt"]


def test_record_is_done_only_when_complete(tmp_path):
    store = StoreWriter(tmp_path)
    store.create()
    assert not store.is_done("abc")
    store.record_path("abc").write_text('{"run_id": "abc", "status": "ok"')  # torn
    assert not store.is_done("abc")
    df = pd.DataFrame({"time_s": [0.0, 0.01], "x": [1.0, 2.0]})
    store.write_run({"run_id": "abc", "status": "ok"}, df, df)
    assert store.is_done("abc")
    rec = json.loads(store.record_path("abc").read_text())
    assert rec["complete"] is True and rec["record_format"] == 3
    assert rec["files"] == ["trace", "packets"]  # what was written, in a fixed order
    # the stored trace is float32 except time_s
    trace = pd.read_parquet(store.trace_path("abc"))
    assert str(trace["x"].dtype) == "float32" and str(trace["time_s"].dtype) == "float64"
    store.trace_path("abc").unlink()  # an ok record without its trace is not done
    assert not store.is_done("abc")
    store.write_run({"run_id": "bad", "status": "failed", "error": "x"}, None, None)
    assert store.is_done("bad") and not store.is_done("bad", retry_failed=True)
    # a run stored without its trace is done, unless its trace is now wanted
    store.write_run({"run_id": "lean", "status": "ok"}, None, df, series=df)
    assert store.is_done("lean") and not store.is_done("lean", need_trace=True)
    store.series_path("lean").unlink()  # a listed file that is missing: not done
    assert not store.is_done("lean")
    # a record under another run id (a copied file) is not this run's
    store.record_path("other").write_text(store.record_path("bad").read_text())
    assert not store.is_done("other")


def test_clean_temp_removes_only_temporary_files(tmp_path):
    store = StoreWriter(tmp_path)
    store.create()
    (store.runs_dir / ".abc.json.123.tmp").write_text("partial")
    (store.traces_dir / ".abc.parquet.9.tmp").write_text("partial")
    (store.runs_dir / "keep.json").write_text("{}")
    assert store.clean_temp() == 2
    assert [p.name for p in store.runs_dir.iterdir()] == ["keep.json"]
