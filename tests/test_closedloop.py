"""The compiled closed loop (:mod:`carrynet.closedloop`) against the plain one, its reference:
the same packet log (every column, every series) and the same trace, for the event-triggered
policy on several settings; the same errors; the plain loop wherever a part has no compiled
form."""

import numpy as np
import pytest

from carrynet import closedloop
from carrynet.cosim import Plants, cosimulate
from carrynet.errors import SimulationError
from carrynet.net.episode import prepare
from carrynet.net.event import EventTriggered, event_send_now_nb
from carrynet.net.sampling import register_sampling
from carrynet.net.stepped_run import closed_form_of
from carrynet.physics.plant import PlantDiverged
from carrynet.scenarios import scenario_config

LOG_FIELDS = ("gen_time_s", "sender", "tx_time_s", "delay_s", "status", "ts_time_s", "ts_s",
              "dhat_time_s", "dhat_s", "leaders")  # fmt: skip
TRACE_FIELDS = ("time_s", "payload_pose", "payload_vel", "robot_pos_m", "robot_vel_m_s",
                "force_n", "pos_err_m", "vel_err_m_s")  # fmt: skip
EVENT = {"sampling.policy": "event_triggered", "mission.n_segments": 2}  # 20 s


@pytest.fixture(scope="module")
def plants():
    return Plants(8)


def assert_same(a, b):
    for f in LOG_FIELDS:
        x, y = getattr(a.log, f), getattr(b.log, f)
        assert x.dtype == y.dtype and x.shape == y.shape, f
        np.testing.assert_array_equal(x, y, err_msg=f)  # nan == nan here, bit for bit otherwise
    assert a.log.t_rot_s == b.log.t_rot_s and a.log.horizon_s == b.log.horizon_s
    for f in TRACE_FIELDS:
        np.testing.assert_array_equal(getattr(a.trace, f), getattr(b.trace, f), err_msg=f)
    np.testing.assert_array_equal(a.age_steps, b.age_steps)


GE = {"channel.loss_model": "gilbert_elliott", "sampling.params.error_threshold_m": 0.0,
      "sampling.params.age_threshold_s": 0.05}  # fmt: skip
CASES = {
    "S1 N=4 nominal": ("S1", 4, "nominal", {}),
    "S2 N=5 harsh": ("S2", 5, "harsh", {}),
    "S2 per-robot states": ("S2", 4, "nominal", {"leadership.handover": "per_robot"}),
    "S2 reset states": ("S2", 4, "harsh", {"leadership.handover": "reset"}),
    "airtime deficit": ("S1", 4, "nominal", {"leadership.policy": "airtime_deficit"}),
    "Gilbert-Elliott, rules off": ("S1", 4, "harsh", GE),
}


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_equals_plain_packet_for_packet(case, plants):
    scenario, n, profile, extra = CASES[case]
    cfg = scenario_config(scenario, n_robots=n, profile=profile, seed=7,
                          overrides={**EVENT, **extra})  # fmt: skip
    assert closedloop.supported(prepare(cfg), plants.get(cfg))
    fast = cosimulate(cfg, plants=plants)
    ref = cosimulate(cfg, plants=plants, reference=True)
    assert fast.log.gen_time_s.size > 100  # a real run: about 10 packets/s for 20 s
    assert_same(fast, ref)


def test_same_seed_same_run_and_seeds_differ(plants):
    cfg = scenario_config("S1", seed=3, overrides=EVENT)
    a, b = cosimulate(cfg, plants=plants), cosimulate(cfg, plants=plants)
    assert_same(a, b)
    c = cosimulate(cfg.replace(seed=4), plants=plants)
    assert not np.array_equal(a.log.delay_s, c.log.delay_s)


def test_the_plain_loop_where_no_compiled_form(plants):
    cfg = scenario_config("S1", overrides={**EVENT, "plant.coupling": "actuators"})
    assert not closedloop.supported(prepare(cfg), plants.get(cfg))
    py_cfg = scenario_config("S1", overrides={**EVENT, "sampling.policy": "test_event_plain"})
    assert not closedloop.supported(prepare(py_cfg), plants.get(py_cfg))
    # ... and the plain loop gives the compiled loop's run of the same rules
    assert_same(cosimulate(py_cfg, plants=plants),
                cosimulate(py_cfg.with_overrides({"sampling.policy": "event_triggered"}),
                           plants=plants))  # fmt: skip


class _EventPlain(EventTriggered):
    """Event-triggered without its compiled form: plain Python only."""

    compiled_closed = None


register_sampling("test_event_plain", _EventPlain())


class _EventOwnRule(EventTriggered):
    """A subclass with its own Python rule and no compiled pair of its own: the inherited
    pair would not be its rule, so it runs in the plain loop."""

    def send_now(self, t_s, last_sent_s, state, consts, plant=None) -> bool:
        return super().send_now(t_s, last_sent_s, state, consts, plant) or t_s % 1.0 < 1e-9


def test_an_inherited_compiled_pair_is_not_used():
    assert closed_form_of(EventTriggered()) and not closed_form_of(_EventOwnRule())
    assert not closed_form_of(_EventPlain())


def test_a_diverging_plant_fails_alike(plants):
    # a formation limit of 0.5 mm: the first switch of direction (t = 10 s) breaks it
    cfg = scenario_config("S1", seed=1, overrides={**EVENT, "plant.max_formation_error_m": 5e-4})
    with pytest.raises(PlantDiverged) as fast:
        cosimulate(cfg, plants=plants)
    with pytest.raises(PlantDiverged) as ref:
        cosimulate(cfg, plants=plants, reference=True)
    assert str(fast.value) == str(ref.value)


@pytest.fixture(scope="module")
def bad_period():
    class _BadPeriod(EventTriggered):
        """Event-triggered, but its compiled tick returns a period of 0 from t = 1 s."""

        compiled_closed = (None, event_send_now_nb)

    from numba import njit

    @njit(cache=False)
    def tick(t_s, dhat_s, state, c, view):
        return 0.0 if t_s >= 1.0 else state[0]

    _BadPeriod.compiled_closed = (tick, event_send_now_nb)
    register_sampling("test_bad_period_closed", _BadPeriod())
    return "test_bad_period_closed"


def test_a_part_that_breaks_its_contract_is_named(bad_period, plants):
    cfg = scenario_config("S1", overrides={**EVENT, "sampling.policy": bad_period})
    with pytest.raises(SimulationError, match=r"'test_bad_period_closed' returned the period "
                       r"0\.0 s at t=1\.000 s"):  # fmt: skip
        cosimulate(cfg, plants=plants)
