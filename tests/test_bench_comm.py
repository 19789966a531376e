"""``bench/comm.py --plugin FILE --mac NAME`` times a user's MAC against the built-in TDMA (two
episodes here: the rows are printed, the speed is not asserted), and refuses a MAC that is not
registered in one line, exit 2."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench" / "comm.py"


def _run(*args, cwd):
    return subprocess.run([sys.executable, str(BENCH), "--episodes", "2", *args],
                          capture_output=True, text=True, timeout=600, cwd=cwd)  # fmt: skip


def test_times_a_user_mac_from_a_plugin_file(tmp_path):
    # a plugin of its own: the example's slotted ALOHA registered under another name
    src = (ROOT / "examples" / "slotted_aloha.py").read_text()
    plugin = tmp_path / "my_mac.py"
    plugin.write_text(src.replace('register_mac("slotted_aloha"', 'register_mac("my_aloha"'))
    assert 'register_mac("my_aloha"' in plugin.read_text()
    proc = _run("--plugin", str(plugin), "--mac", "my_aloha", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "S0 with the user MAC my_aloha" in proc.stdout
    assert "user MAC / built-in TDMA:" in proc.stdout


def test_an_unknown_mac_is_one_line_exit_2(tmp_path):
    proc = _run("--mac", "no_such_mac", cwd=tmp_path)
    assert proc.returncode == 2
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and "--mac no_such_mac: not a registered MAC" in err[0]
    assert "tdma" in err[0]
