"""Reliability of the inputs (docs/reliability.md, "Inputs" and "Errors"): every bad input is
refused before any work starts, with exit status 2, one line on stderr naming what is wrong,
no traceback and nothing written.

Hypothesis generates the bad inputs (out-of-range, wrong-type and non-finite values of every
configuration field and of every registered part's parameters, unknown keys, broken TOML, bad
``--set`` and ``--grid`` syntax, bad numbers, executors and output paths) and drives both the
loader (in-process, :func:`carrynet.scenarios.scenario_config`) and the command line
(:func:`carrynet.cli.main`, in-process, in a fresh directory). Every command-line example runs
with the work patched out (:func:`no_work`): a run, an analysis, a study's executor or a report
that starts is a test failure, so validation must finish before any of them. The profile is
deterministic (``derandomize``, no example database) and holds more than 300 examples.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import os
import string
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any, get_type_hints
from unittest import mock

import pandas as pd
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from carrynet import parts
from carrynet.cli import main
from carrynet.config import SECTIONS, from_dict
from carrynet.errors import ConfigError
from carrynet.profiles import PROFILES
from carrynet.scenarios import get_scenario, scenario_config
from carrynet.userinput import load_toml, parse_override, parse_value

#: Deterministic, database-less; examples per test are set on each test (> 300 in all).
PROFILE = {
    "derandomize": True,
    "database": None,
    "deadline": None,
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
}
#: Examples per generated test; their sum is the number of bad inputs per CI run.
N_EXAMPLES = {
    "field_set": 120,
    "field_toml": 60,
    "unknown_key": 40,
    "toml_syntax": 30,
    "set_syntax": 30,
    "grid": 40,
    "phases": 30,
    "options": 40,
}
assert sum(N_EXAMPLES.values()) >= 300


# ---- the fields a user can set -------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Field:
    """A settable field: dotted ``key``, type, range metadata, and the settings that select the
    part owning it (``{"sampling.policy": "delay_aware"}`` for ``sampling.params.kp``)."""

    key: str
    tp: Any
    meta: dict[str, Any]
    context: tuple[tuple[str, Any], ...] = ()


def _fields_of(cls: type, prefix: str, context: tuple = ()) -> list[Field]:
    hints = get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        meta = dict(f.metadata)
        if tp in (int, float) or (tp is str and meta.get("choices")):
            out.append(Field(prefix + f.name, tp, meta, context))
    return out


def all_fields() -> list[Field]:
    """Every bounded number and every choice field of the sections, n_robots and seed, and
    the numbers of every registered part's parameters."""
    fields = [
        Field("n_robots", int, {"lo": 2, "hi": 256}),
        Field("seed", int, {"lo": 0, "hi": 2**63 - 1}),
    ]
    for name, cls in SECTIONS.items():
        fields += _fields_of(cls, f"{name}.")
    fields.append(Field("channel.profile", str, {"choices": tuple(PROFILES)}))
    for kind, (section, name_field, _) in parts.CONFIG_KEYS.items():
        names = tuple(parts.registry(kind).names())
        fields.append(Field(f"{section}.{name_field}", str, {"choices": names}))
    for kind, (section, name_field, table) in parts.CONFIG_KEYS.items():
        for pname in parts.registry(kind).names():
            part = parts.lookup(kind, pname)
            ctx = ((f"{section}.{name_field}", pname),)
            fields += _fields_of(part.params, f"{section}.{table}.", ctx)
    return fields


FIELDS = all_fields()
WORDS = st.text(alphabet=string.ascii_lowercase, min_size=1, max_size=8).filter(
    lambda w: w not in ("inf", "nan", "true", "false")
)


@st.composite
def bad_value(draw: st.DrawFn, f: Field) -> Any:
    """A value that ``f`` must refuse: out of range, non-finite, of a wrong type, or not one of
    its choices."""
    lo, hi = f.meta.get("lo"), f.meta.get("hi")
    options: list[st.SearchStrategy] = [WORDS, st.booleans(), st.just([1, 2])]
    if f.tp is str:
        options.append(WORDS.filter(lambda w: w not in f.meta["choices"]))
    if f.tp is float:
        options.append(st.sampled_from([math.inf, -math.inf, math.nan]))
        if lo is not None:
            below = st.floats(lo - 1e6, lo)
            options.append(below.filter(lambda v: v < lo or (f.meta.get("lo_open") and v == lo)))
        if hi is not None:
            options.append(st.floats(hi, hi + 1e6, exclude_min=True))
    if f.tp is int:
        options.append(st.floats(-1e3, 1e3).filter(lambda v: v != int(v)))
        if lo is not None:
            options.append(st.integers(lo - 10**6, lo - 1))
        if hi is not None:
            options.append(st.integers(hi + 1, hi + 10**6))
    return draw(st.one_of(options))


def toml_literal(value: Any) -> str:
    """``value`` as an inline TOML literal (what a user types after ``key=``)."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_literal(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(toml_literal(v) for v in value) + "]"
    return tomli_w.dumps({"v": value}).split("=", 1)[1].strip()


# ---- running the command line in a fresh directory -----------------------------------------
class WorkStarted(BaseException):  # noqa: N818 - BaseException: no guard in carrynet catches it
    """Raised by the patched work functions: validation did not finish before work began."""


def _work(*_a: Any, **_k: Any) -> Any:
    raise WorkStarted("work started before validation ended")


@contextlib.contextmanager
def no_work() -> Iterator[None]:
    """Every function that does a command's work (simulate, analyse, execute a study's runs,
    build a report) raises :class:`WorkStarted`."""
    targets = (
        # where the commands look them up (each imports them when it runs)
        "carrynet.api.run_config",
        "carrynet.analysis.analyze",
        "carrynet.experiments.study._execute",
        "carrynet.report.build.build_report",
    )
    with contextlib.ExitStack() as stack:
        for t in targets:
            stack.enter_context(mock.patch(t, _work))
        yield


def listing(root: Path) -> dict[str, tuple[int, int]]:
    """Every path under ``root`` with its size and mtime (ns)."""
    out = {}
    for p in sorted(root.rglob("*")):
        st_ = p.stat()
        out[str(p.relative_to(root))] = (st_.st_size if p.is_file() else -1, st_.st_mtime_ns)
    return out


@dataclasses.dataclass
class Outcome:
    status: int
    stdout: str
    stderr: str
    written: bool


def cli(args: list[str], files: dict[str, bytes | str] | None = None) -> Outcome:
    """``carrynet ARGS`` in-process, in a fresh directory holding ``files``, with the work
    patched out; ``written`` tells whether the directory changed."""
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for name, content in (files or {}).items():
            p = root / name
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(content.encode() if isinstance(content, str) else content)
        before = listing(root)
        out, err = io.StringIO(), io.StringIO()
        os.chdir(root)
        try:
            with no_work(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                status = main(args)
        finally:
            os.chdir(cwd)
        return Outcome(status, out.getvalue(), err.getvalue(), listing(root) != before)


def assert_refused(o: Outcome, *needles: str) -> None:
    """Exit 2, exactly one line on stderr (``carrynet: error: ...``) containing every needle,
    no traceback, nothing on stdout, nothing written."""
    lines = o.stderr.splitlines()
    assert o.status == 2, (o.status, o.stderr)
    assert len(lines) == 1, o.stderr
    assert lines[0].startswith("carrynet: error: "), lines[0]
    assert "Traceback" not in o.stderr and "[Errno" not in o.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert o.stdout == ""
    assert not o.written


@pytest.fixture(autouse=True)
def _log_dir(tmp_path, monkeypatch):
    """Internal-error logs go to the test's directory, never to the user's cache."""
    monkeypatch.setenv("CARRYNET_LOG_DIR", str(tmp_path / "logs"))


# ---- generated bad inputs -----------------------------------------------------------------
COMMANDS = (
    ["run", "S0", "--comm-only", "--json", "out.json"],
    ["config", "show", "S0"],
    ["analyze", "S0", "--json", "a.json"],
    ["sweep", "--scenario", "S0", "--grid", "sampling.t_fixed_s=0.05", "-R", "1", "--out", "res"],
)


@st.composite
def field_and_bad_value(draw: st.DrawFn) -> tuple[Field, Any]:
    f = draw(st.sampled_from(FIELDS))
    return f, draw(bad_value(f))


@settings(max_examples=N_EXAMPLES["field_set"], **PROFILE)
@given(fv=field_and_bad_value(), command=st.sampled_from(COMMANDS))
def test_bad_value_of_any_field_by_set_is_refused(fv, command):
    f, value = fv
    sets = [a for k, v in f.context for a in ("--set", f"{k}={toml_literal(v)}")]
    args = [*command, *sets, "--set", f"{f.key}={toml_literal(value)}"]
    # the loader refuses it too, naming the field
    with pytest.raises(ConfigError, match=f.key.replace(".", r"\.")):
        scenario_config("S0", overrides=dict([*f.context, (f.key, value)]))
    assert_refused(cli(args), f.key)


@settings(max_examples=N_EXAMPLES["field_toml"], **PROFILE)
@given(fv=field_and_bad_value())
def test_bad_value_of_any_field_in_a_config_file_is_refused(fv):
    f, value = fv
    data: dict[str, Any] = {}
    for k, v in [*f.context, (f.key, value)]:
        node = data
        *path, last = k.split(".")
        for p in path:
            node = node.setdefault(p, {})
        node[last] = v
    text = tomli_w.dumps(data)
    # a file must agree with the scenario's settings: use a scenario that names the part
    scenario = scenario_agreeing_with(dict(f.context))
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "c.toml"
        p.write_text(text)
        with pytest.raises(ConfigError, match=f.key.replace(".", r"\.")):
            from_dict(load_toml(p))
        if scenario is not None:
            with pytest.raises(ConfigError, match=f.key.replace(".", r"\.")):
                scenario_config(scenario, config_file=p)
    if scenario is not None:
        o = cli(["run", scenario, "--comm-only", "--config", "c.toml"], {"c.toml": text})
        assert_refused(o, f.key)


def scenario_agreeing_with(settings: dict[str, Any]) -> str | None:
    """A named scenario whose settings do not contradict ``settings``, or None."""
    for name in ("S0", "S1", "S2", "Baseline", "S2-RR"):
        fixed = get_scenario(name).settings
        if all(fixed.get(k, v) == v for k, v in settings.items()):
            return name
    return None


KNOWN = {*SECTIONS, "scenario", "n_robots", "seed"}
SECTION_KEYS = {s: {f.name for f in dataclasses.fields(c)} for s, c in SECTIONS.items()}


@st.composite
def unknown_key(draw: st.DrawFn) -> str:
    """A dotted key no section has: at top level, in a section, or in a part's table."""
    word = draw(WORDS)
    where = draw(st.sampled_from(["top", *SECTIONS, "sampling.params", "mac.params"]))
    if where == "top":
        return draw(WORDS.filter(lambda w: w not in KNOWN))
    if "." in where:
        return f"{where}.{word}_x"
    return f"{where}.{draw(WORDS.filter(lambda w: w not in SECTION_KEYS[where]))}"


@settings(max_examples=N_EXAMPLES["unknown_key"], **PROFILE)
@given(key=unknown_key(), in_file=st.booleans())
def test_unknown_key_is_refused_and_named(key, in_file):
    if in_file:
        node: dict[str, Any] = {}
        data = node
        *path, last = key.split(".")
        for p in path:
            node = node.setdefault(p, {})
        node[last] = 1
        text = tomli_w.dumps(data)
        o = cli(["config", "show", "S1", "--config", "c.toml"], {"c.toml": text})
    else:
        o = cli(["config", "show", "S1", "--set", f"{key}=1"])
    assert_refused(o, "unknown setting", key.split(".")[-1])


def _is_bad_toml(text: str) -> bool:
    try:
        import tomllib

        tomllib.loads(text)
    except Exception:  # noqa: BLE001
        return True
    return False


BAD_TOML = st.one_of(
    st.text(alphabet="[]=\"'#.,{}\n abc1", min_size=1, max_size=30),
    st.sampled_from(["[mission\n", "a = \n", "x = [1,\n", 'k = "open\n', "a=1\na=2\n", "= 3\n"]),
).filter(_is_bad_toml)


@settings(max_examples=N_EXAMPLES["toml_syntax"], **PROFILE)
@given(text=BAD_TOML, bytes_prefix=st.sampled_from([b"", b"\xff\xfe", b"seed = 1\n\x80"]))
def test_broken_config_file_is_refused_with_file_and_line(text, bytes_prefix):
    raw = bytes_prefix + text.encode()
    o = cli(["run", "S0", "--comm-only", "--config", "bad.toml"], {"bad.toml": raw})
    assert_refused(o, "bad.toml", "line")


BAD_SETS = st.one_of(
    WORDS,  # no '='
    WORDS.map(lambda w: f"={w}"),  # no key
    st.sampled_from(["0x10", "0o17", "0b11", "1_000", "+5", "1_0.5", "+inf"]).map(
        lambda n: f"mission.n_segments={n}"
    ),
    st.sampled_from(["0x10", "1_0", "+0.5"]).map(lambda n: f"channel.p_loss={n}"),
)


@settings(max_examples=N_EXAMPLES["set_syntax"], **PROFILE)
@given(item=BAD_SETS, twice=st.booleans())
def test_bad_set_syntax_is_refused(item, twice):
    sets = ["--set", item] if not twice else ["--set", "seed=1", "--set", "seed=2"]
    o = cli(["run", "S0", "--comm-only", *sets])
    assert_refused(o, "--set")


@st.composite
def bad_grid(draw: st.DrawFn) -> list[str]:
    key = draw(st.sampled_from(["sampling.t_fixed_s", "channel.p_loss", "mission.n_segments"]))
    values = draw(st.lists(st.integers(1, 9).map(lambda v: f"0.0{v}"), min_size=1, max_size=4))
    kind = draw(st.sampled_from(["empty", "dup", "noeq", "twice", "hex", "nokey"]))
    if kind == "empty":
        i = draw(st.integers(0, len(values)))
        values.insert(i, draw(st.sampled_from(["", " "])))
        return [f"{key}={','.join(values)}"]
    if kind == "dup":
        v = draw(st.sampled_from(values))
        return [f"{key}={','.join([*values, v])}"]
    if kind == "noeq":
        return [key]
    if kind == "twice":
        return [f"{key}={values[0]}", f"{key}=0.5"]
    if kind == "nokey":
        return [f"={','.join(values)}"]
    return [f"{key}={','.join([*values, '0x1f'])}"]


@settings(max_examples=N_EXAMPLES["grid"], **PROFILE)
@given(grid=bad_grid())
def test_bad_grid_is_refused_before_the_store(grid):
    args = ["sweep", "--scenario", "S0", "-R", "1", "--out", "res", "--comm-only"]
    o = cli([*args, *(a for g in grid for a in ("--grid", g))])
    assert_refused(o, "--grid")


PHASE = {"start_s": 0.0, "jitter_lo_s": 0.0, "jitter_hi_s": 0.02, "exp_mean_s": 0.015}


@st.composite
def bad_phases(draw: st.DrawFn) -> tuple[list[dict[str, Any]], str]:
    """A list of phases a channel must refuse, and a word its message must hold."""
    good = dict(PHASE, extra_loss=0.0)
    kind = draw(st.sampled_from(["empty", "missing", "negative", "order", "unknown", "hi_lo"]))
    if kind == "empty":
        return [], "at least one phase"
    if kind == "missing":
        drop = draw(st.sets(st.sampled_from(sorted(good)), min_size=1))
        return [{k: v for k, v in good.items() if k not in drop}], "is missing"
    if kind == "negative":
        k = draw(st.sampled_from(sorted(good)))
        return [dict(good, **{k: -draw(st.floats(1e-6, 1e3))})], k
    if kind == "order":
        return [good, dict(good, start_s=draw(st.floats(-10, 0)))], "start_s"
    if kind == "unknown":
        return [dict(good, **{draw(WORDS) + "_z": 1.0})], "unknown setting"
    return [dict(good, jitter_lo_s=0.5, jitter_hi_s=draw(st.floats(0, 0.49)))], "jitter_hi_s"


@settings(max_examples=N_EXAMPLES["phases"], **PROFILE)
@given(case=bad_phases(), in_file=st.booleans())
def test_bad_phases_are_refused(case, in_file):
    phases, needle = case
    with pytest.raises(ConfigError, match=needle):
        from_dict({"channel": {"profile": "custom", "phases": phases}})
    if in_file:
        text = tomli_w.dumps({"channel": {"profile": "custom", "phases": phases}})
        o = cli(["config", "show", "S0", "--config", "c.toml"], {"c.toml": text})
    else:
        o = cli(["config", "show", "S0", "--set", f"channel.phases={toml_literal(phases)}"])
    assert_refused(o, needle)


BAD_OPTIONS = st.one_of(
    st.sampled_from(["0x10", "1_0", "+3", "abc", "", "1.5", "1e3"]).map(lambda v: ["--seed", v]),
    st.sampled_from(["0x4", "4_0", "four", "-"]).map(lambda v: ["--robots", v]),
    st.integers(-10, 0).map(lambda v: ["sweep", "--jobs", str(v)]),
    st.sampled_from(["0x2", "2_0", "two"]).map(lambda v: ["sweep", "--jobs", v]),
    st.integers(-5, 0).map(lambda v: ["sweep", "--seeds", str(v)]),
    st.sampled_from(["inf", "nan", "-inf", "1_0", "0x10", "15", "-10"]).map(
        lambda v: ["sweep", "--horizon-s", v]
    ),
    st.sampled_from(["nosuch", "dask:/x", "dask://h", "tcp://h:99999", "dask://:1", ""]).map(
        lambda v: ["sweep", "--executor", v]
    ),
    st.sampled_from(["--json", "--trace", "--packets"]).flatmap(
        lambda opt: st.sampled_from(["adir", "nodir/x.out", "afile/x.out", ""]).map(
            lambda p: [opt, p]
        )
    ),
    st.sampled_from(["afile", "afile/sub"]).map(lambda p: ["sweep", "--out", p]),
    st.sampled_from(["nosuch_module_xyz", "missing.py"]).map(lambda p: ["--plugin", p]),
    st.sampled_from(["--traces", "--only"]).map(lambda o: ["sweep", o, "nosuch"]),
    st.just(["--badopt"]),
)


@settings(max_examples=N_EXAMPLES["options"], **PROFILE)
@given(opt=BAD_OPTIONS)
def test_bad_option_is_refused_before_any_work(opt):
    files = {"adir/keep": "", "afile": "x"}
    if opt[0] == "sweep":
        if opt[1] == "--only":  # an option of reproduce
            args = ["reproduce", "-R", "1", "--out", "res", "--only", opt[2]]
        else:
            args = ["sweep", "--scenario", "S0", "--grid", "seed=1", "--out", "res", *opt[1:]]
    else:
        args = ["run", "S0", "--comm-only", *opt]
    o = cli(args, files)
    assert_refused(o)


# ---- the reported cases, as explicit examples ---------------------------------------------
PH_MISSING = "[channel]\nprofile = 'custom'\n[[channel.phases]]\nstart_s = 0.0\n"

EXAMPLES = [
    # (args, files, words the one line must hold)
    (["run", "S2", "--config", "c.toml"], {"c.toml": b"\xff\xfe[mission]"}, ["not UTF-8"]),
    (["run", "S2", "--config", "adir"], {"adir/x": ""}, ["is a directory"]),
    (["run", "S2", "--config", "c.toml"], {"c.toml": "scenario = 'S9'\n"}, ["'S9'", "S2"]),
    (["run", "S2", "--config", "c.toml"], {"c.toml": "scenario = 'S0'\n"}, ["conflicts"]),
    (["run", "S2", "--config", "c.toml"], {"c.toml": "[mission\n"}, ["c.toml", "line 1"]),
    (["run", "S2", "--config", "c.toml"], {"c.toml": "[misson]\n"}, ["did you mean 'mission'"]),
    (["run", "S2", "--config", "c.toml"], {"c.toml": PH_MISSING}, ["missing jitter_lo_s"]),
    (["run", "S2", "--config", "c.toml"], {"c.toml": "[channel]\nphases = []\n"}, ["phases"]),
    (["run", "S2", "--set", "channel.phases=[]"], {}, ["at least one phase"]),
    (["run", "S2", "--set", "mission.n_segments=0x10"], {}, ["0x10", "plain decimals"]),
    (["run", "S2", "--set", "sampling.params.kpp=1"], {}, ["did you mean 'kp'"]),
    (["sweep", "--grid", "sampling.params.kp=0.6,0.6", "--out", "r"], {}, ["given twice"]),
    (["sweep", "--grid", "sampling.params.kp=0.6,,1.2", "--out", "r"], {}, ["item 2 of 3"]),
    (["sweep", "--grid", "sampling.params.kp=1,1.0", "--out", "r"], {}, ["given twice"]),
    (["sweep", "--grid", "sampling.params.kp=1", "--jobs", "0"], {}, ["--jobs", "at least 1"]),
    (["sweep", "--grid", "sampling.params.kp=1", "--executor", "nosuch"], {}, ["nosuch"]),
    (["sweep", "--grid", "sampling.params.kp=1", "--out", "f"], {"f": "x"}, ["--out", "file"]),
    (["reproduce", "--out", "f"], {"f": "x"}, ["--out"]),
    (["study", "burst", "--out", "f"], {"f": "x"}, ["--out"]),
    (["run", "S0", "--json", "no/x.json"], {}, ["--json", "does not exist"]),
    (["run", "S0", "--trace", "f/x.parquet"], {"f": "x"}, ["--trace", "not a directory"]),
    (["run", "S0", "--packets", "d"], {"d/x": ""}, ["--packets", "is a directory"]),
    (["render", "S0", "--out", "no/x.mp4"], {}, ["--out", "does not exist"]),
    (["render", "S0", "--fps", "0x10"], {}, ["--fps"]),
    (["run", "S0", "--plugin", "no_such_plugin_module"], {}, ["--plugin"]),
    (["run", "S0", "--set", "mission=1"], {}, ["is a section"]),
    (["run", "S0", "--set", "seed="], {}, ["has no value"]),
    (["run", "S0", "--set", "seed=1", "--set", "seed=2"], {}, ["given twice"]),
    (["run", "S0", "--config", "c.toml"], {"c.toml": "a = "}, ["line 1", "end of the file"]),
    (["run", "S0", "--config", "c.toml"], {"c.toml": "seeed = 1\n"}, ["did you mean 'seed'"]),
    (["sweep", "--grid", "sampling.t_fixed_s=0.05000001,0.05000002"], {}, ["both name"]),
    (["sweep", "--grid", "seed=1", "--executor", "tcp://h:70000"], {}, ["port 70000"]),
    (["run", "S9"], {}, ["unknown scenario 'S9'"]),
    (["run", "S0", "--seed", "abc"], {}, ["--seed"]),
    (["run"], {}, ["Missing argument"]),
    (["report", "nostore"], {}, ["not a carrynet result store"]),
    # a policy that reads the plant cannot run communication-only: refused before the store
    (
        ["run", "S1", "--set", "sampling.policy=event_triggered", "--comm-only"],
        {},
        ["event_triggered", "reads the plant"],
    ),
    (["study", "event", "--comm-only", "--out", "r"], {}, ["reads the plant"]),
    (["run", "S2", "--set", "leadership.handover=own"], {}, ["shared, per_robot, reset"]),
    (["render", "S2", "--start", "500"], {}, ["--start"]),
]


@pytest.mark.parametrize(("args", "files", "needles"), EXAMPLES)
def test_reported_cases_are_refused(args, files, needles):
    assert_refused(cli(args, files), *needles)


def _half(df: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    raw = buf.getvalue()
    return raw[: len(raw) // 2]


def _full(df: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return buf.getvalue()


@pytest.mark.parametrize("torn", ["runs.parquet", "summary.parquet"])
def test_report_on_a_half_written_table_is_one_line_and_writes_nothing(torn):
    df = pd.DataFrame({"run_id": ["a", "b"], "status": ["ok", "ok"], "x": [1.0, 2.0]})
    files = {"runs.parquet": _full(df), "summary.parquet": _full(df), "manifest.json": "{}"}
    files[torn] = _half(df)
    assert_refused(cli(["report", "."], files), torn, "rerun the study")


def test_set_values_are_plain_decimals_only():
    # what the command line accepts as numbers (Python's and TOML's printed forms) ...
    for raw, value in [("16", 16), ("-3", -3), ("0.06", 0.06), ("1e-3", 1e-3), ("2E+2", 200.0)]:
        assert parse_value(raw, "--set x") == value
    assert math.isinf(parse_value("inf", "--set x")) and math.isnan(parse_value("nan", "--set x"))
    # ... strings and other TOML values as they were ...
    assert parse_override("channel.profile=harsh") == ("channel.profile", "harsh")
    assert parse_override('mac.name="0x10"') == ("mac.name", "0x10")
    assert parse_override("x=[1, 2]") == ("x", [1, 2])
    # ... and TOML's other integer forms are refused, not read as 16, 15, 3 or 1000
    for raw in ("0x10", "0o17", "0b11", "1_000", "+5"):
        with pytest.raises(ConfigError, match="plain decimals"):
            parse_value(raw, "--set x")


def test_a_file_naming_its_own_scenario_is_accepted(tmp_path):
    # what `carrynet config show S2` writes names S2: reading it back for S2 is fine
    p = tmp_path / "s2.toml"
    p.write_text(scenario_config("S2", seed=4).to_toml())
    assert scenario_config("S2", config_file=p) == scenario_config("S2", seed=4)
    with pytest.raises(ConfigError, match="conflicts"):
        scenario_config("S1", config_file=p)


def test_a_file_agrees_with_the_scenario_or_is_refused(tmp_path):
    # the scenario's settings win over the file's, so the file must not contradict them ...
    p = tmp_path / "c.toml"
    p.write_text('[sampling]\npolicy = "fixed"\n')
    with pytest.raises(ConfigError, match="sampling.policy = 'fixed' conflicts with scenario S2"):
        scenario_config("S2", config_file=p)
    # ... and the parameters it gives for the scenario's own part are kept, not dropped
    p.write_text('[sampling]\npolicy = "delay_aware"\n[sampling.params]\nkp = 1.8\n')
    assert scenario_config("S2", config_file=p).sampling.params.kp == 1.8
    assert scenario_config("S2").sampling.params.kp == 1.2  # the default, for comparison
    # naming the part already there keeps its parameters; naming another drops them
    cfg = scenario_config("S2", overrides={"sampling.params.kp": 1.5})
    assert cfg.with_overrides({"sampling.policy": "delay_aware"}).sampling.params.kp == 1.5
    assert cfg.with_overrides({"sampling.policy": "fixed"}).sampling.params.to_table() == {}


def test_an_edit_of_the_file_config_show_writes_is_kept(tmp_path):
    # the README's workflow: `carrynet config show S2 > s2.toml`, edit, `run S2 --config`;
    # the edited gain was silently replaced by the default when S2 named its policy again
    text = scenario_config("S2").to_toml()
    assert "kp = 1.2\n" in text
    p = tmp_path / "s2.toml"
    p.write_text(text.replace("kp = 1.2\n", "kp = 1.8\n"))
    assert scenario_config("S2", config_file=p).sampling.params.kp == 1.8


def test_a_profile_change_still_replaces_the_phases():
    # phases left out (None) take the profile's; naming another profile drops the old ones
    cfg = scenario_config("S0", profile="harsh")
    assert (
        cfg.channel.phases
        == scenario_config("S0").with_overrides({"channel.profile": "harsh"}).channel.phases
    )
    assert cfg.channel.phases[1].extra_loss == 0.35  # harsh's congested phase


def test_config_directory_and_unreadable_file_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="is a directory"):
        load_toml(tmp_path)
    with pytest.raises(ConfigError, match="not found"):
        load_toml(tmp_path / "none.toml")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_unwritable_output_is_refused_before_the_run(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        for opt in ("--json", "--trace", "--packets"):
            assert_refused(cli(["run", "S0", "--comm-only", opt, str(ro / "x")]), opt)
        assert_refused(cli(["sweep", "--grid", "seed=1", "--out", str(ro / "r")]), "--out")
    finally:
        ro.chmod(0o755)


# ---- the top-level guard ------------------------------------------------------------------
def test_unexpected_exception_is_one_line_with_a_log(tmp_path):
    def boom(*_a, **_k):
        raise ZeroDivisionError("division by zero\nsecond line")

    with mock.patch("carrynet.cli.run.resolve", boom):
        o = cli(["run", "S0"])
    line = o.stderr.strip()
    assert o.status == 1 and "\n" not in line and "Traceback" not in line
    assert line.startswith("carrynet: internal error: ZeroDivisionError: division by zero / ")
    log = Path(line.split("(full log: ")[1].rstrip(")"))
    assert log.parent == tmp_path / "logs"
    text = log.read_text()
    assert "Traceback" in text and "command: carrynet run S0" in text


def test_a_tool_dumping_its_output_is_cut_to_one_short_line(tmp_path):
    # e.g. ffmpeg's whole output inside an exception: one line of at most 300 characters
    def dump(*_a, **_k):
        raise RuntimeError("ffmpeg failed\n" + "x" * 5000 + "\nmore")

    with mock.patch("carrynet.cli.run.resolve", dump):
        o = cli(["run", "S0"])
    line = o.stderr.strip()
    assert o.status == 1 and "\n" not in line
    shown = line.removeprefix("carrynet: internal error: RuntimeError: ").split(" (full log")[0]
    assert len(shown) == 300 and shown.startswith("ffmpeg failed / xxx") and shown.endswith("...")
    log = Path(line.split("(full log: ")[1].rstrip(")"))
    assert "x" * 5000 in log.read_text()


def test_os_error_during_work_is_one_line_without_errno(tmp_path):
    def full(*_a, **_k):
        raise OSError(28, "No space left on device", "/data/x.parquet")

    with mock.patch("carrynet.cli.run.resolve", full):
        o = cli(["run", "S0"])
    assert o.status == 1
    assert o.stderr == "carrynet: error: /data/x.parquet: no space left on device\n"


def test_installed_command_never_shows_a_traceback(tmp_path):
    # the real entry point in a fresh interpreter: a plugin breaks carrynet from the inside
    plugin = tmp_path / "breaks.py"
    # (_boom is defined as carrynet's own code: a failure in a plugin's code is the plugin's
    # error, exit 2, tests/test_plugin_identity.py)
    plugin.write_text(
        "import carrynet.cli.run as r\n"
        "ns = {'__name__': 'carrynet.cli.run'}\n"
        "exec(\"def _boom(*a, **k):\\n    raise KeyError('deep inside')\\n\", ns)\n"
        "r.resolve = ns['_boom']\n"
    )
    env = dict(os.environ, CARRYNET_LOG_DIR=str(tmp_path / "logs"))
    proc = subprocess.run(
        [sys.executable, "-m", "carrynet.cli", "run", "S0", "--plugin", str(plugin)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == 1
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("carrynet: internal error: KeyError: 'deep inside' (full log: ")
    assert len(list((tmp_path / "logs").iterdir())) == 1
