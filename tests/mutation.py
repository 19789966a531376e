"""The mutation check of the core modules with mutmut: each module is mutated in a copy of the
checkout (``src``, ``tests``, ``examples``, ``pyproject.toml`` under a temporary directory,
with its own ``[tool.mutmut]`` table), the tests that cover it run against every mutant, and
the kill rate is ``(killed + timeout) / (mutants - skipped - equivalent)`` (a mutant no test
reaches counts as surviving; the equivalent ones are listed in :data:`EQUIVALENT`).

    python -m tests.mutation            # the reduced form (what CI runs): net/channel.py
    python -m tests.mutation --full     # metrics.py, net/mac/*, net/sampling.py, net/channel.py
    python -m tests.mutation --module src/carrynet/net/sampling.py --keep /tmp/m   # one group,
    python -m tests.mutation --module src/carrynet/net/sampling.py --keep /tmp/m --rescore
    # kept in /tmp/m/<module> for ``mutmut results`` / ``mutmut show``, and scored again

``tests/test_mutation.py`` runs the reduced form (``CARRYNET_FULL=1``: the full form) and
fails below :data:`MIN_KILL_RATE`.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]
MIN_KILL_RATE = 0.85
#: each module (a glob under src/) and the tests that cover it
MODULES: dict[str, tuple[str, ...]] = {
    "src/carrynet/net/channel.py": ("tests/test_channel_mac.py", "tests/test_loss.py",
                                    "tests/test_mutation_kills.py"),
    "src/carrynet/metrics.py": ("tests/test_metrics_values.py", "tests/test_switch_metrics.py",
                                "tests/test_readings_metrics.py", "tests/test_rotation_jain.py",
                                "tests/test_mutation_kills.py", "tests/test_metrics_kills.py"),
    "src/carrynet/net/sampling.py": ("tests/test_sampling.py", "tests/test_sampling_kills.py"),
    "src/carrynet/net/mac/*.py": ("tests/test_channel_mac.py", "tests/test_negotiated.py",
                                  "tests/test_clock.py", "tests/test_aloha.py",
                                  "tests/test_mac_kills.py"),
}  # fmt: skip
REDUCED = ("src/carrynet/net/channel.py",)
#: tests left out of every mutation run: the first two assert that an episode runs compiled,
#: and the copy runs every episode in the plain loop (their "compiled equals reference" compares
#: the plain loop with itself there); the last two run the CLI in a child process, which the
#: plugin does not reach (a plugin's plain function is refused there as not ``@njit``)
DESELECT = (
    "tests/test_negotiated.py::test_compiled_equals_reference",
    "tests/test_clock.py::test_compiled_equals_reference_with_clock_error",
    "tests/test_aloha.py::test_runs_from_the_command_line_with_plugin",
    "tests/test_aloha.py::test_a_sweep_hands_the_plugin_to_its_worker_processes",
)
#: Equivalent mutants, excluded from the rate rather than counted as killed: (file under
#: ``src``, function, the line(s) it changes, what the mutant makes of them) -> why no test can
#: tell the mutant from the code (docs/report.md, "Checks", lists them).
EQUIVALENT: dict[tuple[str, str, str, str], str] = {
    ("carrynet/net/sampling.py", "align_period_s",
     "if k * slot_s > t_max_s + 1e-12:", "if k * slot_s >= t_max_s + 1e-12:"):
        "differs only where k slot - T_max is the 1e-12 s float tolerance to the last bit; "
        "the tolerance absorbs rounding, its own edge is no part of the rule",
    ("carrynet/net/sampling.py", "DelayAwareFFPI.check_config",
     "if k * slot > s.t_max_s + 1e-12:", "if k * slot >= s.t_max_s + 1e-12:"):
        "the same 1e-12 s tolerance edge as align_period_s",
    ("carrynet/net/sampling.py", "ffpi_update",
     "beta = c.beta_up if t_c > filt_s else c.beta_down",
     "beta = c.beta_up if t_c >= filt_s else c.beta_down"):
        "at T_c = T_prev either weight gives beta T_prev + (1 - beta) T_prev = T_prev (an "
        "ulp of rounding apart at most)",
    ("carrynet/net/mac/csma.py", "csma_transmit",
     "acc, dropped = access_nb(draws[:k], draws[k : 2 * k], c.p_busy, c.w0, c.max_stages,",
     "acc, dropped = access_nb(draws[:k], draws[k : 3 * k], c.p_busy, c.w0, c.max_stages,"):
        "access reads backoff_u[0 .. n_bo] only, the first n_bo + 1 columns of either slice",
    ("carrynet/net/mac/negotiated.py", "NegotiatedTdma.airtime_s",
     "n = np.where(ho.n_announce > 0, np.maximum(hi - lo, 0), 0)",
     "n = np.where(ho.n_announce >= 0, np.maximum(hi - lo, 0), 0)"):
        "where n_announce = 0, hi = min(k0, k_hi) <= k0 <= max(k0, k_lo) = lo: both give 0",
    ("carrynet/net/mac/negotiated.py", "failed_announcements",
     'return stream(seed, "mac.negotiation").negative_binomial(h, 1.0 - p, n_epochs).astype(float)',
     'return stream(seed, "mac.negotiation").negative_binomial(h, 1.0 - p, n_epochs).astype(None)'):
        "astype(None) is numpy's default dtype, float64: the same array",
    ("carrynet/net/mac/base.py", "packet_airtime_s",
     "return np.bincount(log.sender[sel], minlength=n_robots).astype(np.float64) * per_packet_s",
     "return np.bincount(log.sender[sel], minlength=n_robots).astype(None) * per_packet_s"):
        "astype(None) is numpy's default dtype, float64: the same array",
    ("carrynet/net/mac/negotiated.py", "handovers",
     "starts = np.flatnonzero(np.r_[True, leaders[1:] != leaders[:-1]])",
     "starts = np.flatnonzero(np.r_[False, leaders[1:] != leaders[:-1]])"):
        "the first tenure (epoch 0) is skipped by the loop anyway (acquired at 0, no "
        "announcement), and the zeros it starts from are that; the other tenures keep their "
        "(start, end) pairs",
    ("carrynet/net/mac/negotiated.py", "handovers",
     "for e, e_end in zip(starts, ends, strict=True):",
     "for e, e_end in zip(starts, ends, strict=None):"):
        "starts and ends always have the same length: strict never fires",
    ("carrynet/net/mac/negotiated.py", "handovers",
     "for e, e_end in zip(starts, ends, strict=True):", "for e, e_end in zip(starts, ends, ):"):
        "starts and ends always have the same length: strict never fires",
    ("carrynet/net/mac/negotiated.py", "handovers",
     "for e, e_end in zip(starts, ends, strict=True):",
     "for e, e_end in zip(starts, ends, strict=False):"):
        "starts and ends always have the same length: strict never fires",
    ("carrynet/net/mac/tdma.py", "clock_draws",
     'z = stream(cfg.seed, "mac.clock").standard_normal((2, cfg.n_robots))',
     'z = stream(cfg.seed, "mac.clock").standard_normal((3, cfg.n_robots))'):
        "a (3, N) draw starts with the same 2N numbers (row-major fill); only rows 0 and 1 "
        "are read",
}  # fmt: skip
#: mutmut's exit codes (``mutmut.stats.status_by_exit_code``)
_KILLED, _TIMEOUT, _SKIPPED, _NO_TESTS = {1, 3}, {36, 24, -24, 152, 255}, {34}, 33


#: A pytest plugin written into the copy: every episode runs in the plain reference loop, and
#: with ``NUMBA_DISABLE_JIT=1`` every ``@njit`` function is plain Python, so the mutants (which
#: mutmut reaches through trampolines that numba cannot compile) run as written (a test that
#: calls ``run_compiled`` gets the reference loop). A plain
#: function lacks the dispatcher's ``py_func`` (which the tests and ``checkpart`` read to reach
#: the Python form of an ``@njit`` function): the plugin's ``njit``, installed before anything
#: imports numba's, gives every function it decorates one, the function itself.
PLAIN_PLUGIN = """
import types

import numba

_njit = numba.njit


def _mark(fn):
    if isinstance(fn, types.FunctionType) and not hasattr(fn, "py_func"):
        fn.py_func = fn
    return fn


def _plain_njit(*args, **kwargs):
    if args and callable(args[0]):
        return _mark(_njit(*args, **kwargs))
    decorate = _njit(*args, **kwargs)
    return lambda fn: _mark(decorate(fn))


numba.njit = _plain_njit

import carrynet.net.episode as _ep  # noqa: E402
import carrynet.net.network as _net  # noqa: E402
import carrynet.net.reference as _ref  # noqa: E402

_ep.Episode.compiled = property(lambda self: False)
_net.run_compiled = _ref.run_reference
"""


def _copy_checkout(dst: Path) -> None:
    skip = shutil.ignore_patterns("__pycache__", "mutants", "*.egg-info")
    for name in ("src", "tests", "examples"):
        shutil.copytree(ROOT / name, dst / name, ignore=skip)
    shutil.copy(ROOT / "pyproject.toml", dst / "pyproject.toml")
    (dst / "tests" / "_mutation_plain.py").write_text(PLAIN_PLUGIN)


def undecorate_njit(path: Path) -> int:
    """Rewrite each top-level ``@njit(...)`` function of ``path`` as the plain ``def`` followed
    by ``name = njit(...)(name)`` (the same function, without the decorator syntax): mutmut
    mutates no decorated function, and the ``@njit`` functions are the core of the MACs and
    the controller. Returns how many it rewrote."""
    src = path.read_text()
    lines = src.splitlines(keepends=True)
    found = []
    for node in ast.parse(src).body:
        if isinstance(node, ast.FunctionDef) and len(node.decorator_list) == 1:
            dec = node.decorator_list[0]
            fn = dec.func if isinstance(dec, ast.Call) else dec
            if isinstance(fn, ast.Name) and fn.id == "njit":
                seg = ast.get_source_segment(src, dec)
                found.append((dec.lineno, node.lineno, node.end_lineno, seg, node.name))
    for dec_line, def_line, end_line, seg, name in reversed(found):
        lines[end_line:end_line] = [f"{name} = {seg}({name})\n"]
        del lines[dec_line - 1 : def_line - 1]
    path.write_text("".join(lines))
    return len(found)


def _config(module: str, tests: tuple[str, ...]) -> str:
    q = ", ".join(f'"{t}"' for t in tests if (ROOT / t).is_file())
    deselect = "".join(f', "--deselect", "{t}"' for t in DESELECT)
    return (
        "\n[tool.mutmut]\n"
        'source_paths = ["src"]\n'
        'also_copy = ["examples"]\n'
        f'only_mutate = ["{module}"]\n'
        f"pytest_add_cli_args_test_selection = [{q}]\n"
        'pytest_add_cli_args = ["-x", "-q", "-p", "no:cacheprovider", "-p", '
        f'"tests._mutation_plain"{deselect}]\n'
    )


def statuses(mutants_dir: Path) -> dict[str, dict[str, str]]:
    """Per mutated file (path under ``src``): mutant name -> ``killed``, ``timeout``,
    ``skipped``, ``survived``, ``no tests`` (no test reaches it) or ``not run``, from mutmut's
    ``.meta`` files."""
    out = {}
    for meta in sorted(mutants_dir.rglob("*.py.meta")):
        codes = json.loads(meta.read_text()).get("exit_code_by_key", {})
        if codes:
            path = str(meta.relative_to(mutants_dir)).removesuffix(".meta")
            out[path] = {key: _status(code) for key, code in codes.items()}
    return out


def _status(code: int | None) -> str:
    if code is None:
        return "not run"
    if code in _KILLED or code in _TIMEOUT or code in _SKIPPED:
        return "killed" if code in _KILLED else "timeout" if code in _TIMEOUT else "skipped"
    return "no tests" if code == _NO_TESTS else "survived"


_DIFFS = """
import json, sys
from mutmut.mutation.diff_apply import get_diff_for_mutant
print(json.dumps({k: get_diff_for_mutant(k) for k in sys.argv[1:]}))
"""


def changed_lines(diff: str) -> tuple[str, str]:
    """The lines a mutant's unified diff removes and adds, each stripped, joined by newlines."""
    rows = [r for r in diff.splitlines() if r[:3] not in ("---", "+++")]
    return ("\n".join(r[1:].strip() for r in rows if r.startswith("-")),
            "\n".join(r[1:].strip() for r in rows if r.startswith("+")))  # fmt: skip


def mutant_function(key: str) -> str:
    """``pkg.mod.x_fn__mutmut_3`` -> ``fn``; ``pkg.mod.xǁClsǁmeth__mutmut_3`` -> ``Cls.meth``."""
    name = key.rsplit("__mutmut_", 1)[0].rsplit(".", 1)[1]
    return name[2:] if name.startswith("x_") else ".".join(name.split("ǁ")[1:])


def equivalent(work: Path, env: dict[str, str], survivors: list[str]) -> dict[str, str]:
    """Which of the ``survivors`` (mutant names) are listed in :data:`EQUIVALENT`: name ->
    the reason. Matched by what the mutant changes (file, function, line before and after),
    not by its number, so that an edit elsewhere in the module does not move the list."""
    if not survivors:
        return {}
    proc = subprocess.run([sys.executable, "-c", _DIFFS, *survivors], cwd=work, env=env,
                          capture_output=True, text=True, check=True)  # fmt: skip
    out = {}
    for key, diff in json.loads(proc.stdout).items():
        path = diff.splitlines()[0].removeprefix("--- ").removeprefix("src/")
        why = EQUIVALENT.get((path, mutant_function(key), *changed_lines(diff)))
        if why is not None:
            out[key] = why
    return out


def counts(by_key: dict[str, str], equivalent_keys: set[str]) -> dict[str, int]:
    """The counts of one file: each status, ``equivalent`` (survivors excluded as listed in
    :data:`EQUIVALENT`) and ``total``."""
    c = Counter("equivalent" if k in equivalent_keys else v for k, v in by_key.items())
    c["total"] = len(by_key)
    return dict(c)


def rate(c: dict[str, int]) -> float:
    """``(killed + timeout) / (mutants - skipped - equivalent)``."""
    tested = c["total"] - c.get("skipped", 0) - c.get("equivalent", 0)
    return (c.get("killed", 0) + c.get("timeout", 0)) / tested if tested else float("nan")


class Result(NamedTuple):
    """``counts``: per mutated file, the counts of :func:`counts`; ``excluded``: the
    equivalent mutants left out of the rate, name -> the reason (:data:`EQUIVALENT`)."""

    counts: dict[str, dict[str, int]]
    excluded: dict[str, str]


def check(
    modules: tuple[str, ...], timeout_s: float = 7200.0, keep: Path | None = None,
    rescore: bool = False,
) -> Result:  # fmt: skip
    """Run mutmut on each of ``modules`` (keys of :data:`MODULES`) and score it. ``keep``: run
    in ``keep/<module>`` and leave it there (for ``mutmut results`` and ``mutmut show``);
    ``rescore``: score the runs already kept there again, without running mutmut."""
    out = Result({}, {})
    for module in modules:
        with tempfile.TemporaryDirectory(prefix="carrynet-mutation-") as tmp:
            work = Path(tmp)
            if keep is not None:
                work = keep / module.removeprefix("src/").replace("/", "_").replace("*", "all")
            env = {**os.environ, "PYTHONPATH": f"{work}{os.pathsep}{work / 'src'}",
                   "NUMBA_DISABLE_JIT": "1"}  # fmt: skip
            log = ""
            if not (rescore and keep is not None):
                shutil.rmtree(work, ignore_errors=True)
                work.mkdir(parents=True, exist_ok=True)
                _copy_checkout(work)
                for path in work.glob(module):
                    undecorate_njit(path)
                with open(work / "pyproject.toml", "a") as f:
                    f.write(_config(module, MODULES[module]))
                proc = subprocess.run([sys.executable, "-m", "mutmut", "run"], cwd=work,
                                      env=env, capture_output=True, text=True,
                                      timeout=timeout_s)  # fmt: skip
                log = proc.stdout[-2000:] + proc.stderr[-2000:]
            found = statuses(work / "mutants")
            unrun = sum(v == "not run" for by_key in found.values() for v in by_key.values())
            if unrun or not found:
                raise RuntimeError(f"mutmut ran {unrun} mutants of {module} not at all, or found "
                                   f"none (did its test run fail?): {log}")  # fmt: skip
            for path, by_key in found.items():
                equiv = equivalent(work, env, [k for k, v in by_key.items() if v == "survived"])
                out.excluded.update(equiv)
                out.counts[path] = counts(by_key, set(equiv))
    return out


def table(results: dict[str, dict[str, int]]) -> str:
    """One row per file: mutants, killed (timeouts included), survived, reached by no test,
    equivalent (excluded) and the kill rate."""
    head = ("module", "mutants", "killed", "survived", "no tests", "equiv.", "rate")
    lines = ["{:36s} {:>7s} {:>6s} {:>8s} {:>8s} {:>6s} {:>6s}".format(*head)]
    for path, c in results.items():
        lines.append(f"{path:36s} {c['total']:7d} {c.get('killed', 0) + c.get('timeout', 0):6d} "
                     f"{c.get('survived', 0):8d} {c.get('no tests', 0):8d} "
                     f"{c.get('equivalent', 0):6d} {rate(c):6.1%}")  # fmt: skip
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description="mutation check of carrynet's core modules")
    ap.add_argument("--full", action="store_true", help="every core module (long)")
    ap.add_argument("--module", action="append", choices=list(MODULES), default=[])
    ap.add_argument("--keep", type=Path, help="run in and keep DIR/<module> (inspect survivors)")
    ap.add_argument("--rescore", action="store_true", help="score the runs kept in --keep again")
    a = ap.parse_args()
    modules = tuple(a.module) or (tuple(MODULES) if a.full else REDUCED)
    res = check(modules, keep=a.keep, rescore=a.rescore)
    print(table(res.counts))
    for key, why in sorted(res.excluded.items()):
        print(f"equivalent: {key}: {why}")
    low = [p for p, c in res.counts.items() if rate(c) < MIN_KILL_RATE]
    raise SystemExit(1 if low else 0)


if __name__ == "__main__":
    main()
