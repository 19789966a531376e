"""The mutation check of CI (:mod:`tests.mutation`): mutmut mutates the core modules in a copy
of the checkout and the tests that cover them must kill at least 85 % of the mutants. The
reduced form (the default; under 2 minutes) mutates ``net/channel.py``; ``CARRYNET_FULL=1``
mutates every group of :data:`tests.mutation.MODULES`: ``metrics.py``, ``net/mac/*``,
``net/sampling.py`` and ``net/channel.py`` (long). The kill rate per module is printed
(``pytest -s``) and in the failure message; equivalent mutants
(:data:`tests.mutation.EQUIVALENT`) are left out of it."""

from __future__ import annotations

import importlib.util
import os

import pytest
from tests.mutation import MIN_KILL_RATE, MODULES, REDUCED, check, rate, table

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(importlib.util.find_spec("mutmut") is None, reason="mutmut not installed"),
]


def test_core_modules_kill_at_least_85_percent_of_mutants():
    modules = tuple(MODULES) if os.environ.get("CARRYNET_FULL") == "1" else REDUCED
    res = check(modules)
    report = table(res.counts)
    print("\n" + report)
    assert res.counts, "no mutants"
    for path, counts in res.counts.items():
        assert rate(counts) >= MIN_KILL_RATE, f"{path} below {MIN_KILL_RATE:.0%}:\n{report}"
