"""The mutation check of the core modules with mutmut: each module is mutated in a copy of the
checkout (``src``, ``tests``, ``examples``, ``pyproject.toml`` under a temporary directory,
with its own ``[tool.mutmut]`` table), the tests that cover it run against every mutant, and
the kill rate is ``(killed + timeout) / (mutants - skipped)`` (a mutant no test reaches counts
as surviving).

    python -m tests.mutation            # the reduced form (what CI runs): net/channel.py
    python -m tests.mutation --full     # metrics.py, net/mac/*, net/sampling.py, net/channel.py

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

ROOT = Path(__file__).resolve().parents[1]
MIN_KILL_RATE = 0.85
#: each module (a glob under src/) and the tests that cover it
MODULES: dict[str, tuple[str, ...]] = {
    "src/carrynet/net/channel.py": ("tests/test_channel_mac.py", "tests/test_loss.py",
                                    "tests/test_mutation_kills.py"),
    "src/carrynet/metrics.py": ("tests/test_metrics_values.py", "tests/test_switch_metrics.py",
                                "tests/test_readings_metrics.py", "tests/test_rotation_jain.py",
                                "tests/test_mutation_kills.py"),
    "src/carrynet/net/sampling.py": ("tests/test_sampling.py", "tests/test_sampling_kills.py"),
    "src/carrynet/net/mac/*.py": ("tests/test_channel_mac.py", "tests/test_negotiated.py",
                                  "tests/test_clock.py", "tests/test_aloha.py",
                                  "tests/test_mac_kills.py"),
}  # fmt: skip
REDUCED = ("src/carrynet/net/channel.py",)
#: tests left out of every mutation run: they assert that an episode runs compiled, and the
#: copy runs every episode in the plain loop (its "compiled equals reference" compares the plain
#: loop with itself there)
DESELECT = ("tests/test_negotiated.py::test_compiled_equals_reference",
            "tests/test_clock.py::test_compiled_equals_reference_with_clock_error")  # fmt: skip
#: mutmut's exit codes (``mutmut.stats.status_by_exit_code``)
_KILLED, _TIMEOUT, _SKIPPED = {1, 3}, {36, 24, -24, 152, 255}, {34}


#: A pytest plugin written into the copy: every episode runs in the plain reference loop, and
#: with ``NUMBA_DISABLE_JIT=1`` every ``@njit`` function is plain Python, so the mutants (which
#: mutmut reaches through trampolines that numba cannot compile) run as written. A plain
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

_ep.Episode.compiled = property(lambda self: False)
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


def kill_rates(mutants_dir: Path) -> dict[str, dict[str, int]]:
    """Per mutated file: counts of killed, survived (or untested), timeout, skipped, total,
    from mutmut's ``.meta`` files."""
    out = {}
    for meta in sorted(mutants_dir.rglob("*.py.meta")):
        codes = json.loads(meta.read_text()).get("exit_code_by_key", {})
        if not codes:
            continue
        c = Counter()
        for code in codes.values():
            c["not run" if code is None else "killed" if code in _KILLED
              else "timeout" if code in _TIMEOUT else "skipped" if code in _SKIPPED
              else "not killed"] += 1  # fmt: skip
        c["total"] = len(codes)
        out[str(meta.relative_to(mutants_dir)).removesuffix(".meta")] = dict(c)
    return out


def rate(c: dict[str, int]) -> float:
    tested = c["total"] - c.get("skipped", 0)
    return (c.get("killed", 0) + c.get("timeout", 0)) / tested if tested else float("nan")


def check(
    modules: tuple[str, ...], timeout_s: float = 3600.0, keep: Path | None = None
) -> dict[str, dict[str, int]]:
    """Run mutmut on each of ``modules`` (keys of :data:`MODULES`); the counts per file.
    ``keep``: run in ``keep/<module>`` and leave it there (for ``mutmut results``/``show``)."""
    results: dict[str, dict[str, int]] = {}
    for module in modules:
        with tempfile.TemporaryDirectory(prefix="carrynet-mutation-") as tmp:
            work = Path(tmp)
            if keep is not None:
                work = keep / module.removeprefix("src/").replace("/", "_").replace("*", "all")
                shutil.rmtree(work, ignore_errors=True)
                work.mkdir(parents=True)
            _copy_checkout(work)
            for path in work.glob(module):
                undecorate_njit(path)
            with open(work / "pyproject.toml", "a") as f:
                f.write(_config(module, MODULES[module]))
            env = {**os.environ, "PYTHONPATH": f"{work}{os.pathsep}{work / 'src'}",
                   "NUMBA_DISABLE_JIT": "1"}  # fmt: skip
            proc = subprocess.run([sys.executable, "-m", "mutmut", "run"], cwd=work, env=env,
                                  capture_output=True, text=True, timeout=timeout_s)  # fmt: skip
            found = kill_rates(work / "mutants")
            unrun = sum(c.get("not run", 0) for c in found.values())
            if unrun:
                raise RuntimeError(f"mutmut ran {unrun} mutants of {module} not at all (its "
                                   f"test run failed?): {proc.stdout[-2000:]}"
                                   f"{proc.stderr[-2000:]}")  # fmt: skip
            if not found:
                raise RuntimeError(f"mutmut found no mutants of {module}: {proc.stdout[-2000:]}"
                                   f"{proc.stderr[-2000:]}")  # fmt: skip
            results.update(found)
    return results


def table(results: dict[str, dict[str, int]]) -> str:
    lines = [f"{'module':40s} {'mutants':>8s} {'killed':>7s} {'not killed':>10s} {'rate':>6s}"]
    for path, c in results.items():
        lines.append(f"{path:40s} {c['total']:8d} {c.get('killed', 0) + c.get('timeout', 0):7d} "
                     f"{c.get('not killed', 0):10d} {rate(c):6.1%}")  # fmt: skip
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description="mutation check of carrynet's core modules")
    ap.add_argument("--full", action="store_true", help="every core module (long)")
    ap.add_argument("--module", action="append", choices=list(MODULES), default=[])
    ap.add_argument("--keep", type=Path, help="run in and keep DIR/<module> (inspect survivors)")
    a = ap.parse_args()
    modules = tuple(a.module) or (tuple(MODULES) if a.full else REDUCED)
    res = check(modules, keep=a.keep)
    print(table(res))
    low = [p for p, c in res.items() if rate(c) < MIN_KILL_RATE]
    raise SystemExit(1 if low else 0)


if __name__ == "__main__":
    main()
