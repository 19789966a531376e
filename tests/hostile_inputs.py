"""171 hand-picked hostile inputs across every command, run in-process with the work patched
out (as in test_reliability_inputs.py); prints each one's line and counts the outcomes that
break a promise of docs/reliability.md: exit status other than 2, more than one line, a
traceback, something written, an unclear message. Not collected by pytest; run it as
``PYTHONPATH=src python tests/hostile_inputs.py``.

``--issue19`` also runs the cases of issue 19 (:mod:`hostile_issue19`: interrupts, concurrent
writers, OS errors, hostile store files, render, odds and ends; each in a fresh interpreter,
some minutes) and prints the count of broken cases per class; ``--only CLASS`` (repeatable)
runs those classes of it alone, ``--issue19-only`` skips the input cases."""

import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
os.environ.setdefault("CARRYNET_LOG_DIR", tempfile.mkdtemp(prefix="carrynet-logs-"))
import test_reliability_inputs as t  # noqa: E402

ZERO = "jitter_lo_s=0.0\njitter_hi_s=0.0\nexp_mean_s=0.0\nextra_loss=0.0\n"

F = {
    "afile": "x",
    "adir/k": "",
    "bad.toml": b"\xff",
    "syn.toml": "[a\n",
    "s9.toml": "scenario='S9'\n",
    "ph.toml": "[[channel.phases]]\nstart_s=0.0\n",
    "ph0.toml": "[channel]\nphases=[]\n",
    "typo.toml": "[sampling]\nt_fixd_s=1\n",
    "top.toml": "seeed=1\n",
    "arr.toml": "mission=[1]\n",
    "ph2.toml": "[[channel.phases]]\nstart_s=5.0\n" + ZERO,
    "phn.toml": "[[channel.phases]]\nstart_s=0.0\n" + ZERO + "name=3\n",
    "lp.toml": "[channel]\nloss_model='nosuch'\n",
    "empty.toml": "",
    "bom.toml": b"\xef\xbb\xbfseed=1\n",
    "dup.toml": "seed=1\nseed=2\n",
    "big.toml": "seed=99999999999999999999\n",
    "plug.py": "raise RuntimeError('plugin broke')\n",
    "plugsyn.py": "def (:\n",
}
R = ["run", "S0", "--comm-only"]
SW = ["sweep", "--scenario", "S0", "--out", "res", "-R", "1"]
CASES = []


def add(*a):
    CASES.append(list(a))


for v in ["0x10", "1_0", "+1", "-1", "abc", "", "1.5", "9223372036854775808", "1e3"]:
    add(*R, "--seed", v)
for v in ["0", "1", "257", "0x4", "four", "-4", "2.0"]:
    add(*R, "--robots", v)
for v in ["nosuch", "", "NOMINAL", "harsh "]:
    add(*R, "--profile", v)
for v in ["S9", "", "s0", "S2@v9", "custom"]:
    add("run", v, "--comm-only")
for c in [
    "bad.toml",
    "syn.toml",
    "s9.toml",
    "ph.toml",
    "ph0.toml",
    "typo.toml",
    "top.toml",
    "arr.toml",
    "ph2.toml",
    "phn.toml",
    "lp.toml",
    "dup.toml",
    "big.toml",
    "adir",
    "nofile.toml",
    "afile",
]:
    add(*R, "--config", c)
for s in [
    "x",
    "=1",
    "seed",
    "seed=",
    "seed=0x10",
    "seed=-1",
    "seed=1.0",
    "n_robots=300",
    "mission.n_segments=0",
    "mission.segment_s=0",
    "mission.segment_s=inf",
    "mission.segment_s=nan",
    "mission.segment_s=-inf",
    "plant.coupling=x",
    "channel.p_loss=1.5",
    "channel.p_loss=true",
    "channel.phases=[]",
    "channel.phases=[{}]",
    "channel.phases=1",
    "channel.profile=nosuch",
    "mac.name=nosuch",
    "mac.name=1",
    "sampling.policy=oracle2",
    "sampling.t_min_s=0.2",
    "leadership.static_leader=4",
    "metrics.window_end_s=-2",
    "sim.trace_dt_s=0",
    "sampling.params.kp=1",
    "nosuch.x=1",
    "mission.x.y=1",
    "mission=1",
    "frame.slot_s=1_0",
    "channel.queue_model=md2",
    "sampling.k_frames=1.5",
    "mac.params.x=1",
    "channel.loss_params.x=1",
    "metrics.ss_fraction=1",
]:
    add(*R, "--set", s)
add(*R, "--set", "seed=1", "--set", "seed=2")
for o in [
    ["--json", "adir"],
    ["--json", "nodir/x"],
    ["--json", "afile/x"],
    ["--json", ""],
    ["--trace", "adir"],
    ["--trace", "nodir/t.parquet"],
    ["--packets", "afile/p"],
    ["--packets", ""],
    ["--plugin", "nosuch_mod"],
    ["--plugin", "no.py"],
    ["--plugin", "plug.py"],
    ["--plugin", "plugsyn.py"],
    ["--plugin", "afile"],
    ["--badopt"],
    ["--seed"],
]:
    add(*R, *o)
for g in [
    ["--grid", "kp"],
    ["--grid", "=1"],
    ["--grid", "sampling.t_fixed_s="],
    ["--grid", "sampling.t_fixed_s=,"],
    ["--grid", "sampling.t_fixed_s=0.05,,0.06"],
    ["--grid", "sampling.t_fixed_s=0.05,0.05"],
    ["--grid", "sampling.t_fixed_s=0.05,0.050"],
    ["--grid", "sampling.t_fixed_s=0.05", "--grid", "sampling.t_fixed_s=0.06"],
    ["--grid", "sampling.t_fixed_s=0x1"],
    ["--grid", "nosuch.key=1"],
    ["--grid", "sampling.t_fixed_s=-1"],
    ["--grid", "mission.n_segments=1.5"],
    ["--grid", "sampling.t_fixed_s=0.05000001,0.05000002"],
    [],
]:
    add(*SW, *g)
G = [*SW, "--grid", "sampling.t_fixed_s=0.05"]
for o in [
    ["--jobs", "0"],
    ["--jobs", "-1"],
    ["--jobs", "0x2"],
    ["--executor", "nosuch"],
    ["--executor", ""],
    ["--executor", "dask://h"],
    ["--executor", "tcp://h:0"],
    ["--executor", "tcp://h:70000"],
    ["--seeds", "0"],
    ["--seeds", "-1"],
    ["--seeds", "1_0"],
    ["--horizon-s", "0"],
    ["--horizon-s", "15"],
    ["--horizon-s", "inf"],
    ["--horizon-s", "nan"],
    ["--horizon-s", "-10"],
    ["--traces", "some"],
    ["--out", "afile"],
    ["--out", "afile/x"],
    ["--set", "seed=x"],
    ["--profile", "nosuch"],
    ["--robots", "1"],
    ["--scenario", "S9"],
    ["--plugin", "nosuch_mod"],
]:
    add(*G, *o)
for o in [
    ["--only", "nosuch"],
    ["--out", "afile"],
    ["--jobs", "0"],
    ["--executor", "x"],
    ["--seeds", "0"],
    ["--horizon-s", "5"],
    ["--traces", "x"],
]:
    add("reproduce", "-R", "1", "--out", "rr", *o) if o[0] != "--out" else add(
        "reproduce", "-R", "1", *o
    )
for o in [
    ["nosuch"],
    ["burst", "--out", "afile"],
    ["burst", "--jobs", "0"],
    ["burst", "--executor", "x"],
    ["burst", "--seeds", "0"],
    ["burst", "--horizon-s", "3"],
]:
    add("study", *o)
for o in [["nostore"], ["afile"], ["adir"], [""]]:
    add("report", *o)
for o in [
    ["S9"],
    ["S0", "--out", "adir"],
    ["S0", "--out", "nodir/x.mp4"],
    ["S0", "--out", "x.avi"],
    ["S0", "--fps", "0"],
    ["S0", "--fps", "500"],
    ["S0", "--fps", "0x10"],
    ["S0", "--seconds", "-1"],
    ["S0", "--seconds", "nan"],
    ["S0", "--seed", "-1"],
    ["S0", "--robots", "1"],
]:
    add("render", *o)
for o in [
    ["S9"],
    ["S0", "--set", "x=1"],
    ["S0", "--json", "adir"],
    ["S0", "--config", "bad.toml"],
    ["S0", "--robots", "0x4"],
]:
    add("analyze", *o)
for o in [
    ["nosuch"],
    ["config"],
    ["config", "nosuch"],
    ["config", "show"],
    ["config", "show", "S9"],
    ["run", "S0", "S1"],
]:
    add(*o)


# ==== plugins, registration, settings that fail late, names that become paths (issue 19,
# items 3, 4, 6 and 8; branch "plugins"). Each case carries its class in PLUGIN_CLASS. ======
_MAC = (
    "from typing import NamedTuple\nfrom numba import njit\n"
    "from carrynet.net.mac import MacBase, register_mac\n"
    "from carrynet.net.packets import DELIVERED\n"
    "class C(NamedTuple):\n    d: float\n"
    "@njit\ndef tx(ctx, c, draws):\n    return ctx.t_ns * 1e-9, 0.0, c.d, DELIVERED\n"
)
_LEAD = "from carrynet.net.leadership import register_leadership\n"
_READING = (
    "from carrynet.store.readings import Reading, register_reading\n"
    "register_reading(Reading({name!r}, 's', 'w', 'x', overrides=(('seed', 1),), "
    "experiments=('main',)))\n"
)
F.update(
    {
        "dup_tdma.py": "from carrynet.net.mac import MacBase, register_mac\n"
        "register_mac('tdma', MacBase())\n",
        "twice_a.py": _LEAD + "@register_leadership('twice')\ndef a(n, r, c, g):\n    return 0\n",
        "twice_b.py": _LEAD + "@register_leadership('twice')\ndef b(n, r, c, g):\n    return 1\n",
        "tuple_consts.py": _MAC + "class M(MacBase):\n    compiled = tx\n"
        "    def constants(self, params, cfg):\n        return (0.001,)\n"
        "register_mac('tuple_mac', M())\n",
        "not_njit.py": _MAC + "class M(MacBase):\n    compiled = tx.py_func\n"
        "    def constants(self, params, cfg):\n        return C(0.0)\n"
        "register_mac('nj_mac', M())\n",
        "exit3.py": "import sys\nsys.exit(3)\n",
        "exit0.py": "raise SystemExit(0)\n",
        "kbint.py": "raise KeyboardInterrupt\n",
        "slash_part.py": _LEAD + "register_leadership('a/b')(print)\n",
        "dots_part.py": _LEAD + "register_leadership('..')(print)\n",
        "slash_profile.py": "from carrynet.profiles import Phase, register_profile\n"
        "register_profile('../p', [Phase(0.0, 0.0, 0.0, 0.0, 0.0)])\n",
        "dup_profile.py": "from carrynet.profiles import Phase, register_profile\n"
        "register_profile('nominal', [Phase(0.0, 0.0, 0.0, 0.0, 0.0)])\n",
        "up_reading.py": _READING.format(name="../../../X"),
        "abs_reading.py": _READING.format(name="/tmp/carrynet_abs_reading"),
        "no_parts.py": "X = 1\n",
        "phase_sep.toml": "[[channel.phases]]\nstart_s=0.0\n" + ZERO + "name='../x'\n",
    }
)
PLUGIN_CLASS = {}


def add_class(cls, *a):
    PLUGIN_CLASS[len(CASES)] = cls
    add(*a)


for plugin_args in (
    ["--plugin", "dup_tdma.py"],
    ["--plugin", "twice_a.py", "--plugin", "twice_b.py"],
    ["--plugin", "twice_b.py", "--plugin", "twice_a.py"],
    ["--plugin", "tuple_consts.py", "--set", "mac.name=tuple_mac"],
    ["--plugin", "not_njit.py", "--set", "mac.name=nj_mac"],
    ["--plugin", "exit3.py"],
    ["--plugin", "exit0.py"],
    ["--plugin", "kbint.py"],
    ["--plugin", "dup_profile.py"],
):
    add_class("3 registration", *R, *plugin_args)
add_class("3 registration", *G, "--plugin", "dup_tdma.py")
for check in (["tuple_consts.py"], ["not_njit.py"], ["no_parts.py"], ["no_parts.py", "nosuch"],
              ["nofile.py"], ["exit3.py"]):  # fmt: skip
    add_class("4 part checker", "check-part", *check)
for sets in (
    ["metrics.window_end_s=250"],
    ["metrics.window_start_s=200"],
    ["metrics.window_end_s=-0.5"],
    ["mission.n_segments=2", "metrics.window_end_s=120"],
    ["mission.n_segments=100000"],
    ["mission.segment_s=1e9"],
    ["sim.trace_dt_s=1e-6"],
    ["sampling.t_min_s=1e-7"],
    ["sampling.policy=delay_aware", "sampling.t_min_s=0.05", "sampling.t_max_s=0.05"],
    ["sampling.policy=delay_aware", "sampling.t_min_s=0.048", "sampling.t_max_s=0.048"],
):
    add_class("7 settings", *R, *(a for s in sets for a in ("--set", s)))
add_class("7 settings", *G, "--horizon-s", "20", "--set", "metrics.window_end_s=120")
add_class("7 settings", *G, "--set", "sampling.t_fixed_s=0.06")
add_class("7 settings", "run", "S2", "--comm-only", "--set", "sampling.t_min_s=0.05",
          "--set", "sampling.t_max_s=0.05")  # fmt: skip
for plugin in ("up_reading.py", "abs_reading.py"):
    add_class("10 path traversal", "reproduce", "-R", "1", "--out", "rr", "--plugin", plugin)
for plugin in ("slash_part.py", "dots_part.py", "slash_profile.py"):
    add_class("10 path traversal", *R, "--plugin", plugin)
add_class("10 path traversal", *R, "--config", "phase_sep.toml")
# ==== end of the "plugins" block =============================================================

bad = {"status": 0, "lines": 0, "traceback": 0, "written": 0, "unclear": 0}

BROKEN = set()
for idx, args in enumerate([] if "--issue19-only" in sys.argv else CASES):
    try:
        o = t.cli(args, F)
    except (t.WorkStarted, SystemExit) as exc:  # SystemExit: a plugin's sys.exit escaped
        print("WORK STARTED" if isinstance(exc, t.WorkStarted) else "ESCAPED SystemExit", args)
        bad["status"] += 1
        BROKEN.add(idx)
        continue
    lines = o.stderr.splitlines()
    msg = lines[-1] if lines else ""
    probs = []
    if o.status != 2:
        probs.append(f"status {o.status}")
    if len(lines) != 1:
        probs.append(f"{len(lines)} lines")
    if "Traceback" in o.stderr:
        probs.append("traceback")
    if o.written:
        probs.append("written")
    if "[Errno" in o.stderr or "__init__" in o.stderr or "internal error" in o.stderr:
        probs.append("unclear")
    for k in bad:
        if any(p.startswith(k) or (k == "lines" and "lines" in p) for p in probs):
            bad[k] += 1
    if probs:
        BROKEN.add(idx)
    print(("!! " + ", ".join(probs) + " " if probs else "") + " ".join(args)[:70], "->", msg[:230])
print(len(CASES), "cases;", bad)

if "--issue19" in sys.argv or "--issue19-only" in sys.argv:
    import hostile_issue19  # noqa: E402

    only = {sys.argv[i + 1] for i, a in enumerate(sys.argv[:-1]) if a == "--only"} or None
    counts = hostile_issue19.main(only)
    for cls, (n, broken) in counts.items():
        print(f"issue 19, {cls}: {n} cases, {broken} broken")
    print("issue 19:", sum(n for n, _ in counts.values()), "cases,",
          sum(b for _, b in counts.values()), "broken")  # fmt: skip
per_class: dict = {}
for i, cls in PLUGIN_CLASS.items():
    n, broken = per_class.get(cls, (0, 0))
    per_class[cls] = (n + 1, broken + (i in BROKEN))
for cls, (n, broken) in sorted(per_class.items(), key=lambda kv: int(kv[0].split()[0])):
    print(f"class {cls}: {n} cases, {broken} break a promise")
