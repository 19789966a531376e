"""The MuJoCo model that carries the payload-and-robots team (its geometry, derived without
MuJoCo, is :mod:`carrynet.physics.geometry`).

``docs/model.md`` §6 ([A1]-[A3], [A10]). Everything is planar: the payload has slide x,
slide y and a yaw hinge; every robot has slide x and slide y. Joint ``ref`` values equal the
initial body positions, so ``qpos`` is in world coordinates (m, rad). No geom collides (``contype =
conaffinity = 0``); gravity plays no role.

``qpos`` / ``qvel`` layout (``nq = nv = 3 + 2 N``)::

    [payload x, payload y, payload yaw, robot0 x, robot0 y, robot1 x, ...]

With ``plant.coupling = "actuators"``, actuator layout (``nu = 4 N + 1``)::

    [prop0 x, prop0 y, ..., prop(N-1) y,            motors on the robot slides, ctrl = force N
     spring0 x, spring0 y, ..., spring(N-1) y,       site -> refsite spring-dampers [A10]
     yaw]                                            yaw spring-damper on the payload hinge

Sensor layout (``nsensordata = 2 N``): ``jointactuatorfrc`` of robot i's x and y slide, i.e.
the total applied force ``F_i`` (spring-damper + propulsion) in the world frame.

With ``plant.coupling = "callback"`` (default) the model has no actuators or sensors, only
``nuserdata = 2``: the compiled callback of :mod:`carrynet.physics.callback` applies every
force.
"""

from __future__ import annotations

import mujoco

from carrynet.config import PlantConfig
from carrynet.physics.geometry import ROBOT_DOF0, Geometry, geometry

#: re-exported: the geometry's names, where they lived before :mod:`carrynet.physics.geometry`
__all__ = ["ROBOT_DOF0", "Geometry", "build_model", "geometry", "model_xml"]


def _g(x: float) -> str:
    return repr(float(x))


def model_xml(
    plant: PlantConfig,
    n_robots: int,
    *,
    actuators: bool = True,
    coupling: str | None = None,
    visual: bool = True,
) -> str:
    """MJCF of the team, coupled as ``coupling`` (default ``plant.coupling``):

    - ``"actuators"``: the site/refsite spring-damper actuators, yaw actuator, propulsion
      motors and force sensors described above;
    - ``"callback"``: the bodies, joints and damping only, with ``nuserdata = 2`` for the
      compiled coupling callback (:mod:`carrynet.physics.callback`), which applies all forces.

    ``actuators=False`` gives the bare bodies/joints/damping model (any ``coupling``) used by
    the plain reference implementation (forces then come through ``qfrc_applied``).
    ``visual=False`` leaves out what only rendering needs (light, geoms, and the sites unless
    the actuators use them); the dynamics are unchanged (explicit inertias, no contacts).
    ``actuators=False, visual=False`` is the benchmark's floor: bodies, joints and damping."""
    coupling = plant.coupling if coupling is None else coupling
    if coupling not in ("actuators", "callback"):
        raise ValueError(f"coupling must be 'actuators' or 'callback', got {coupling!r}")
    geo = geometry(plant, n_robots)
    lines = _bodies_xml(plant, geo)
    if not visual:
        lines = [x for x in lines if not x.lstrip().startswith(("<light", "<geom"))]
    if not (visual or (actuators and coupling == "actuators")):  # sites: only the actuators'
        lines = [x for x in lines if not x.lstrip().startswith("<site")]
    lines.append("  </worldbody>")
    if actuators:
        lines += _coupling_xml(geo, coupling)
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


def _bodies_xml(plant: PlantConfig, geo: Geometry) -> list[str]:
    """MJCF lines from ``<mujoco>`` to the last robot body: options, payload, robots (with
    their light, geoms and sites)."""
    half = geo.box_side_m / 2.0
    hh = geo.box_height_m / 2.0
    izz = geo.box_yaw_inertia_kg_m2
    ixx = geo.box_mass_kg * (geo.box_side_m**2 + geo.box_height_m**2) / 12.0
    cb = geo.box_drag_n_s_per_m
    cr = geo.robot_drag_n_s_per_m
    robot_r = 0.15
    mr = geo.robot_mass_kg
    ir = mr * robot_r * robot_r / 2.0  # irrelevant (no robot rotation), must be positive
    lines = [
        '<mujoco model="carrynet">',
        '  <compiler angle="radian" inertiafromgeom="false"/>',
        f'  <option timestep="{_g(plant.timestep_s)}" integrator="Euler" gravity="0 0 0">',
        '    <flag contact="disable"/>',
        "  </option>",
        '  <default><geom contype="0" conaffinity="0"/></default>',
        "  <worldbody>",
        '    <light pos="0 0 6" dir="0 0 -1"/>',
        '    <geom name="ground" type="plane" size="0 0 0.1" rgba="0.85 0.85 0.8 1"/>',
        f'    <body name="payload" pos="0 0 {_g(hh)}">',
        f'      <inertial pos="0 0 0" mass="{_g(geo.box_mass_kg)}"'
        f' diaginertia="{_g(ixx)} {_g(ixx)} {_g(izz)}"/>',
        f'      <joint name="payload_x" type="slide" axis="1 0 0" damping="{_g(cb)}"/>',
        f'      <joint name="payload_y" type="slide" axis="0 1 0" damping="{_g(cb)}"/>',
        '      <joint name="payload_yaw" type="hinge" axis="0 0 1"/>',
        f'      <geom name="box" type="box" size="{_g(half)} {_g(half)} {_g(hh)}"'
        ' rgba="0.8 0.55 0.3 1"/>',
    ]
    for i, (ax, ay) in enumerate(geo.attach_b_m):
        lines.append(f'      <site name="attach{i}" pos="{_g(ax)} {_g(ay)} 0" size="0.03"/>')
    lines.append("    </body>")
    for i, (ax, ay) in enumerate(geo.attach_b_m):
        lines += [
            f'    <body name="robot{i}" pos="{_g(ax)} {_g(ay)} {_g(hh)}">',
            f'      <inertial pos="0 0 0" mass="{_g(mr)}"'
            f' diaginertia="{_g(ir)} {_g(ir)} {_g(ir)}"/>',
            f'      <joint name="robot{i}_x" type="slide" axis="1 0 0" ref="{_g(ax)}"'
            f' damping="{_g(cr)}"/>',
            f'      <joint name="robot{i}_y" type="slide" axis="0 1 0" ref="{_g(ay)}"'
            f' damping="{_g(cr)}"/>',
            f'      <geom type="cylinder" size="{robot_r} {_g(hh + 0.02)}"'
            ' rgba="0.2 0.4 0.8 0.8"/>',
            f'      <site name="robot{i}" pos="0 0 0" size="0.03"/>',
            "    </body>",
        ]
    return lines


def _coupling_xml(geo: Geometry, coupling: str) -> list[str]:
    """MJCF lines of the coupling elements after ``</worldbody>``."""
    if coupling == "callback":
        return ['  <size nuserdata="2"/>']
    kp, kd = geo.kp_n_per_m, geo.kd_n_s_per_m
    lines = ["  <actuator>"]
    for i in range(geo.n_robots):
        for ax in "xy":
            lines.append(f'    <motor name="prop{i}_{ax}" joint="robot{i}_{ax}" gear="1"/>')
    for i in range(geo.n_robots):
        for ax, gear in (("x", "1 0 0 0 0 0"), ("y", "0 1 0 0 0 0")):
            lines.append(
                f'    <general name="spring{i}_{ax}" site="robot{i}" refsite="attach{i}"'
                f' gear="{gear}" gainprm="0" biastype="affine"'
                f' biasprm="0 {_g(-kp)} {_g(-kd)}"/>'
            )
    lines.append(
        '    <general name="yaw" joint="payload_yaw" gainprm="0" biastype="affine"'
        f' biasprm="0 {_g(-geo.kpsi_n_m_per_rad)} {_g(-kd)}"/>'
    )
    lines += ["  </actuator>", "  <sensor>"]
    for i in range(geo.n_robots):
        for ax in "xy":
            lines.append(f'    <jointactuatorfrc name="force{i}_{ax}" joint="robot{i}_{ax}"/>')
    lines.append("  </sensor>")
    return lines


def build_model(
    plant: PlantConfig,
    n_robots: int,
    *,
    actuators: bool = True,
    coupling: str | None = None,
    visual: bool = True,
) -> mujoco.MjModel:
    """Compile :func:`model_xml`."""
    xml = model_xml(plant, n_robots, actuators=actuators, coupling=coupling, visual=visual)
    return mujoco.MjModel.from_xml_string(xml)
