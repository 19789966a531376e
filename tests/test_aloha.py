"""The slotted-ALOHA example (``examples/slotted_aloha.py``): a complete user MAC, compiled the
documented way. It must give the textbook figures, agree packet for packet with its plain
Python form in the reference loop, and run from the command line with ``--plugin``."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import carrynet
from carrynet.net.episode import prepare
from carrynet.net.network import simulate_network
from carrynet.plugins import load_plugin
from carrynet.profiles import Phase

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "slotted_aloha.py"
aloha = load_plugin(str(EXAMPLE))


class _PlainAloha(aloha.SlottedAloha):
    """The same MAC written again, independently, in plain Python from the rule the example
    states (the attempt in the k-th slot from the next boundary; erased when any other robot
    draws below p); no compiled form, so the registry sends it to the reference loop. It shares
    only the draws with the example, not its code."""

    compiled = None

    def transmit(self, ctx, consts, draws):
        k = int(draws[0])
        if k > consts.max_slots:  # gave up: never on the air
            return math.nan, math.nan, 0.0, aloha.DROPPED
        whole, rest = divmod(int(ctx.t_ns), int(ctx.slot_ns))
        boundary_ns = (whole + (1 if rest else 0)) * int(ctx.slot_ns)
        tx_ns = boundary_ns + (k - 1) * int(ctx.slot_ns)
        others = [float(u) for u in draws[1 : int(ctx.n_robots)]]
        status = aloha.ERASED if any(u < consts.p for u in others) else aloha.DELIVERED
        return tx_ns / 1e9, (tx_ns - int(ctx.t_ns)) / 1e9, 0.0, status


carrynet.net.mac.register_mac("test_plain_aloha", _PlainAloha())


def _cfg(p, n, seed=0, mac="slotted_aloha"):
    ov = {"mac.name": mac, "mac.params.p": p, "channel.p_loss": 0.0}
    cfg = carrynet.scenario_config("S0", n_robots=n, seed=seed, overrides=ov)
    return cfg.with_phases([Phase(0.0, 0.0, 0.0, 0.001, 0.0)])  # the MAC is the only loss


@pytest.mark.parametrize("p, n", [(0.3, 4), (0.1, 8), (0.5, 2)])
def test_textbook_success_and_geometric_access(p, n):
    slots, erased = [], []
    for seed in range(3):
        log = simulate_network(_cfg(p, n, seed))
        first = np.ceil(log.gen_time_s / 0.004 - 1e-9) * 0.004
        slots.append(np.rint((log.tx_time_s - first) / 0.004) + 1)
        erased.append(log.status == 1)
    k, lost = np.concatenate(slots), np.concatenate(erased)
    m = k.size  # about 3 x 3,334 packets
    # per-attempt success (1-p)^(N-1): binomial standard error sqrt(q (1-q) / m)
    q = (1 - p) ** (n - 1)
    assert abs((1 - lost.mean()) - q) < 4 * np.sqrt(q * (1 - q) / m)
    # attempt slot: geometric, mean 1/p, variance (1-p)/p^2
    assert abs(k.mean() - 1 / p) < 4 * np.sqrt((1 - p) / p**2 / m)
    assert k.min() == 1


def test_compiled_equals_plain_reference():
    # the compiled example against the MAC written again in plain Python (_PlainAloha)
    fast = simulate_network(_cfg(0.3, 4, seed=5))
    assert prepare(_cfg(0.3, 4, mac="test_plain_aloha")).compiled is False
    plain = simulate_network(_cfg(0.3, 4, seed=5, mac="test_plain_aloha"))
    for f in ("gen_time_s", "sender", "status", "ts_s"):
        np.testing.assert_array_equal(getattr(fast, f), getattr(plain, f), err_msg=f)
    # the times in seconds: ns * 1e-9 there, ns / 1e9 here, so equal to the last bit or two
    for f in ("tx_time_s", "delay_s", "dhat_s"):
        np.testing.assert_allclose(getattr(fast, f), getattr(plain, f), rtol=0, atol=1e-12,
                                   err_msg=f)  # fmt: skip


def test_airtime_is_one_slot_per_attempt():
    res = carrynet.run(_cfg(0.3, 4), comm_only=True)
    # every packet is attempted once (none dropped with max_slots = 10,000): 4 ms each
    assert res.summary["packets_dropped"] == 0
    assert res.summary["airtime_s"][0] == pytest.approx(0.004 * res.summary["packets_attempted"])


def test_bad_parameter_names_the_part():
    with pytest.raises(carrynet.errors.ConfigError, match=r"mac.params.p=1.5 is out of range "
                       r"\(MAC 'slotted_aloha'\): allowed \(0.0, 1.0\]"):  # fmt: skip
        _cfg(1.5, 4)


def test_runs_from_the_command_line_with_plugin(tmp_path):
    out = tmp_path / "a.json"
    cmd = [sys.executable, "-m", "carrynet.cli", "run", "S0", "--plugin", str(EXAMPLE),
           "--set", "mac.name=slotted_aloha", "--set", "mac.params.p=0.3", "--comm-only",
           "--json", str(out)]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    s = json.loads(out.read_text())
    assert s["mac"] == "slotted_aloha" and s["packets_attempted"] > 3000
    # without the plugin the name is unknown: one line, exit status 2
    proc = subprocess.run([c for c in cmd if c not in ("--plugin", str(EXAMPLE))],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 2
    assert "mac.name='slotted_aloha' is not a registered MAC" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_a_sweep_hands_the_plugin_to_its_worker_processes(tmp_path):
    # each worker loads the plugin itself before its runs (needed where workers do not fork
    # from this process: spawn, forkserver, dask workers), and the manifest records it
    out = tmp_path / "sw"
    cmd = [
        sys.executable,
        "-m",
        "carrynet.cli",
        "sweep",
        "--scenario",
        "S0",
        "--plugin",
        str(EXAMPLE),
        "--set",
        "mac.name=slotted_aloha",
        "--grid",
        "mac.params.p=0.2,0.4",
        "--comm-only",
        "--horizon-s",
        "10",
        "--seeds",
        "2",
        "--jobs",
        "2",
        "--out",
        str(out),
    ]
    # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    import pandas as pd

    runs = pd.read_parquet(out / "runs.parquet")
    assert (runs["status"] == "ok").all() and len(runs) == 4
    assert set(runs["cfg.mac.params.p"]) == {0.2, 0.4}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["plugins"] == [str(EXAMPLE)]
