"""A frozen RunConfig is resolved once into the parts it names (docs/extending.md,
"Loading your parts"): the registry is consulted when a configuration is built, never again
while it runs; the resolved part is no field (equality, hashing, ``to_dict`` and the run key
see the name), and a pickled configuration carries the name, resolved again where it is
loaded, a ``--plugin`` part included (in a fresh worker process that loaded the same
plugin)."""

from __future__ import annotations

import multiprocessing
import pickle
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from carrynet import parts, plugins
from carrynet.config import RunConfig
from carrynet.cosim import cosimulate, summarize
from carrynet.errors import ConfigError
from carrynet.net.episode import check_comm_only, prepare
from carrynet.parts import registry
from carrynet.scenarios import scenario_config

AIMD = Path(__file__).resolve().parents[1] / "examples" / "custom_sampling.py"
#: a short plugin run: 2 segments of 5 s, the plugin's sampling policy with its own parameter
OVERRIDES = {
    "mission.n_segments": 2,
    "mission.segment_s": 5.0,
    "sampling.policy": "aimd",
    "sampling.params.backoff": 2.0,
}


def _plugin_config() -> RunConfig:
    plugins.load_plugin(str(AIMD))
    return scenario_config("S1", seed=3).with_overrides(OVERRIDES)


def _refuse_lookups(monkeypatch) -> None:
    def refuse(*args, **kwargs):
        raise AssertionError("the registry was consulted after the configuration was built")

    monkeypatch.setattr(parts, "lookup", refuse)
    monkeypatch.setattr(parts.Registry, "get", refuse)


def test_the_registry_is_consulted_only_when_the_config_is_built(monkeypatch):
    cfg = _plugin_config()
    _refuse_lookups(monkeypatch)
    # every reader of the parts: the checks, the episode, the network, the metrics (MAC airtime)
    check_comm_only(cfg, comm_only=True)
    ep = prepare(cfg)
    assert ep.sampling.part is cfg.sampling.part
    out = summarize(cfg, cosimulate(cfg, comm_only=True))
    assert out["packets_delivered"] > 0 and sum(out["airtime_s"]) > 0
    with pytest.raises(AssertionError, match="consulted"):  # building one does consult it
        RunConfig()


def test_each_section_holds_the_registered_part():
    cfg = _plugin_config()
    assert cfg.sampling.part is registry("sampling").get("aimd")
    assert cfg.mac.part is registry("mac").get("tdma")
    assert cfg.channel.part is registry("loss").get("bernoulli")
    assert cfg.leadership.part is registry("leadership").get(cfg.leadership.policy)
    assert cfg.sampling.params.backoff == 2.0
    # not a field: the configuration's dictionary form names the part, never holds it
    assert cfg.to_dict()["sampling"]["policy"] == "aimd"
    assert "_part" not in cfg.to_dict()["sampling"]


def test_an_unknown_part_is_refused_when_the_config_is_built():
    with pytest.raises(ConfigError, match=r"sampling\.policy='no_such_policy' is not a registered"):
        RunConfig().with_overrides({"sampling.policy": "no_such_policy"})


def test_pickling_a_config_with_a_plugin_part_round_trips():
    cfg = _plugin_config()
    back = pickle.loads(pickle.dumps(cfg))
    assert back == cfg and hash(back) == hash(cfg)
    assert back.to_dict() == cfg.to_dict()
    assert back.sampling.part is cfg.sampling.part  # resolved again, to the registered part
    assert type(back.sampling.params) is type(cfg.sampling.params)
    # the pickle holds the part's name, not the part (its implementation need not pickle)
    assert b"AIMD" not in pickle.dumps(cfg.sampling)


def _in_worker(cfg: RunConfig) -> tuple[str, str | None, dict]:
    """In a fresh (spawned) worker that loaded the plugin: the part the configuration
    resolved to and the run's summary."""
    out = summarize(cfg, cosimulate(cfg, comm_only=True))
    return cfg.sampling.part.name, cfg.sampling.part.origin, out


def test_a_plugin_part_resolves_in_a_worker_process():
    cfg = _plugin_config()
    here = summarize(cfg, cosimulate(cfg, comm_only=True))
    ctx = multiprocessing.get_context("spawn")  # nothing inherited: the worker loads it all
    init, args = plugins.load_plugins, ([str(AIMD)],)
    with ProcessPoolExecutor(1, mp_context=ctx, initializer=init, initargs=args) as pool:
        name, origin, there = pool.submit(_in_worker, cfg).result(timeout=300)
    assert name == "aimd" and origin == cfg.sampling.part.origin
    assert origin is not None and "custom_sampling.py" in origin
    assert there.keys() == here.keys()
    for key, value in here.items():  # bit for bit, NaN equal to NaN
        assert there[key] == value or (value != value and there[key] != there[key]), key
