"""Which loop runs a configuration (:func:`cosimulate`): network -> per-robot commands -> plant.

- **communication only**: the network alone (compiled kernel where it can); MuJoCo is never
  imported;
- **open loop** (the fast path): when no part reads the plant, the whole packet log is
  computed first and the plant then runs in one pass under the commands it carries
  (:func:`carrynet.cosim.commands.robot_commands`);
- **closed loop**: when the sampling policy reads the plant (``reads_plant = True``), network
  and plant alternate over windows of one trace sample: compiled
  (:class:`carrynet.closedloop.CompiledClosedLoop`) when every part has a compiled form, else
  the plain :class:`carrynet.cosim.loop.ClosedLoop`, the reference;
- **ns-3** (``network.simulator = "ns3"``): always the plain closed loop, the plant moving the
  radios (docs/ns3.md), or the robots at their start positions when communication-only.

For a policy that ignores the plant the open and the closed loop give bit-identical results
(``tests/test_cosim.py``).
"""

from __future__ import annotations

import numpy as np

from carrynet.config import RunConfig
from carrynet.cosim.commands import robot_commands
from carrynet.cosim.loop import ClosedLoop, CoSimResult, plant_view
from carrynet.cosim.plants import Plants
from carrynet.net.episode import prepare
from carrynet.net.network import run_open_loop, simulate_network
from carrynet.net.ns3.loop import Ns3Loop
from carrynet.net.ns3.plantloop import run_with_plant
from carrynet.net.reference import ReferenceLoop
from carrynet.physics.geometry import geometry


def cosimulate(cfg: RunConfig, *, comm_only: bool = False, plants: Plants | None = None,
               reference: bool = False) -> CoSimResult:  # fmt: skip
    """Run ``cfg``: the network alone (``comm_only``), or network and plant, open-loop when
    no part reads the plant and closed-loop otherwise: compiled
    (:mod:`carrynet.closedloop`) when every part has a compiled form, else (or with
    ``reference``) the plain closed loop, the reference. Over ns-3 (``network.simulator``),
    always closed-loop: the plant moves the radios."""
    if cfg.network.simulator == "ns3":
        return _ns3_cosim(cfg, comm_only, plants)
    if comm_only:
        return CoSimResult(simulate_network(cfg))
    from carrynet import closedloop  # MuJoCo and the compiled callback: only with the plant

    plant = (plants or Plants(1)).get(cfg)
    ep = prepare(cfg)
    if ep.reads_plant:
        if not reference and closedloop.supported(ep, plant):
            log, trace, ages = closedloop.CompiledClosedLoop(cfg, plant, ep).finish()
            return CoSimResult(log, plant, trace, ages)
        return ClosedLoop(cfg, plant, ReferenceLoop(ep), keep_samples=False).finish()
    log = run_open_loop(ep)  # the episode prepared above: its draws are made once
    t_steps = np.arange(plant.n_steps) * plant.timestep_s
    u_steps, age_steps = robot_commands(log, cfg, t_steps)
    return CoSimResult(log, plant, plant.simulate(u_steps, cfg.sim.trace_dt_s), age_steps)


def start_positions_m(cfg: RunConfig) -> np.ndarray:
    """``(N, 2)`` robot positions at the start (payload at the origin, yaw 0): where the
    robots of a comm-only run stay."""
    return np.array(geometry(cfg.plant, cfg.n_robots).attach_b_m, dtype=np.float64)


def _ns3_cosim(cfg: RunConfig, comm_only: bool, plants: Plants | None) -> CoSimResult:
    """One run over ns-3 (docs/ns3.md): comm-only with the robots at their start positions,
    else the closed loop, the plant's positions pushed to ns-3 window by window."""
    loop = Ns3Loop(prepare(cfg), start_positions_m(cfg))
    try:
        if comm_only:
            return CoSimResult(loop.finish())
        plant = (plants or Plants(1)).get(cfg)  # the windows of ClosedLoop, run fast:
        run, dt = plant.start(cfg.sim.trace_dt_s), plant.timestep_s
        view = lambda k0, age0: plant_view(plant, run, k0 * dt, age0)  # noqa: E731
        log, ages = run_with_plant(loop, run, plant.n_steps, dt, view)
        return CoSimResult(log, plant, run.finish(), ages)
    finally:
        loop.close()
