"""``carrynet verify DIR``: what it checks, what it says, exit 0 clean / 1 problems / 2 no store,
nothing changed unless ``--quarantine``."""

from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest

from carrynet.cli import main
from carrynet.experiments.study import reproduce
from carrynet.store.integrity import sha256_file
from carrynet.store.verify import verify_store

QUICK = {"seeds": 1, "only": ["sens_kp"], "horizon_s": 20, "comm_only": True, "jobs": 1}


@pytest.fixture(scope="module")
def clean_store(tmp_path_factory):
    out = tmp_path_factory.mktemp("clean")
    reproduce(out, **QUICK)  # sens_kp: 4 cells x 1 seed, seed 0 keeps its trace
    return out


@pytest.fixture
def store(clean_store, tmp_path):
    out = tmp_path / "s"
    shutil.copytree(clean_store, out)
    return out


def _state(out) -> dict[str, str]:
    return {p.relative_to(out).as_posix(): sha256_file(p) for p in out.rglob("*") if p.is_file()}


def test_a_clean_store(store, capsys):
    rep = verify_store(store)
    assert rep.clean and rep.n_runs_ok == 4 and rep.n_runs_bad == 0
    assert rep.n_files_ok == 4 * 3  # trace, series, packets for each (all seed 0)
    assert rep.tables_ok == ["runs.parquet", "summary.parquet"]
    assert main(["verify", str(store)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == (
        f"{store}: 4 runs verified (0 of them recorded as failed), 12 run files ok, 0 runs "
        "bad; tables ok: runs.parquet, summary.parquet; 0 problems"
    )
    # then one line per sub-store (the readings' readings/<name>/), each clean
    assert len(out) == 1 + len(rep.subs) and all(
        line.startswith(f"{store}/readings/") and line.endswith("; 0 problems") for line in out[1:]
    )


def test_every_damage_is_listed_with_its_path_and_nothing_changes(store, capsys):
    runs = pd.read_parquet(store / "runs.parquet")
    a, b, c = sorted(runs["run_id"])[:3]
    trace = store / "traces" / f"{a}.parquet"
    trace.write_bytes(trace.read_bytes()[:100])
    packets = store / "packets" / f"{b}.parquet"
    packets.write_bytes(packets.read_bytes()[:-1])
    rec = json.loads((store / "runs" / f"{c}.json").read_text())
    rec["summary"]["loss_rate"] = 0.999  # valid JSON, a plausible value
    (store / "runs" / f"{c}.json").write_text(json.dumps(rec, indent=1))
    summary = store / "summary.parquet"
    data = bytearray(summary.read_bytes())
    data[10] ^= 0xFF  # inside the first data page: the footer still reads
    summary.write_bytes(bytes(data))
    before = _state(store)
    assert main(["verify", str(store)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith("1 runs verified (0 of them recorded as failed), 3 run files ok, "
                             "3 runs bad; tables ok: none; 5 problems")  # fmt: skip
    bad = sorted(line for line in lines if line.startswith("bad: "))
    assert bad == sorted([
        f"bad: traces/{a}.parquet: trace file has 100 bytes, the record says "
        f"{rec_bytes(store, a, 'trace')} (truncated or corrupt)",
        f"bad: packets/{b}.parquet: packets file has {packets.stat().st_size} bytes, the "
        f"record says {packets.stat().st_size + 1} (truncated or corrupt)",
        f"bad: runs/{c}.json: record does not match its checksum (edited or corrupt)",
        "bad: summary.parquet: does not match the checksum in the manifest (edited or corrupt)",
        f"bad: runs.parquet: 3 ok rows without a verified record (first {a}: see "
        f"runs/{a}.json)",
    ])  # fmt: skip
    assert _state(store) == before  # verify never changes the store by itself


def rec_bytes(store, run_id: str, kind: str) -> int:
    return json.loads((store / "runs" / f"{run_id}.json").read_text())["bytes"][kind]


def test_quarantine_then_reproduce_gives_back_the_clean_store(store, clean_store, capsys):
    rid = sorted(pd.read_parquet(store / "runs.parquet")["run_id"])[0]
    trace = store / "traces" / f"{rid}.parquet"
    trace.write_bytes(trace.read_bytes()[:100])
    assert main(["verify", str(store), "--quarantine"]) == 1
    out = capsys.readouterr().out
    assert "the next reproduce redoes them" in out
    assert not trace.exists() and not (store / "runs" / f"{rid}.json").exists()
    q = next((store / "quarantine").iterdir())
    assert (q / "traces" / f"{rid}.parquet").stat().st_size == 100  # kept, as it was
    reproduce(store, **QUICK)
    assert main(["verify", str(store)]) == 0
    assert "1 files set aside earlier" not in capsys.readouterr().out  # 4 were
    for kind in ("traces", "series", "packets"):
        for p in (clean_store / kind).iterdir():
            assert sha256_file(store / kind / p.name) == sha256_file(p), p.name


def test_not_a_store_is_a_usage_error(tmp_path, capsys):
    assert main(["verify", str(tmp_path)]) == 2
    assert "is not a carrynet result store" in capsys.readouterr().err
