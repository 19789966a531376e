"""A dangling symbolic link as an output path is refused up front; a path with control
characters is shown escaped, so the message stays one line and cannot drive the terminal."""

from __future__ import annotations

import pytest

from carrynet.cli import main
from carrynet.store.paths import shown


def test_shown_escapes_control_characters():
    assert shown("results/a") == "results/a"
    assert shown("a\nb") == "a\\nb"
    assert shown("x\x1b[31my") == "x\\x1b[31my"
    assert shown("l\u2028s") == "l\\u2028s"
    assert shown(b"r\xff".decode("utf-8", "surrogateescape")) == "r\\xff"  # not UTF-8
    assert shown("é ü 日本") == "é ü 日本"  # printable text stays as it is


@pytest.mark.parametrize(
    "args",
    [
        ["sweep", "--scenario", "S0", "--grid", "channel.p_loss=0.1", "--out", "dl"],
        ["reproduce", "--out", "dl"],
        ["render", "S0", "--out", "dl"],
        ["run", "S0", "--comm-only", "--json", "dl"],
        ["sweep", "--scenario", "S0", "--grid", "channel.p_loss=0.1", "--out", "dl/sub"],
    ],
)
def test_a_dangling_link_as_output_is_refused_up_front(tmp_path, monkeypatch, capsys, args):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "dl").symlink_to(tmp_path / "gone")
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dl is a dangling symbolic link" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dl"]  # nothing written


def test_a_path_with_control_characters_is_shown_escaped(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "S0", "--comm-only", "--json", "no\x1b[2J\ndir/x.json"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "\x1b" not in err
    assert "no\\x1b[2J\\ndir" in err
