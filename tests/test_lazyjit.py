"""carrynet.net.lazyjit: ``@njit`` with numba imported on first compiled use; a call from
Python compiles, inside ``plain_calls`` it runs the plain function; numba code calls a lazy
function as it would its dispatcher."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from carrynet.net import lazyjit
from carrynet.net.lazyjit import LazyDispatcher, njit, plain_calls

SRC = Path(__file__).resolve().parents[1] / "src"


def _square(x):
    return x * x


def test_decorator_forms_and_plain_function():
    a = njit(_square)
    b = njit(cache=False)(_square)

    @njit
    def c(x):
        return x + 1

    for f in (a, b, c):
        assert isinstance(f, LazyDispatcher)
    assert a.py_func is _square and a.__name__ == "_square" and b.options == {"cache": False}
    assert c.py_func(1) == 2
    with pytest.raises(TypeError, match="keywords only"):
        njit("int64(int64)")


def test_compiled_and_plain_calls_differ_only_where_numba_does():
    sq = njit(_square)
    # int64 wraps in compiled code: (2**40)**2 = 2**80 = 0 mod 2**64; plain Python is exact
    assert sq(2**40) == 0
    with plain_calls():
        assert lazyjit.in_plain_calls()
        assert sq(2**40) == 2**80
    assert not lazyjit.in_plain_calls()
    assert sq(3) == 9 and sq.signatures  # the dispatcher's attributes pass through
    assert "compiled" in repr(sq)


def test_plain_calls_is_reset_on_error():
    with pytest.raises(ZeroDivisionError), plain_calls():
        raise ZeroDivisionError
    assert not lazyjit.in_plain_calls()


_half = njit(lambda x: x * 0.5)


def test_numba_code_calls_a_lazy_function():
    import numba

    @numba.njit
    def caller(x):
        return _half(x) + 1.0

    assert caller(3.0) == 2.5
    assert np.isclose(caller(np.float64(5.0)), 3.5)


_PROBE = """
import json, sys
import carrynet.net
from carrynet.net.sampling import ewma_nb
before = "numba" in sys.modules
value = ewma_nb(0.5, 1.0, 0.7)
print(json.dumps([before, "numba" in sys.modules, value, repr(ewma_nb).endswith("(compiled)>")]))
"""


def test_numba_imported_on_first_compiled_call_only():
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    p = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True,
                       timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    before, after, value, compiled = json.loads(p.stdout.strip().splitlines()[-1])
    from carrynet.net.sampling import ewma

    assert (before, after, compiled) == (False, True, True)
    assert value == ewma(0.5, 1.0, 0.7)


def test_pickles_in_both_forms():
    import pickle

    from carrynet.net.mac.tdma import next_slot_ns, next_slot_ns_nb, tdma_transmit

    assert pickle.loads(pickle.dumps(tdma_transmit)) is tdma_transmit  # the decorator form
    again = pickle.loads(pickle.dumps(next_slot_ns_nb))  # f_nb = njit(cache=True)(f)
    assert again.py_func is next_slot_ns and again.options == {"cache": True}
    # t = 25 ns, slot 1 of 4 ns, frame 10 ns: k = ceil((25 - 4) / 10) = 3, 3 * 10 + 4 = 34
    assert again(25, 1, 4, 10) == 34
