"""Every script in examples/ runs as it is (each in its own interpreter: they register
policies by name), and what it prints is checked against what its model implies (hand-derived
bounds below), so an example that runs on broken code fails here."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).parent.parent / "examples").glob("*.py"))
#: Examples that take long on their defaults run in their reduced form here (the full form is
#: what their docstring shows).
REDUCED = {"learn_sampling.py": ["--quick"]}
_NUM = r"([-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?)"


def _values(out: str, pattern: str) -> list[tuple[float, ...]]:
    found = re.findall(pattern, out)
    return [tuple(float(x) for x in ((m,) if isinstance(m, str) else m)) for m in found]


def _check_comm_lines(out: str, names: int, min_loss: float) -> list[tuple[float, ...]]:
    """``name: loss L, mean T_s T s, J_combined J`` lines: ``names`` of them, each with
    ``min_loss <= L < 1``, T_s within the 0.02 .. 0.12 s bounds and J > 0."""
    rows = _values(out, rf"loss {_NUM}, mean T_s {_NUM} s, J_combined {_NUM}")
    assert len(rows) == names, out
    for loss, ts, j in rows:
        assert min_loss <= loss < 1.0, out
        assert 0.02 <= ts <= 0.12 and j > 0, out
    return rows


def _custom_profile(out: str) -> None:
    # every packet is erased with p_loss = 0.05 (a 3334-packet run: 3 sigma = 0.011), so the
    # loss is at least 0.035; S0 (a packet every 0.06 s) spends 120 of 200 s in the congestion
    # phase, erased with 1 - 0.95 x 0.7 = 0.335 there: 0.6 x 0.335 + 0.4 x 0.05 = 0.221
    # at least (less 0.02 of sampling spread)
    (s0, ts0, _), _s1 = _check_comm_lines(out, 2, 0.035)
    assert s0 >= 0.2 and ts0 == 0.06, out


def _custom_sampling(out: str) -> None:
    _check_comm_lines(out, 3, 0.035)  # p_loss = 0.05 on every packet, as above


def _slotted_aloha(out: str) -> None:
    # p = 0.3, N = 4, 3334 packets: the attempt slot is geometric, mean 1/p = 3.333, sd
    # sqrt(1-p)/p = 2.79, so the mean of 3334 is within 3 x 2.79/sqrt(3334) = 0.145; success
    # (1-p)^3 = 0.343 within 3 sqrt(0.343 x 0.657 / 3334) = 0.025; one attempt per packet:
    # loss = 1 - success
    ((slot, tb),) = _values(out, rf"mean attempt slot {_NUM}\s+\(textbook 1/p = {_NUM}\)")
    (succ,) = _values(out, rf"attempt success\s+{_NUM}")[0]
    ((loss, _j),) = _values(out, rf"loss rate {_NUM}, J_combined {_NUM}")
    assert tb == pytest.approx(1 / 0.3, abs=1e-3) and abs(slot - tb) < 0.145, out
    assert abs(succ - 0.343) < 0.025, out
    assert loss == pytest.approx(1.0 - succ, abs=1.5e-3), out


def _custom_leadership(out: str) -> None:
    # Jain's index lies in [1/N, 1] = [0.25, 1] and Gini in [0, 1 - 1/N]; a cyclic order shares
    # the airtime better than random stints
    rows = dict((n, (float(j), float(g))) for n, j, g in
                re.findall(rf"(\w+): Jain {_NUM}, Gini {_NUM}", out))  # fmt: skip
    assert set(rows) == {"random", "shuffled_cycles", "round_robin"}, out
    for j, g in rows.values():
        assert 0.25 <= j <= 1.0 and 0.0 <= g <= 0.75, out
    assert rows["round_robin"][0] > rows["random"][0], out


CHECKS = {
    "custom_profile.py": _custom_profile,
    "custom_sampling.py": _custom_sampling,
    "slotted_aloha.py": _slotted_aloha,
    "custom_leadership.py": _custom_leadership,
}


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs(path, tmp_path):
    cmd = [sys.executable, str(path), *REDUCED.get(path.name, [])]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip()
    if path.name in CHECKS:
        CHECKS[path.name](proc.stdout)
