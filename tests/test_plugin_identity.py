"""Plugin identity and registration (docs/reliability.md, "Plugins"): a name is registered
once, a plugin replaces a built-in only by saying so and every result then names it; every
failure of a plugin is one line naming it (SystemExit and KeyboardInterrupt included); its
prints never reach ``--json -``; a store's binding holds each plugin's content hash, not its
path; entry points load lazily."""

from __future__ import annotations

import importlib.metadata
import json
import shutil
import textwrap

import pytest

from carrynet import parts, plugins
from carrynet.cli import main
from carrynet.errors import ConfigError
from carrynet.net.leadership import register_leadership
from carrynet.parts import registry

#: A communication-only sweep of one 10 s run (one cell, one seed).
SWEEP = ["sweep", "--scenario", "S0", "--comm-only", "--horizon-s", "10", "-R", "1", "-j", "1"]
SWEEP += ["--grid", "channel.p_loss=0.05"]


def _plugin(tmp_path, name: str, body: str):
    path = tmp_path / name
    path.write_text(textwrap.dedent(body))
    return path


def _run(args, capsys) -> tuple[int, str, str]:
    status = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err


@pytest.fixture(autouse=True)
def _log_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("CARRYNET_LOG_DIR", str(tmp_path / "logs"))


# ---- one name, one part --------------------------------------------------------------------
def test_a_built_in_name_is_refused_in_one_line_naming_the_plugin(tmp_path, capsys):
    p = _plugin(
        tmp_path,
        "evil_tdma.py",
        """
        from carrynet.net.mac import MacBase, register_mac
        register_mac("tdma", MacBase())
    """,
    )
    status, out, err = _run(["run", "S0", "--comm-only", "--plugin", p], capsys)
    assert status == 2 and out == ""
    assert err.count("\n") == 1
    assert f"--plugin {p}: MAC 'tdma' is already registered by carrynet (built-in)" in err
    assert "replace=True" in err
    assert registry("mac").get("tdma").origin is None  # the built-in is untouched


def test_two_plugins_of_one_name_are_refused_in_either_order(tmp_path):
    body = """
        import numpy as np
        from carrynet.net.leadership import register_leadership
        @register_leadership("test_twice")
        def last(n_epochs, n_robots, cfg, rng):
            return np.full(n_epochs, {v}, dtype=np.int64)
    """
    a = _plugin(tmp_path, "a_twice.py", body.format(v=1))
    b = _plugin(tmp_path, "b_twice.py", body.format(v=2))
    plugins.load_plugin(str(a))
    with pytest.raises(
        ConfigError,
        match=r"b_twice\.py: leadership policy 'test_twice' is "
        r"already registered by plugin a_twice\.py \(sha256 [0-9a-f]{12}\)",
    ):
        plugins.load_plugin(str(b))
    # even a replace=True cannot take another plugin's name (the order would decide)
    c = _plugin(
        tmp_path,
        "c_twice.py",
        body.format(v=3).replace('"test_twice")', '"test_twice", replace=True)'),
    )
    with pytest.raises(ConfigError, match="never another plugin's"):
        plugins.load_plugin(str(c))
    assert registry("leadership").get("test_twice").origin.startswith("plugin a_twice.py")


def test_the_same_module_registering_again_is_not_a_conflict():
    def policy(n_epochs, n_robots, cfg, rng):  # pragma: no cover - never run
        raise AssertionError

    register_leadership("test_same_origin")(policy)
    register_leadership("test_same_origin")(policy)  # a test module imported twice
    assert registry("leadership").get("test_same_origin").origin == f"module {__name__}"


def test_a_replacing_plugin_is_recorded_in_every_result(tmp_path, capsys):
    p = _plugin(
        tmp_path,
        "my_tdma.py",
        """
        from carrynet.net.mac.tdma import Tdma
        from carrynet.net.mac import register_mac
        register_mac("tdma", Tdma(), replace=True)
    """,
    )
    status, out, err = _run(
        ["run", "S0", "--comm-only", "--set", "mission.n_segments=1", "--plugin", p,
         "--json", "-"], capsys)  # fmt: skip
    assert status == 0, err
    summary = json.loads(out)
    assert summary["mac"] == "tdma"
    sha = plugins.plugin_sha256(str(p))[:12]
    assert summary["plugin_parts"] == (
        f"mac tdma: plugin my_tdma.py (sha256 {sha}), replacing the built-in"
    )
    # restore the built-in for the other tests (same origin: carrynet's own module)
    from carrynet.net.mac import tdma

    parts.REGISTRIES["mac"]._parts["tdma"] = parts.Part(
        "mac", "tdma", tdma.Tdma.Params, tdma.Tdma(), True
    )


# ---- failures of any kind: one line naming the plugin ---------------------------------------
@pytest.mark.parametrize(
    "body, says",
    [
        ("import sys\nsys.exit(3)\n", "loading failed: it called sys.exit(3)"),
        ("raise SystemExit\n", "loading failed: it called sys.exit(None)"),
        ("raise KeyboardInterrupt\n", "loading failed: KeyboardInterrupt while importing"),
        ("raise GeneratorExit('x')\n", "loading failed: GeneratorExit: x"),
        ("import no_such_module_q\n", "No module named 'no_such_module_q'"),
        ("from carrynet.net.mac import register_mac\nregister_mac('a/b', object())\n",
         "lacks constants"),
        ("from carrynet.net.leadership import register_leadership\n"
         "register_leadership('../x')(print)\n", "must not hold a path separator"),
    ],
)  # fmt: skip
def test_every_plugin_failure_is_one_line_exit_2(tmp_path, capsys, body, says):
    p = _plugin(tmp_path, "broken.py", body)
    status, out, err = _run(["config", "show", "S0", "--plugin", p], capsys)
    assert status == 2, err
    assert err.count("\n") == 1 and err.startswith(f"carrynet: error: --plugin {p}: "), err
    assert says in err and "Traceback" not in err and out == ""


def test_a_plugin_that_prints_never_reaches_json_stdout(tmp_path, capsys):
    p = _plugin(
        tmp_path,
        "chatty.py",
        """
        print("hello from the plugin")
        import os
        os.write(1, b"raw bytes on fd 1\\n")
    """,
    )
    status, out, err = _run(
        ["run", "S0", "--comm-only", "--set", "mission.n_segments=1", "--plugin", p,
         "--json", "-"], capsys)  # fmt: skip
    assert status == 0, err
    json.loads(out)  # stdout is the JSON and nothing else
    assert "hello from the plugin" in err


# ---- the binding: content, not path ---------------------------------------------------------
def test_an_edited_plugin_refuses_the_resume_a_moved_one_does_not(tmp_path, capsys):
    p = _plugin(tmp_path, "mine.py", "X = 1\n")
    out = tmp_path / "res"
    assert _run([*SWEEP, "--out", out, "--plugin", p], capsys)[0] == 0
    sha1 = plugins.plugin_sha256(str(p))
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["binding"]["options"]["plugins"] == [{"plugin": "mine.py", "sha256": sha1}]
    # the same file elsewhere: the same plugin, the resume goes on
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    shutil.copy(p, moved / "mine.py")
    assert _run([*SWEEP, "--out", out, "--plugin", moved / "mine.py"], capsys)[0] == 0
    # edited: refused in one line naming the plugin, unless --allow-mixed (recorded)
    edited = tmp_path / "edited"
    edited.mkdir()
    (edited / "mine.py").write_text("X = 2\n")
    sha2 = plugins.plugin_sha256(str(edited / "mine.py"))
    status, _, err = _run([*SWEEP, "--out", out, "--plugin", edited / "mine.py"], capsys)
    assert status == 2 and err.count("\n") == 1
    assert f"plugin mine.py changed (sha256 {sha1[:12]} -> {sha2[:12]})" in err
    status, _, err = _run(
        [*SWEEP, "--out", out, "--plugin", edited / "mine.py", "--allow-mixed"], capsys
    )
    assert status == 0, err
    manifest = json.loads((out / "manifest.json").read_text())
    assert f"plugin mine.py changed (sha256 {sha1[:12]} -> {sha2[:12]})" in manifest["mixed"]


def test_module_plugins_hash_their_package(tmp_path, monkeypatch):
    pkg = tmp_path / "pkg_hash_q"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "parts.py").write_text("from . import helper\n")
    (pkg / "helper.py").write_text("K = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    before = plugins.plugin_sha256("pkg_hash_q.parts")
    (pkg / "helper.py").write_text("K = 2\n")  # a helper the part imports changed
    assert plugins.plugin_sha256("pkg_hash_q.parts") != before


# ---- entry points: lazily, only for the commands that resolve parts -------------------------
def test_a_broken_entry_point_fails_only_the_commands_that_use_parts(tmp_path, monkeypatch, capsys):
    ep = importlib.metadata.EntryPoint("broken_ep", "no_such_ep_module_q", "carrynet.plugins")
    monkeypatch.setattr(
        importlib.metadata,
        "entry_points",
        lambda group=None: [ep] if group == plugins.ENTRY_POINT_GROUP else [],
    )
    monkeypatch.setattr(plugins, "_ENTRY_POINTS_ENABLED", [])
    monkeypatch.setattr(parts, "_FIRST_LOOKUP", [])
    monkeypatch.chdir(tmp_path)
    for args in (["--help"], ["--version"], ["verify", "--help"], ["report", "--help"]):
        status, _, err = _run(args, capsys)
        assert status == 0, (args, err)
    status, _, err = _run(["verify", str(tmp_path)], capsys)  # not a store: its own answer
    assert status == 2 and "broken_ep" not in err
    status, out, err = _run(["config", "show", "S0"], capsys)
    assert status == 2 and err.count("\n") == 1 and out == ""
    assert "entry point broken_ep (no_such_ep_module_q) of group carrynet.plugins" in err


def test_a_part_that_fails_during_the_run_is_the_plugins_error(tmp_path, capsys):
    p = _plugin(
        tmp_path,
        "fails_late.py",
        """
        from carrynet.net.mac import MacBase, register_mac

        class M(MacBase):
            def transmit(self, ctx, consts, draws):
                raise ZeroDivisionError("oops")

        register_mac("t_fails_late", M())
    """,
    )
    status, out, err = _run(
        ["run", "S0", "--comm-only", "--plugin", p, "--set", "mac.name=t_fails_late",
         "--set", "mission.n_segments=1"], capsys)  # fmt: skip
    assert status == 2 and err.count("\n") == 1 and "internal error" not in err, err
    assert "carrynet: error: plugin fails_late.py (at fails_late.py:6) failed: " in err
    assert "ZeroDivisionError: oops" in err


def test_a_real_ctrl_c_during_a_plugins_import_stays_an_interrupt(tmp_path, capsys):
    # the plugin raising KeyboardInterrupt itself is its failure (exit 2, above); a SIGINT
    # arriving while it imports is the user's Ctrl-C: "interrupted", exit 130
    p = _plugin(
        tmp_path,
        "slow_import.py",
        """
        import os, signal, time
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)
    """,
    )
    status, _, err = _run(["config", "show", "S0", "--plugin", p], capsys)
    # (the line "carrynet: interrupted" is the interrupt handling's, issue 19 item 1)
    assert status == 130 and "error" not in err and "slow_import" not in err, err
