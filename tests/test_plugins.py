"""Plugins: a module or a file named with ``--plugin``, and the ``carrynet.plugins`` entry
points of installed packages; every failure is one line naming the plugin."""

import importlib.metadata
import sys

import pytest

from carrynet import plugins
from carrynet.errors import ConfigError
from carrynet.parts import registry


def test_file_plugin_loads_once(tmp_path):
    path = tmp_path / "myparts.py"
    path.write_text(
        "from carrynet.net.leadership import register_leadership\n"
        "COUNT = globals().get('COUNT', 0) + 1\n"
        "@register_leadership('test_last_robot')\n"
        "def last(n_epochs, n_robots, cfg, rng):\n"
        "    import numpy as np\n"
        "    return np.full(n_epochs, n_robots - 1)\n"
    )
    a = plugins.load_plugin(str(path))
    b = plugins.load_plugin(str(path))
    assert a is b and a.COUNT == 1  # idempotent: the workers may be handed it again
    assert "test_last_robot" in registry("leadership")


def test_module_plugin(tmp_path, monkeypatch):
    (tmp_path / "pkg_parts.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert plugins.load_plugin("pkg_parts").X == 1


@pytest.mark.parametrize(
    "spec, message",
    [
        ("no/such/file.py", "--plugin no/such/file.py: no such file"),
        ("no_such_module_xyz", "--plugin no_such_module_xyz: No module named 'no_such_module_xyz'"),
    ],
)
def test_missing_plugins_are_one_line_errors(spec, message):
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        plugins.load_plugin(spec)


def test_a_plugin_that_raises_is_one_line(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("raise RuntimeError('boom')\n")
    before = set(sys.modules)
    with pytest.raises(ConfigError, match=r"loading failed: RuntimeError: boom"):
        plugins.load_plugin(str(bad))
    # the half-imported module is not left behind in sys.modules
    assert set(sys.modules) - before == set()


def test_entry_points_are_loaded_and_called(monkeypatch, tmp_path):
    (tmp_path / "ep_parts.py").write_text("CALLS = []\ndef setup():\n    CALLS.append(1)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    # the process's record of loaded plugins is restored afterwards: an entry point left in it
    # would be bound into every later study of this test process
    monkeypatch.setattr(plugins, "_LOADED", dict(plugins._LOADED))
    ep = importlib.metadata.EntryPoint("mine", "ep_parts:setup", plugins.ENTRY_POINT_GROUP)

    def fake(group=None):
        return [ep] if group == plugins.ENTRY_POINT_GROUP else []

    monkeypatch.setattr(importlib.metadata, "entry_points", fake)
    assert plugins.load_entry_points() == ["mine"]
    import ep_parts

    assert ep_parts.CALLS == [1]
    broken = importlib.metadata.EntryPoint("broken", "ep_parts:nothing", plugins.ENTRY_POINT_GROUP)
    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group=None: [broken])
    with pytest.raises(ConfigError, match="entry point broken"):
        plugins.load_entry_points()
