"""What a study writes stays what it wrote before the study options became one object
(:class:`carrynet.experiments.options.StudyOptions`) and the manifest moved to
:func:`carrynet.experiments.manifest.study_manifest`: the ``manifest.json`` of a tiny
``reproduce`` (with its reading's sub-store), ``sweep`` and ``study`` store, key by key and in
order, and their ``summary.parquet`` and ``runs.parquet``, value by value, against
``tests/fixtures/store_pins.json`` (recorded from the code before that change, commit 5f2ea42).

Only what depends on the clock, the machine or the command's path is left out: timestamps,
``wall_s`` (the manifest's and the metric), ``argv``, the output path, the platform and the
versions, and the tables' sha256 (``runs.parquet`` holds ``wall_s``).

Regenerate (only when a change of the store is intended): ``PYTHONPATH=src python
tests/experiments/test_store_pins.py``.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from carrynet.cli import main

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "store_pins.json"
QUICK = ["--comm-only", "--horizon-s", "10", "--seeds", "1", "--jobs", "1", "--no-report"]
#: the commands, by store name (``--out`` is added)
COMMANDS: dict[str, list[str]] = {
    "reproduce": ["reproduce", *QUICK, "--only", "sens_kp"],
    "sweep": ["sweep", "--scenario", "S0", "--grid", "channel.p_loss=0.02,0.2",
              "--set", "sampling.t_fixed_s=0.08", *QUICK[:-1]],
    "study": ["study", "handover_state", *QUICK],
    "optimize": ["optimize", "--scenario", "S0", "--param", "sampling.t_fixed_s=0.04:0.12",
                 "--objective", "loss_rate:min", "--objective", "mean_ts_s:max", "--trials", "3",
                 "--seeds", "2", "--verify-seeds", "2", "--sampler", "random",
                 "--sampler-seed", "1", "--comm-only", "--horizon-s", "10", "--jobs", "1",
                 "--no-report"],
}  # fmt: skip
#: the tables compared (those a store holds; the optimisation's after runs and summary)
TABLES = ("summary", "runs", "trials", "pareto", "references", "verify")
#: manifest keys whose value depends on the clock, the machine or the path
VOLATILE = {"started", "finished", "wall_s", "platform", "python", "carrynet_version",
            "mujoco_version", "argv", "out", "tables", "storage", "host", "pid", "loop_s",
            "trials_per_min", "version"}  # fmt: skip
#: table columns that depend on the clock or the machine
VOLATILE_COLUMNS = ["wall_s", "host", "pid", "datetime_start", "datetime_complete"]


def _clean(v: Any) -> Any:
    """``v`` with the volatile keys replaced by ``"*"`` (kept, so that the key order counts)."""
    if isinstance(v, dict):
        return {k: "*" if k in VOLATILE else _clean(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_clean(x) for x in v]
    return v


def _table(path: Path) -> dict[str, list[Any]]:
    """A table as ``{column: values}`` without the wall-clock metric; NaN as ``"nan"``."""
    df = pd.read_parquet(path)
    if "metric" in df.columns:
        df = df[df["metric"] != "wall_s"]
    df = df.drop(columns=[c for c in VOLATILE_COLUMNS if c in df.columns])
    out: dict[str, list[Any]] = {"dtypes": [f"{c}:{t}" for c, t in df.dtypes.items()]}
    for c in df.columns:
        out[c] = [
            "nan" if isinstance(x, float) and math.isnan(x) else x
            for x in df[c].astype(object).where(df[c].notna(), None).tolist()
        ]
    return out


def fingerprint(root: Path) -> dict[str, Any]:
    """The store at ``root`` and its readings' sub-stores, as the comparison sees them."""
    out = {}
    for m in sorted(root.rglob("manifest.json")):
        store = m.parent
        name = store.relative_to(root).as_posix()
        out[name] = {
            "manifest": _clean(json.loads(m.read_text())),
            **{
                t: _table(store / f"{t}.parquet")
                for t in TABLES
                if (store / f"{t}.parquet").exists()
            },
        }
    return out


def make(kind: str, out: Path) -> dict[str, Any]:
    assert main([*COMMANDS[kind], "--out", str(out)]) == 0
    return json.loads(json.dumps(fingerprint(out), default=str))


@pytest.mark.parametrize("kind", list(COMMANDS))
def test_store_identical_to_the_pinned_one(kind, tmp_path):
    want = json.loads(FIXTURE.read_text())[kind]
    got = make(kind, tmp_path / kind)
    assert list(got) == list(want)  # the same sub-stores
    for store in want:
        assert got[store]["manifest"] == want[store]["manifest"], store
        # and in the same order, nested keys too (the file's bytes, but for the volatile values)
        assert json.dumps(got[store]["manifest"]) == json.dumps(want[store]["manifest"]), store
        assert [t for t in got[store] if t != "manifest"] == [
            t for t in want[store] if t != "manifest"
        ]
        for table in TABLES:
            assert got[store].get(table) == want[store].get(table), (store, table)


if __name__ == "__main__":  # regenerate the fixture (all, or the kinds named)
    import tempfile

    kinds = sys.argv[1:] or list(COMMANDS)
    pins = json.loads(FIXTURE.read_text()) if FIXTURE.exists() else {}
    with tempfile.TemporaryDirectory() as tmp:
        pins |= {kind: make(kind, Path(tmp) / kind) for kind in kinds}
    pins = {k: pins[k] for k in COMMANDS if k in pins}
    FIXTURE.write_text(json.dumps(pins, indent=0, sort_keys=False) + "\n")
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size} bytes)", file=sys.stderr)
