"""The two loops of a comm-only run: the plain loop (every part's helper run as plain Python,
carrynet.net.lazyjit.plain_calls) and the compiled kernel give the same packet log, bit for
bit, on every built-in scenario, profile and part and on the examples' plugins; and the rule
that picks the plain loop for a short one-shot run (docs/experiments.md, "Startup")."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from carrynet.net.episode import prepare
from carrynet.net.network import (
    PLAIN_MAX_EVENTS,
    episode_events,
    run_compiled,
    run_plain,
    which_loop,
)
from carrynet.net.packets import PacketLog
from carrynet.net.reference import run_reference
from carrynet.ns3config import NS3_PROFILES
from carrynet.profiles import PROFILES
from carrynet.scenarios import SCENARIOS, scenario_config

ROOT = Path(__file__).resolve().parents[1]
#: every built-in parametric profile (the ns-3 ones need ns-3, not the parametric loops)
PARAMETRIC_PROFILES = sorted(p for p in PROFILES if p not in NS3_PROFILES)
#: each built-in part that no scenario uses, on S1 (N = 4), beside the scenarios
PART_CASES = [
    {"mac.name": "tdma_negotiated"},
    {"mac.name": "csma"},
    {"channel.loss_model": "gilbert_elliott"},
    {"sampling.policy": "oracle"},
    {"sampling.policy": "fixed"},
    {"leadership.policy": "round_robin"},
    {"leadership.policy": "random"},
    {"leadership.policy": "airtime_deficit"},
    {"leadership.policy": "random", "leadership.handover": "per_robot"},
    {"channel.queue_model": "md1"},
    {"channel.queue_model": "none"},
    {"mac.params.clock_sigma_s": 2e-4, "mac.params.clock_drift_ppm_sigma": 20.0},
]


def _fields(log: PacketLog) -> dict[str, np.ndarray]:
    return {f.name: getattr(log, f.name) for f in dataclasses.fields(log)
            if isinstance(getattr(log, f.name), np.ndarray)}  # fmt: skip


def assert_same_log(a: PacketLog, b: PacketLog, what: str) -> None:
    """Every array of the two logs equal, bit for bit (NaN where NaN), and the scalars."""
    fa, fb = _fields(a), _fields(b)
    assert fa.keys() == fb.keys(), what
    for name in fa:
        assert fa[name].dtype == fb[name].dtype, f"{what}: {name} dtype"
        np.testing.assert_array_equal(fa[name], fb[name], err_msg=f"{what}: {name}")
    assert (a.t_rot_s, a.horizon_s) == (b.t_rot_s, b.horizon_s), what


def _both(cfg, what: str) -> None:
    ep = prepare(cfg)
    assert ep.compiled, what
    assert_same_log(run_plain(ep), run_compiled(ep), what)


@pytest.mark.parametrize("profile", PARAMETRIC_PROFILES)
@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_plain_loop_equals_the_kernel_on_every_scenario_and_profile(scenario, profile):
    for seed in (0, 7):
        cfg = scenario_config(scenario, profile=profile, seed=seed)
        if cfg.network.simulator != "parametric":
            pytest.skip(f"{scenario} runs over ns-3")
        _both(cfg, f"{scenario} {profile} seed {seed}")


def _case_id(ov: dict) -> str:
    return ",".join(f"{k}={v}" for k, v in ov.items())


@pytest.mark.parametrize("ov", PART_CASES, ids=_case_id)
def test_plain_loop_equals_the_kernel_on_every_builtin_part(ov):
    for seed, n in ((1, 4), (2, 9)):
        cfg = scenario_config("S1", n_robots=n, seed=seed, overrides=ov)
        _both(cfg, f"S1 {ov} N={n} seed {seed}")


def test_plain_helpers_equal_compiled_helpers_in_the_reference_loop():
    # the same plain loop with the parts' helpers compiled (outside plain_calls), as the
    # reference loop ran before: the same log
    for name in ("S0", "S2", "Baseline"):
        ep = prepare(scenario_config(name, profile="harsh", seed=3))
        assert_same_log(run_plain(ep), run_reference(ep), name)


_PLUGINS = """
import dataclasses, json, sys
import numpy as np
from carrynet.plugins import load_plugins
load_plugins(sys.argv[1:])
from carrynet.net.episode import prepare
from carrynet.net.network import run_compiled, run_plain
from carrynet.net.reference import run_reference
from carrynet.scenarios import scenario_config
cases = [("S0", {"mac.name": "slotted_aloha", "mac.params.p": 0.3}),
         ("S2", {"leadership.policy": "shuffled_cycles"}),
         ("S1", {"sampling.policy": "aimd"}),
         ("S1", {"channel.profile": "long_congestion"}),
         ("S2", {"channel.profile": "long_congestion", "sampling.policy": "aimd",
                 "mac.name": "slotted_aloha"})]
out = []
for name, ov in cases:
    ep = prepare(scenario_config(name, seed=4, overrides=ov))
    # a plain-only part (aimd): against the reference loop with the helpers compiled
    a, b = run_plain(ep), (run_compiled(ep) if ep.compiled else run_reference(ep))
    diff = [f.name for f in dataclasses.fields(a) if isinstance(getattr(a, f.name), np.ndarray)
            and not np.array_equal(getattr(a, f.name), getattr(b, f.name), equal_nan=True)]
    out.append([name, ov, ep.compiled, len(a.gen_time_s), diff])
print(json.dumps(out))
"""


def test_plain_loop_equals_the_kernel_on_the_examples_plugins():
    plugins = [str(ROOT / "examples" / f) for f in
               ("slotted_aloha.py", "custom_leadership.py", "custom_sampling.py",
                "custom_profile.py")]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), str(ROOT)])}
    p = subprocess.run([sys.executable, "-c", _PLUGINS, *plugins], env=env, capture_output=True,
                       text=True, timeout=600)  # fmt: skip
    assert p.returncode == 0, p.stderr[-3000:]
    rows = json.loads(p.stdout.strip().splitlines()[-1])
    # the AIMD example is plain Python (compiled = None); the others compile
    assert [r[2] for r in rows] == [True, True, False, True, False]
    for name, ov, _compiled, n_packets, diff in rows:
        assert n_packets > 100, (name, ov)
        assert diff == [], f"{name} {ov}: {diff} differ"


def test_which_loop():
    ep = prepare(scenario_config("S0"))
    # 200 s at T_s = 0.06 s: capacity floor(200 / 0.06 (1 + 1e-9)) + 2 = 3335, no ticks
    assert episode_events(ep) == 3335
    s1 = prepare(scenario_config("S1"))
    # S1: capacity from the shortest period 0.024 s: floor(200 / 0.024) + 2 = 8335; a tick
    # every k_frames x T_f = 6 x 17 ms = 0.102 s: floor(200 / 0.102) + 1 = 1961; 10296 in all
    assert episode_events(s1) == 10296
    assert which_loop(ep) == "compiled"
    assert which_loop(ep, force_reference=True) == "plain"
    run_compiled(ep)  # numba is imported now: a one-shot run compiles
    assert which_loop(ep, one_shot=True) == "compiled"
    long = prepare(scenario_config("S0", overrides={"mission.segment_s": 200.0}))
    # 20 segments of 200 s = 4000 s at 0.06 s: floor(66666.67) + 2 = 66668 > 50,000
    assert episode_events(long) == 66668 > PLAIN_MAX_EVENTS


_ONE_SHOT = """
import json, sys
from carrynet.plugins import load_plugins
load_plugins([sys.argv[1]])
from carrynet.net.episode import prepare
from carrynet.net.network import which_loop
from carrynet.scenarios import scenario_config
short = prepare(scenario_config("S1"))
long = prepare(scenario_config("S0", overrides={"mission.segment_s": 200.0}))
user = prepare(scenario_config("S1", overrides={"sampling.policy": "lazy_steady"}))
res = [which_loop(short, one_shot=True), which_loop(short), which_loop(long, one_shot=True),
       which_loop(user, one_shot=True), user.compiled]
print(json.dumps([res, "numba" in sys.modules]))
"""

#: a user's compiled sampling policy that imports no numba (carrynet's lazy njit)
_LAZY_PLUGIN = """
from carrynet.net.lazyjit import njit
from carrynet.net.sampling import SamplingBase, register_sampling


@njit
def tick(t_s, dhat_s, state, c):
    return 0.06


class Steady(SamplingBase):
    compiled = tick

    def tick_s(self, params, cfg):
        return 1.0


register_sampling("lazy_steady", Steady())
"""


def test_one_shot_rule_in_a_fresh_process(tmp_path):
    plugin = tmp_path / "lazy_steady.py"
    plugin.write_text(_LAZY_PLUGIN)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    p = subprocess.run([sys.executable, "-c", _ONE_SHOT, str(plugin)], env=env,
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    loops, numba_loaded = json.loads(p.stdout.strip().splitlines()[-1])
    # no numba yet: the short one-shot episode (10,296 events) runs plain; the same one not
    # one-shot, a one-shot one of 66,668 events (test_which_loop), and one whose loop runs a
    # plugin's compiled part (its plain form is not known to agree), compiled
    assert loops == ["plain", "compiled", "compiled", "compiled", True]
    assert not numba_loaded


_CLI = """
import contextlib, io, json, sys
from carrynet.cli import main
buf = io.StringIO()
with contextlib.redirect_stdout(buf):
    status = main(["run", sys.argv[1], "--comm-only", "--json", "-", "--profile", sys.argv[2]])
print(json.dumps([status, json.loads(buf.getvalue()), "numba" in sys.modules]))
"""


@pytest.mark.parametrize("scenario, profile", [("S0", "nominal"), ("S2", "harsh"),
                                                ("Baseline", "nominal")])  # fmt: skip
def test_carrynet_run_comm_only_summary_equals_the_compiled_run(scenario, profile):
    import carrynet
    from carrynet.cli.run import _json_clean

    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    p = subprocess.run([sys.executable, "-c", _CLI, scenario, profile], env=env,
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    status, plain, numba_loaded = json.loads(p.stdout.strip().splitlines()[-1])
    assert status == 0 and not numba_loaded  # it ran the plain loop
    compiled = carrynet.run(scenario, profile=profile, comm_only=True).summary  # the kernel
    compiled = json.loads(json.dumps({k: _json_clean(v) for k, v in compiled.items()},
                                     default=lambda o: o.item()))  # fmt: skip
    plain.pop("wall_s"), compiled.pop("wall_s")
    assert plain == compiled
