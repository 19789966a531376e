"""Benchmark of the plant: each coupling and a full episode against the bodies-only floor.

Run: ``python bench/plant.py [--n 4 8 12] [--repeat 3] [--candidates] [--reference]``.

For each team size N, on the S2 mission (200 s at 1 ms = 200000 steps):

- floor: the payload and N robots with the same joints, masses, drag and 1 ms Euler step, but
  no coupling, no actuators and nothing visual: bodies, joints and damping only
  (``build_model(..., actuators=False, visual=False)``), stepped by one bare
  ``mujoco.mj_step(m, d, nstep=200000)`` with zero force; ``+vis`` is the same with the light,
  geoms and sites of ``build_model(..., actuators=False)``;
- ``Plant.simulate`` for each ``plant.coupling`` (``callback``, ``actuators``) on stale
  per-robot commands: robot 0 applies ``u_d(t)``, each follower the ``u_d`` of its newest
  received packet (packets every 60 ms, delay U[20, 120] ms, 5 % loss);
- a full co-simulated episode, ``run_config(scenario_config("S2", n_robots=N), plants=...)``
  (network + plant + metrics + trace table; compilation excluded by a warm-up run);
- what the episode costs besides the plant: the network (``simulate_network``), the per-step
  commands (``cosim.robot_commands``) and the metrics and trace table (``summarize``,
  ``trace_columns``).

``--candidates`` adds formulations that are not in carrynet, built here only: fixed tendons per
robot and axis (linearised in yaw) and robots as children of the payload; their bare stepping
cost, and the tendons' agreement with the exact plant. ``--reference`` adds the plain Python
reference loop at N=4 (10 s measured, scaled to 200 s). Every time is the best of
``--repeat`` rounds, each round running every measurement of that N once (interleaved, so a
slow spell of the shared machine hits all alike); every ratio is against the floor of the
same N in the same run.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import mujoco
import numpy as np
import pandas as pd

from carrynet.api import run_config
from carrynet.config import RunConfig
from carrynet.cosim import Plants, cosimulate, robot_commands, summarize, trace_columns
from carrynet.metrics import control_metrics
from carrynet.mission import command
from carrynet.net.network import simulate_network
from carrynet.physics.model import geometry, model_xml
from carrynet.physics.plant import Plant
from carrynet.physics.reference import ReferencePlant
from carrynet.scenarios import scenario_config
from floor import Stepper, best_of, floor_model, interleaved

COUPLINGS = ("callback", "actuators")


def stale_commands(cfg: RunConfig, rng: np.random.Generator, period_s: float = 0.06) -> np.ndarray:
    """(n_steps, N, 2) commands: robot 0 applies u_d(t), followers the u_d of the newest packet
    received (by generation time), zero before the first one."""
    dt = cfg.plant.timestep_s
    n = int(round(cfg.horizon_s / dt))
    t = np.arange(n) * dt
    u = np.zeros((n, cfg.n_robots, 2))
    u[:, 0] = command(t, cfg.mission)
    gen = np.arange(0.0, cfg.horizon_s, period_s)
    for i in range(1, cfg.n_robots):
        ok = rng.random(gen.size) >= 0.05
        g = gen[ok]
        arrive = g + rng.uniform(0.02, 0.12, g.size)
        order = np.argsort(arrive, kind="stable")
        arrive, newest_gen = arrive[order], np.maximum.accumulate(g[order])
        j = np.searchsorted(arrive, t, side="right") - 1
        have = j >= 0
        u[have, i] = command(newest_gen[j[have]], cfg.mission)
    return u


def measure_n(n_robots: int, repeat: int) -> dict[str, float]:
    """All timings of one team size (s): see the module docstring."""
    base = scenario_config("S2", n_robots=n_robots)
    n_steps = int(round(base.horizon_s / base.plant.timestep_s))
    u = stale_commands(base, np.random.default_rng(0))
    fns: dict[str, Callable[[], object]] = {
        "floor": Stepper(floor_model(base), n_steps),
        "floor_visual": Stepper(floor_model(base, visual=True), n_steps),
    }
    for coupling in COUPLINGS:
        cfg = base.with_overrides({"plant.coupling": coupling})
        plant, plants = Plant(cfg), Plants()
        run_config(cfg, plants=plants)  # compiles the network kernel and the plant
        fns[coupling] = lambda p=plant: p.simulate(u)
        fns[f"episode_{coupling}"] = lambda c=cfg, p=plants: run_config(c, plants=p)
    plants = Plants()
    log = simulate_network(base)
    res = cosimulate(base, plants=plants)
    t_steps = np.arange(n_steps) * base.plant.timestep_s
    fns["network"] = lambda: simulate_network(base)
    fns["commands"] = lambda: robot_commands(log, base, t_steps)
    fns["metrics"] = lambda: (summarize(base, res), pd.DataFrame(trace_columns(base, res)))
    return interleaved(fns, repeat)


def print_table(rows: dict[int, dict[str, float]]) -> None:
    print("S2, 200 s at 1 ms (200000 steps); times in s, (x) = ratio to the floor of that N;")
    print("floor = bodies, joints, damping, bare mj_step(nstep); +vis = with light, geoms, sites")
    head = "  N | floor s | +vis  | Plant.simulate callback | actuators      | episode callback "
    print(head + "| actuators      | rest: network, commands, metrics+trace")
    for n, r in rows.items():
        f = r["floor"]

        def x(key: str, r=r, f=f) -> str:
            return f"{r[key]:6.3f} ({r[key] / f:4.2f}x)"

        rest = r["network"] + r["commands"] + r["metrics"]
        print(
            f"{n:3d} | {f:7.3f} | {r['floor_visual'] / f:4.2f}x | {x('callback'):>23} | "
            f"{x('actuators')} | {x('episode_callback'):>16} | {x('episode_actuators')} | "
            f"{r['network']:.3f} + {r['commands']:.3f} + {r['metrics']:.3f} = {rest:.3f} "
            f"({rest / f:4.2f}x)"
        )


# ---- candidate formulations, built here only ---------------------------------------------------
def tendon_xml(cfg: RunConfig, eulerdamp: bool) -> str:
    """Bodies + one fixed tendon per robot and axis, ``x_i - p_x + r_y psi`` and
    ``y_i - p_y - r_x psi`` (small-yaw linearisation of ``x_i - x_att,i``), with native
    stiffness K_p and damping K_d; the yaw law as hinge stiffness and damping."""
    g = geometry(cfg.plant, cfg.n_robots)
    xml = model_xml(cfg.plant, cfg.n_robots, actuators=False)
    kp, kd = g.kp_n_per_m, g.kd_n_s_per_m
    lines = ["  <tendon>"]
    for i, (ax, ay) in enumerate(g.attach_b_m):
        for name, q, p, coef, rest in (("x", "x", "x", ay, ax), ("y", "y", "y", -ax, ay)):
            lines.append(
                f'    <fixed name="t{i}{name}" stiffness="{kp}" damping="{kd}"'
                f' springlength="{rest}"><joint joint="robot{i}_{q}" coef="1"/>'
                f'<joint joint="payload_{p}" coef="-1"/>'
                f'<joint joint="payload_yaw" coef="{coef}"/></fixed>'
            )
    lines.append("  </tendon>")
    xml = xml.replace(
        '<joint name="payload_yaw" type="hinge" axis="0 0 1"/>',
        f'<joint name="payload_yaw" type="hinge" axis="0 0 1" stiffness="{g.kpsi_n_m_per_rad}"'
        f' damping="{kd}"/>',
    )
    if not eulerdamp:
        flag = '<flag contact="disable"/>'
        xml = xml.replace(flag, flag.replace("/>", ' eulerdamp="disable"/>'))
    return xml.replace("</worldbody>", "</worldbody>\n" + "\n".join(lines))


def child_xml(cfg: RunConfig) -> str:
    """Robots as children of the payload on slides in its frame with joint stiffness K_p and
    damping K_d (relative velocity in the rotating frame; the robots' world-frame drag has no
    native form here and is left out: cost only)."""
    g = geometry(cfg.plant, cfg.n_robots)
    hh = cfg.plant.box_height_m / 2
    xml = model_xml(cfg.plant, cfg.n_robots, actuators=False)
    head = xml.split('    <body name="robot0"', 1)[0].rstrip()
    head = head[: head.rindex("</body>")]
    kids = []
    for i, (ax, ay) in enumerate(g.attach_b_m):
        joints = "".join(
            f'<joint name="robot{i}_{a}" type="slide" axis="{axis}"'
            f' stiffness="{g.kp_n_per_m}" damping="{g.kd_n_s_per_m}"/>'
            for a, axis in (("x", "1 0 0"), ("y", "0 1 0"))
        )
        kids.append(
            f'      <body name="robot{i}" pos="{ax} {ay} 0"><inertial pos="0 0 0"'
            f' mass="{g.robot_mass_kg}" diaginertia="0.05 0.05 0.05"/>{joints}'
            f'<geom type="cylinder" size="0.15 {hh + 0.02}"/></body>'
        )
    head = head.replace(
        '<joint name="payload_yaw" type="hinge" axis="0 0 1"/>',
        f'<joint name="payload_yaw" type="hinge" axis="0 0 1" stiffness="{g.kpsi_n_m_per_rad}"'
        f' damping="{g.kd_n_s_per_m}"/>',
    )
    return head + "\n".join(kids) + "\n    </body>\n  </worldbody>\n</mujoco>\n"


def tendon_agreement(cfg: RunConfig, u: np.ndarray, eulerdamp: bool) -> dict[str, float]:
    """Tendon model vs the exact plant on ``u``: payload path difference (m) and relative
    differences of J_imb_mean, V_ss_mean, V_peak_slope (tendon forces, linearised law)."""
    exact = Plant(cfg).simulate(u)
    g = geometry(cfg.plant, cfg.n_robots)
    m = mujoco.MjModel.from_xml_string(tendon_xml(cfg, eulerdamp))
    d = mujoco.MjData(m)
    stride = Plant(cfg).stride()
    q, v = np.empty((exact.time_s.size, m.nq)), np.empty((exact.time_s.size, m.nv))
    for j in range(exact.time_s.size):
        q[j], v[j] = d.qpos, d.qvel
        for k in range(j * stride, (j + 1) * stride):
            d.qfrc_applied[3:] = g.prop_per_robot_n * u[k].ravel()
            mujoco.mj_step(m, d)
    rb, psi, w = g.attach_b_m, q[:, 2:3], v[:, 2:3]
    pos_err = np.stack(
        [q[:, 3::2] - q[:, 0:1] - rb[:, 0] + psi * rb[:, 1],
         q[:, 4::2] - q[:, 1:2] - rb[:, 1] - psi * rb[:, 0]], axis=-1)  # fmt: skip
    vel_err = np.stack(
        [v[:, 3::2] - v[:, 0:1] + w * rb[:, 1], v[:, 4::2] - v[:, 1:2] - w * rb[:, 0]], axis=-1
    )
    force = -g.kp_n_per_m * pos_err - g.kd_n_s_per_m * vel_err + g.prop_per_robot_n * u[::stride]
    a = control_metrics(exact.time_s, exact.force_n, exact.pos_err_m, exact.vel_err_m_s, cfg)
    b = control_metrics(exact.time_s, force, pos_err, vel_err, cfg)
    out = {"path_m": float(np.abs(q[:, :2] - exact.payload_pose[:, :2]).max())}
    out.update({k: abs(b[k] / a[k] - 1.0) for k in ("J_imb_mean", "V_ss_mean", "V_peak_slope")})
    return out


def candidates(ns: list[int], repeat: int) -> None:
    print("\ncandidates (bare mj_step(nstep), zero force; x = ratio to the floor):")
    for n in ns:
        cfg = scenario_config("S2", n_robots=n)
        n_steps = int(round(cfg.horizon_s / cfg.plant.timestep_s))
        xmls = {
            "tendons": tendon_xml(cfg, eulerdamp=False),
            "tendons+eulerdamp": tendon_xml(cfg, eulerdamp=True),
            "children": child_xml(cfg),
        }
        fns = {"floor": Stepper(floor_model(cfg), n_steps)}
        for key, xml in xmls.items():
            fns[key] = Stepper(mujoco.MjModel.from_xml_string(xml), n_steps)
        t = interleaved(fns, repeat)
        ratios = " | ".join(f"{k} {t[k] / t['floor']:.2f}x" for k in xmls)
        print(f"  N={n:2d} floor {t['floor']:.3f} s | {ratios}")
        u = stale_commands(cfg, np.random.default_rng(0))
        for eulerdamp in (False, True):
            agree = tendon_agreement(cfg, u, eulerdamp)
            print(
                f"        tendons{'+eulerdamp' if eulerdamp else ''} vs exact: path "
                f"{agree['path_m']:.1e} m, J_imb_mean {agree['J_imb_mean']:.1e}, V_ss_mean "
                f"{agree['V_ss_mean']:.1e}, V_peak_slope {agree['V_peak_slope']:.1e} (relative)"
            )


def reference(repeat: int) -> None:
    cfg = scenario_config("S2", n_robots=4)
    u = stale_commands(cfg, np.random.default_rng(0))
    n, n_ref = u.shape[0], 10000
    ref = ReferencePlant(cfg.plant, cfg.n_robots)
    t_ref = best_of(max(1, repeat - 1), lambda: ref.run(u[:n_ref], stride=10)) * n / n_ref
    plant = Plant(cfg)
    t_plant = best_of(repeat, lambda: plant.simulate(u))
    print(
        f"\nreference (Python loop, N=4, 10 s scaled to 200 s) {t_ref:.3f} s = "
        f"{t_ref / t_plant:.1f}x Plant.simulate ({cfg.plant.coupling})"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[4, 8, 12])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--candidates", action="store_true")
    ap.add_argument("--reference", action="store_true")
    args = ap.parse_args()
    print_table({n: measure_n(n, args.repeat) for n in args.n})
    if args.candidates:
        candidates(args.n, args.repeat)
    if args.reference:
        reference(args.repeat)


if __name__ == "__main__":
    main()
