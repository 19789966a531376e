"""The one co-simulation loop: closed-loop windows give exactly the open-loop result for a
policy that ignores the plant, and a plant-reading policy sees the plant as it is."""

import numpy as np
import pytest

import carrynet
from carrynet.cosim import Plants
from carrynet.net.sampling import DelayAwareFFPI, ffpi_tick, register_sampling


class _Watching(DelayAwareFFPI):
    """FF+PI that reads the plant at every tick and records what it saw, but decides as
    FF+PI does; plain Python (no compiled form), so it runs in the reference loop."""

    reads_plant = True
    compiled = None
    seen: list = []

    def tick(self, t_s, dhat_s, state, consts, plant=None):
        self.seen.append((t_s, plant.time_s, float(plant.formation_error_m.max()),
                          plant.command_age_s.copy()))  # fmt: skip
        return ffpi_tick.py_func(t_s, dhat_s, state, consts)


register_sampling("test_watching_ffpi", _Watching())

OV = {"mission.n_segments": 2}  # 20 s


@pytest.fixture(scope="module")
def pair():
    plants = Plants()
    open_ = carrynet.run("S2", seed=4, overrides=OV, plants=plants)
    _Watching.seen = []
    closed = carrynet.run(
        "S2", seed=4, overrides={**OV, "sampling.policy": "test_watching_ffpi"}, plants=plants
    )
    return open_, closed, list(_Watching.seen)


def test_closed_loop_equals_open_loop_for_a_policy_that_ignores_the_plant(pair):
    open_, closed, _ = pair
    a = {k: v for k, v in open_.summary.items() if k != "wall_s"}
    b = {k: v for k, v in closed.summary.items() if k != "wall_s"}
    assert a == b
    assert open_.trace.equals(closed.trace)
    assert open_.packets.equals(closed.packets)


def test_the_policy_sees_the_plant_at_the_start_of_its_window(pair):
    _, closed, seen = pair
    # one tick every K T_f = 0.102 s over 20 s
    assert len(seen) == int(20.0 / 0.102)
    trace_dt = 0.01
    for t_tick, t_view, err, age in seen:
        # the view is the state at the start of the 10 ms window that holds the tick
        assert t_view <= t_tick < t_view + trace_dt + 1e-12
        assert err < 0.01  # robots at their grasp points, within a centimetre
        assert age.shape == (4,) and np.all(age >= 0)
    # the view at t matches the trace sample at t (the trace holds the state before step t)
    t_tick, t_view, err, _ = seen[50]
    row = closed.trace[np.isclose(closed.trace["time_s"], t_view)].iloc[0]
    assert row["time_s"] == pytest.approx(t_view)


def test_a_run_in_which_no_packet_arrives():
    # every packet erased: D_hat never exists; the run still completes, with the plant
    res = carrynet.run("S0", seed=0, overrides={**OV, "channel.p_loss": 1.0})
    assert res.summary["loss_rate"] == 1.0 and res.summary["packets_delivered"] == 0
    assert res.trace["dhat_s"].isna().all()
    assert res.summary["J_D"] == 0.0  # no estimate, no violation (docs/model.md §5)
    # followers never hear a command: zero propulsion, command age infinite
    assert np.isinf(res.trace["r1_cmd_age_s"]).all() and (res.trace["r0_cmd_age_s"] == 0).all()
