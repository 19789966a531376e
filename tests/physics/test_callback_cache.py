"""The passive-force callback cached on disk (:mod:`carrynet.physics.callback_cache`): the
same trace as a freshly compiled one, one entry per layout key, a corrupt or unwritable
cache compiled again without an error."""

from __future__ import annotations

import numpy as np
import pytest

from carrynet.config import MissionConfig, PlantConfig, RunConfig
from carrynet.physics import callback, callback_cache
from carrynet.physics.plant import Plant, delayed_commands, mission_commands


def _cfg() -> RunConfig:
    return RunConfig(
        n_robots=4,
        mission=MissionConfig(n_segments=2, segment_s=5.0),
        plant=PlantConfig(coupling="callback"),
    )


def _trace(monkeypatch, cfunc):
    """A 10 s episode (two segments, a follower 0.3 s stale so the payload turns) simulated
    with ``cfunc`` as the process's callback."""
    monkeypatch.setattr(callback, "passive", lambda: cfunc)
    cfg = _cfg()
    u = delayed_commands(mission_commands(cfg), 2, 300)
    return Plant(cfg).simulate(u)


def _entries(root) -> list[str]:
    return sorted(p.name for p in root.rglob("*") if p.suffix in (".py", ".nbi", ".nbc"))


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CARRYNET_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)  # numba's files beside the module
    return tmp_path / "physics"


def test_the_cached_callback_gives_the_trace_of_a_fresh_one(cache, monkeypatch):
    src = callback.source(callback.layout())
    first = callback_cache.load_cached(src, callback.names())  # compiled and stored
    assert first is not None and first.cache_hits == 0
    loaded = callback_cache.load_cached(src, callback.names())  # read back from the disk
    assert loaded is not None and loaded.cache_hits == 1
    assert loaded.address != first.address
    fresh = callback.compile_fresh(callback.layout())
    want = _trace(monkeypatch, fresh)
    got = _trace(monkeypatch, loaded)
    assert np.abs(want.payload_pose[:, 2]).max() > 1e-4  # the payload does turn
    for name in ("time_s", "payload_pose", "robot_pos_m", "force_n", "pos_err_m"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name))


def test_another_layout_or_mujoco_gives_another_entry(cache, monkeypatch):
    lay = callback.layout()
    src = callback.source(lay)
    other = callback.source(lay._replace(d_qfrc_passive=lay.d_qfrc_passive + 1))
    # the layout is in the text: D_F moves by one word, nothing else changes
    assert f"{lay.d_qfrc_passive + 1}, {lay.d_userdata}" in other and other != src
    assert callback_cache.key(other) != callback_cache.key(src)
    assert callback_cache.load_cached(src, callback.names()) is not None
    one = _entries(cache)
    assert len(one) == 3  # the module, numba's index and its data
    assert callback_cache.load_cached(other, callback.names()) is not None  # compiled, never called
    two = _entries(cache)
    assert len(two) == 6 and set(one) < set(two)
    import mujoco

    monkeypatch.setattr(mujoco, "__version__", mujoco.__version__ + ".other")
    assert callback_cache.key(src) not in "".join(two)


def test_a_corrupt_entry_is_compiled_again(cache, monkeypatch):
    src = callback.source(callback.layout())
    assert callback_cache.load_cached(src, callback.names()) is not None
    for p in cache.rglob("*"):
        if p.suffix in (".nbi", ".nbc"):
            p.write_bytes(b"\x80\x04not a pickle")
    again = callback_cache.load_cached(
        src, callback.names()
    )  # the index is flushed, the callback compiled
    assert again is not None and again.cache_hits == 0
    healed = callback_cache.load_cached(src, callback.names())  # and stored again: read back
    assert healed is not None and healed.cache_hits == 1
    (module,) = cache.glob("passive_*.py")
    module.write_text("garbage(")  # a damaged module is written again from its source
    assert callback_cache.load_cached(src, callback.names()) is not None
    assert module.read_text() == src
    fresh = callback.compile_fresh(callback.layout())
    np.testing.assert_array_equal(
        _trace(monkeypatch, healed).payload_pose, _trace(monkeypatch, fresh).payload_pose
    )


def test_an_unwritable_or_disabled_cache_compiles_in_memory(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("CARRYNET_CACHE_DIR", str(blocker))  # <file>/physics cannot be made
    src = callback.source(callback.layout())
    assert callback_cache.load_cached(src, callback.names()) is None
    assert callback_cache.compiled(src, callback.names()).address
    monkeypatch.setenv("CARRYNET_CACHE_DIR", "off")
    assert callback_cache.load_cached(src, callback.names()) is None


def test_a_fresh_process_loads_the_callback_from_the_cache(cache):
    """The key holds nothing of one process: a second process reads the entry the first
    stored (numba counts a load from the disk as a cache hit)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "from carrynet.physics import callback\n"
        "c = callback.passive()\n"
        "print(c.cache_hits, c.address != 0)\n"
    )
    src = str(Path(callback.__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    runs = [
        subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
        for _ in range(2)
    ]
    assert [r.returncode for r in runs] == [0, 0], runs[-1].stderr[-2000:]
    assert [r.stdout.split() for r in runs] == [["0", "True"], ["1", "True"]]
    assert len(list(cache.glob("passive_*.py"))) == 1
