"""The on-disk cache of the part wrappers (carrynet.net.partcache): a part compiles once per
change of its code, and the first run after a change runs the new code, in fresh processes."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from carrynet.net import partcache
from carrynet.net.compiled import NoConstants, sampling_cfunc, wrapper_source

SRC = Path(__file__).resolve().parents[1] / "src"
#: CARRYNET_FULL=1 also changes a constant of the plugin file (a fourth process)
FULL = os.environ.get("CARRYNET_FULL") == "1"

HELPER = """
from numba import njit

@njit
def period_s():
    return {period}
"""

PLUGIN = """
from numba import njit

import pc_helper
from carrynet.net.sampling import SamplingBase, register_sampling

OFFSET_S = {offset}


@njit
def tick(t_s, dhat_s, state, c):
    state[0] = pc_helper.period_s() + OFFSET_S
    return state[0]


class Steady(SamplingBase):
    compiled = tick

    def tick_s(self, params, cfg):
        return 1.0


register_sampling("pc_steady", Steady())
"""

# one comm-only S0 run of 10 s with the plugin's policy; prints its mean period and packets
RUN = """
import json, carrynet
from carrynet.plugins import load_plugins
load_plugins(["{plugin}"])
r = carrynet.run("S0", seed=1, comm_only=True,
                 overrides={{"sampling.policy": "pc_steady", "mission.n_segments": 1}})
print(json.dumps([r.summary["mean_ts_s"], r.summary["packets_attempted"]]))
"""


def _write(d: Path, period: float, offset: float) -> None:
    (d / "pc_helper.py").write_text(HELPER.format(period=period))
    (d / "pc_plugin.py").write_text(PLUGIN.format(offset=offset))


def _run(d: Path, cache: Path) -> list[float]:
    env = {**os.environ, "CARRYNET_CACHE_DIR": str(cache),
           "PYTHONPATH": os.pathsep.join([str(d), str(SRC)])}  # fmt: skip
    env.pop("NUMBA_CACHE_DIR", None)
    code = RUN.format(plugin=d / "pc_plugin.py")
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def _files(cache: Path) -> set[str]:
    return {str(p.relative_to(cache)) for p in cache.rglob("*") if p.is_file()}


def test_a_changed_part_runs_its_new_code_in_the_next_process(tmp_path):
    plug, cache = tmp_path / "plug", tmp_path / "cache"
    plug.mkdir()
    # the policy holds T_s = period_s() + OFFSET_S from its first tick (t = 1 s) on
    _write(plug, 0.05, 0.0)
    base = _run(plug, cache)
    files = _files(cache)
    assert any(Path(f).name.startswith("sampling_") and f.endswith(".nbi") for f in files)
    _write(plug, 0.05, 0.0)  # rewritten, same code: same key, nothing compiled again
    assert _run(plug, cache) == base
    assert _files(cache) == files
    # the helper module changes (the plugin file does not): T_s 0.05 -> 0.1 s
    _write(plug, 0.1, 0.0)
    helper_changed = _run(plug, cache)
    assert helper_changed[0] > base[0] + 0.03 and helper_changed[1] < base[1]
    if not FULL:  # the reduced form: three processes
        return
    # a constant of the plugin changes: T_s 0.1 + 0.05 s
    _write(plug, 0.1, 0.05)
    const_changed = _run(plug, cache)
    assert const_changed[0] > helper_changed[0] + 0.03
    assert (
        len([f for f in _files(cache) if f.endswith(".nbi")])
        == len([f for f in files if f.endswith(".nbi")]) + 2
    )  # one new sampling wrapper per change


def _module(tmp_path: Path, name: str, text: str):
    path = tmp_path / f"{name}.py"
    path.write_text(textwrap.dedent(text))
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_digest_follows_globals_and_refuses_what_it_cannot_follow(tmp_path):
    src = "from numba import njit\nK = {k}\n@njit\ndef f(x):\n    return x * K\n"
    a = _module(tmp_path, "pc_a", src.format(k=2))
    b = _module(tmp_path, "pc_b", src.format(k=2))
    assert partcache.code_digest(a.f) is not None
    # another file (pc_b) with the same text still has another key: the file is part of it
    assert partcache.code_digest(a.f) != partcache.code_digest(b.f)
    before = partcache.code_digest(a.f)
    a.K = 3  # the value the compiled code would freeze
    assert partcache.code_digest(a.f) != before
    namespace: dict = {}
    exec("def g(x):\n    return x\n", namespace)
    assert partcache.code_digest(namespace["g"]) is None  # no source file: not cached
    a.K = object()  # a global it cannot key on
    assert partcache.code_digest(a.f) is None


def _call(wrapper, state_value: float) -> float:
    """Call a sampling wrapper through ctypes: ``out[0]`` for ``state = [state_value]``."""
    import ctypes

    ptr = ctypes.POINTER(ctypes.c_double)
    args = np.zeros(10)
    args[2] = 1  # S: one state element
    consts, draws, out = np.zeros(1), np.zeros(1), np.zeros(4)
    state = np.array([state_value])
    arrays = (args, consts, draws, state, out)
    wrapper.ctypes(*(x.ctypes.data_as(ptr) for x in arrays))
    return float(out[0])


def test_the_cached_and_the_in_memory_wrapper_agree(tmp_path, monkeypatch):
    from carrynet.net.sampling import fixed_tick

    assert "cache=True" in wrapper_source("sampling", NoConstants)
    assert "cache=False" in wrapper_source("sampling", NoConstants, cache=False)
    monkeypatch.setenv("CARRYNET_CACHE_DIR", str(tmp_path))
    assert partcache.cache_dir() == tmp_path / "parts"
    cached = sampling_cfunc.__wrapped__(fixed_tick, NoConstants)
    assert list((tmp_path / "parts").glob("sampling_*.py"))
    monkeypatch.setenv("CARRYNET_CACHE_DIR", "off")
    assert partcache.cache_dir() is None
    assert partcache.load_wrapper("sampling", "", {"fn": fixed_tick}) is None
    plain = sampling_cfunc.__wrapped__(fixed_tick, NoConstants)  # compiled in memory
    assert cached is not plain
    # fixed_tick returns state[0]: 0.125 through both
    assert _call(cached, 0.125) == _call(plain, 0.125) == 0.125


@pytest.mark.parametrize("kind", ["mac", "sampling", "loss", "leadership"])
def test_every_kind_has_a_wrapper_source_that_compiles(kind):
    src = wrapper_source(kind, NoConstants, cache=False)
    compile(src, f"<{kind}>", "exec")
    assert "def wrapper(args, consts, draws, state, out)" in src
