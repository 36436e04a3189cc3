"""World + attendant robot -> MJCF (MuJoCo XML) for the MJX physics backend.

What the model contains (all lengths in metres, masses in kg, the world frame of :mod:`attend_jax.sim.world`)
-------------------------------------------------------------------------------------------------------
* **Floor**: an infinite plane at z = 0 (collides only with the robot's wheels and casters).
* **Walls**: one box per wall segment, centred on the segment, half-sizes
  (length/2, ``wall_half_thickness``, WALL_HEIGHT/2), standing on the floor.  The analytic LIDAR treats a
  wall as a zero-thickness segment; a box face lies ``wall_half_thickness`` in front of it, so a beam at
  incidence angle a (from the wall normal) reads ``wall_half_thickness / cos(a)`` short (0.2 mm head-on).
* **Static discs** (pillars, then chair bodies, the order of :meth:`World.all_discs`): vertical capsules of
  the disc radius whose cylindrical part spans z in [0, height].  ``mjx.ray`` has no cylinder routine and MJX
  has no (cylinder, box) collision, but a horizontal ray or a vertical capsule meets a capsule's cylindrical
  part exactly as it would meet the cylinder, and (capsule, capsule) collision is exact: a capsule is the
  cylinder everywhere the robot and the LIDAR can touch it.  Each disc is a mocap body so that per-episode
  jitter (``env.obstacle_jitter_m``) is data (``mocap_pos``), not a new model.
* **People**: ``max_people`` mocap bodies, each a vertical capsule of ``MJXRobotSpec.person_radius`` (0.25 m) whose
  cylindrical part spans z in [0, ``person_height``]; moved kinematically every substep from the social-force
  positions.  Inactive slots are parked ``PARK_Z`` below the floor, out of every ray and contact.
* **Robot** (paper Fig. 9, differential drive): a chassis body on four joints (slide x, slide y, slide z and
  a yaw hinge: it translates, rises/sinks on its contacts and turns, but cannot roll or pitch - a low, wide
  base that never tips).  Its collision shape is a vertical capsule of ``robot_cfg.radius`` (0.30 m) whose
  cylindrical part spans ``chassis_z`` (so its horizontal section is the SPEC's 0.30 m disc).  Two driven
  wheels (sphere geoms on hinge joints about the body y axis, ``track`` apart) are velocity-servoed with a
  torque limit; two frictionless caster spheres (``condim = 1``) front and back carry the rest of the weight.
  Two LRF sites sit on opposite corners (front-left and rear-right, ``lrf_offset`` from the centre on the
  diagonals, ``lrf_height`` above the floor), each facing outwards along its diagonal and covering 270 deg.

Collision filtering (contype / conaffinity bits; a pair collides if ``ct1 & ca2 or ct2 & ca1``):
chassis (1, 2), walls/discs/people (2, 1), floor (4, 0), wheels and casters (0, 4).  So the chassis touches
walls, discs and people; wheels and casters touch the floor; nothing else collides (obstacles never collide
with each other, which also keeps MJX from generating useless pairs).

Ray groups (``geom_group``): walls, discs and people are group 0 (what the LIDAR sees); the robot is
group 1 and the floor group 2, both excluded from the scan.

Numbers (``MJXRobotSpec`` defaults; see the derivations there): total robot mass 32 kg (chassis 30 kg as a
solid 0.30 m cylinder, I_zz = 1.35 kg m^2, two 1 kg wheels), wheel radius 0.08 m, track 0.40 m, wheel torque
limit 1.31 N m -> linear acceleration limit 1.0 m/s^2 and on-the-spot angular acceleration limit 4.5 rad/s^2.
Both wheels share the torque limit, so while the robot accelerates at the linear limit it cannot also
change its yaw rate (the motors saturate, as on a real base without a software acceleration profile).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from attend_jax.config import RobotConfig
from attend_jax.sim.world import WALL_HEIGHT, World

#: m, parked (inactive) people sit this far below the floor: no horizontal ray and no contact reaches them
PARK_Z = -50.0

#: contype / conaffinity bits (see the module docstring)
_CHASSIS_BITS = (1, 2)
_OBSTACLE_BITS = (2, 1)
_FLOOR_BITS = (4, 0)
_WHEEL_BITS = (0, 4)

#: geom groups (the LIDAR scans group 0 only)
GROUP_SCAN, GROUP_ROBOT, GROUP_FLOOR = 0, 1, 2

GRAVITY = 9.81  # m/s^2


@dataclass(frozen=True)
class MJXRobotSpec:
    """Static build parameters of the MJX robot and world model (changing one rebuilds the model).

    The torque limit of the wheel servos is derived from ``max_linear_accel`` (see :meth:`wheel_torque`)
    so the acceleration limit is a physical consequence of mass, wheel radius and motor torque.
    """

    chassis_mass: float = 30.0  # kg, chassis + battery + computer (a small service robot)
    wheel_mass: float = 1.0  # kg, each driven wheel
    wheel_radius: float = 0.08  # m
    track: float = 0.40  # m, distance between the driven wheels' contact points
    caster_radius: float = 0.04  # m, caster spheres, 0.2 m ahead of / behind the axle
    caster_offset: float = 0.20  # m, caster distance from the axle along the body x axis
    chassis_z: tuple[float, float] = (0.15, 0.60)  # m, z range of the chassis capsule's cylindrical part
    max_linear_accel: float = 1.0  # m/s^2, acceleration limit that the wheel torque limit produces
    servo_time_const: float = 0.05  # s, velocity-servo time constant below the torque limit (sets kv)
    wheel_friction: float = 1.0  # Coulomb friction wheel-floor (rubber on floor)
    lrf_offset: float = 0.25  # m, distance of each LRF from the centre, on the +45 / -135 deg diagonals
    lrf_height: float = 0.35  # m above the floor (below chair / pillar / person tops)
    lrf_fov: float = 1.5 * math.pi  # rad, 270 deg per LRF (Hokuyo UST-20LX)
    person_height: float = 1.6  # m, cylindrical part of the person capsule (the LRF only needs it > lrf_height)
    person_radius: float = 0.25  # m, person capsule radius (the env passes people.radius, SPEC 0.25 m)
    wall_half_thickness: float = 2.0e-4  # m, half thickness of the wall boxes (see module docstring)
    timestep: float = 0.01  # s, physics step; n_substeps = round(dt / timestep) per control period
    max_geom_pairs: int = 4  # MJX broadphase: nearest pairs per geom-type group checked for contact

    @property
    def total_mass(self) -> float:
        """kg, chassis + both wheels."""
        return self.chassis_mass + 2.0 * self.wheel_mass

    @property
    def wheel_inertia(self) -> float:
        """kg m^2 about the axle, solid sphere 2/5 m r^2."""
        return 0.4 * self.wheel_mass * self.wheel_radius ** 2

    def chassis_inertia(self, radius: float) -> tuple[float, float, float]:
        """kg m^2 principal inertia of the chassis as a solid cylinder of ``radius`` over ``chassis_z``."""
        h = self.chassis_z[1] - self.chassis_z[0]
        izz = 0.5 * self.chassis_mass * radius ** 2
        ixx = self.chassis_mass * (3.0 * radius ** 2 + h ** 2) / 12.0
        return ixx, ixx, izz

    def wheel_torque(self) -> float:
        """N m per wheel: ``a_max * M_eff * r / 2``, M_eff = M + 2 I_w / r^2 (wheel spin adds inertia).

        Defaults: M_eff = 32 + 2 * 0.00256 / 0.0064 = 32.8 kg, so 1.0 * 32.8 * 0.08 / 2 = 1.31 N m.
        """
        m_eff = self.total_mass + 2.0 * self.wheel_inertia / self.wheel_radius ** 2
        return self.max_linear_accel * m_eff * self.wheel_radius / 2.0

    def max_angular_accel(self, radius: float) -> float:
        """rad/s^2 reached at the torque limit turning on the spot: ``2 tau (b/2) / (r I_eff)``.

        I_eff = I_zz + 2 m_w (b/2)^2 + 2 I_w (b/2)^2 / r^2; defaults 1.35 + 0.08 + 0.032 = 1.46 kg m^2, so
        2 * 1.31 * 0.2 / (0.08 * 1.46) = 4.5 rad/s^2.
        """
        half = 0.5 * self.track
        i_eff = self.chassis_inertia(radius)[2] + 2.0 * self.wheel_mass * half ** 2 \
            + 2.0 * self.wheel_inertia * half ** 2 / self.wheel_radius ** 2
        return 2.0 * self.wheel_torque() * half / (self.wheel_radius * i_eff)

    def servo_kv(self) -> float:
        """N m s/rad velocity gain: the inertia one wheel drives (M_eff r^2 / 2) over the time constant."""
        m_eff = self.total_mass + 2.0 * self.wheel_inertia / self.wheel_radius ** 2
        return 0.5 * m_eff * self.wheel_radius ** 2 / self.servo_time_const

    def lrf_sites(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(x, y, axis yaw) of the two LRFs in the robot frame: front-left facing +45 deg, rear-right -135 deg."""
        a = self.lrf_offset / math.sqrt(2.0)
        return (a, a, 0.25 * math.pi), (-a, -a, -0.75 * math.pi)


def _f(*xs: float) -> str:
    return " ".join(f"{x:.9g}" for x in xs)


def world_to_mjcf(world: World, robot_cfg: RobotConfig, max_people: int,
                  spec: MJXRobotSpec | None = None, lrf_at_centre: bool = False) -> str:
    """Build the MJCF XML of ``world`` with the attendant robot and ``max_people`` person mocap bodies.

    Args:
        world: a validated world (walls (S, 4), discs and chairs via :meth:`World.all_discs`).
        robot_cfg: gives the chassis radius [m].
        max_people: P person slots (slot 0 the target), each a mocap capsule ``person_<p>``.
        spec: static robot/world build parameters (default :class:`MJXRobotSpec`).
        lrf_at_centre: put both LRF sites at the robot centre (for exact comparisons with the analytic
            centre-frame raycast; the sites keep their axes).

    Returns:
        The XML string.  Geoms are named ``wall_<i>``, ``disc_<j>``, ``person_<p>``; bodies ``robot``,
        ``wheel_l``, ``wheel_r``, ``disc_<j>``, ``person_<p>``; sites ``lrf_0`` (front-left), ``lrf_1``.
    """
    s = spec or MJXRobotSpec()
    r = float(robot_cfg.radius)
    rw = s.wheel_radius
    half_h = 0.5 * WALL_HEIGHT
    ixx, iyy, izz = s.chassis_inertia(r)
    tau = s.wheel_torque()
    kv = s.servo_kv()
    out: list[str] = []
    a = out.append
    a(f'<mujoco model="attend_{world.name}">')
    a('  <compiler angle="radian"/>')  # every euler below is in radians (MJCF's default is degrees)
    # implicitfast: the velocity servo's damping (kv) is integrated implicitly, stable at 10 ms steps
    a(f'  <option timestep="{s.timestep:.9g}" integrator="implicitfast" cone="pyramidal" gravity="0 0 {-GRAVITY}"/>')
    a(f'  <custom><numeric name="max_geom_pairs" data="{int(s.max_geom_pairs)}"/></custom>')
    a('  <asset><material name="grey" rgba="0.6 0.6 0.6 1"/><material name="robot" rgba="0.2 0.4 0.8 1"/>'
      '<material name="person" rgba="0.9 0.5 0.2 1"/></asset>')
    a('  <worldbody>')
    fl, wh, ob, ch = _FLOOR_BITS, _WHEEL_BITS, _OBSTACLE_BITS, _CHASSIS_BITS
    a(f'    <geom name="floor" type="plane" size="0 0 1" group="{GROUP_FLOOR}" material="grey" condim="1" '
      f'friction="{s.wheel_friction} 0.005 0.0001" contype="{fl[0]}" conaffinity="{fl[1]}"/>')
    for i, (x1, y1, x2, y2) in enumerate(np.asarray(world.walls, dtype=np.float64)):
        length = math.hypot(x2 - x1, y2 - y1)
        yaw = math.atan2(y2 - y1, x2 - x1)
        a(f'    <geom name="wall_{i}" type="box" pos="{_f(0.5 * (x1 + x2), 0.5 * (y1 + y2), half_h)}" '
          f'euler="0 0 {yaw:.9g}" size="{_f(0.5 * length, s.wall_half_thickness, half_h)}" '
          f'group="{GROUP_SCAN}" material="grey" contype="{ob[0]}" conaffinity="{ob[1]}"/>')
    for j, (x, y, rad, height) in enumerate(np.asarray(world.all_discs(), dtype=np.float64)):
        a(f'    <body name="disc_{j}" mocap="true" pos="{_f(x, y, 0.5 * height)}">'
          f'<geom name="disc_{j}" type="capsule" size="{_f(rad, 0.5 * height)}" group="{GROUP_SCAN}" '
          f'material="grey" contype="{ob[0]}" conaffinity="{ob[1]}"/></body>')
    ph = 0.5 * s.person_height
    for p in range(max_people):
        a(f'    <body name="person_{p}" mocap="true" pos="{_f(0.0, 0.0, PARK_Z)}">'
          f'<geom name="person_{p}" type="capsule" size="{_f(s.person_radius, ph)}" group="{GROUP_SCAN}" '
          f'material="person" contype="{ob[0]}" conaffinity="{ob[1]}"/></body>')
    # the robot body frame sits at axle height, so wheel centres are at its origin
    cz = 0.5 * (s.chassis_z[0] + s.chassis_z[1]) - rw
    chl = 0.5 * (s.chassis_z[1] - s.chassis_z[0])
    a(f'    <body name="robot" pos="0 0 {rw:.9g}">')
    a(f'      <inertial pos="0 0 0" mass="{s.chassis_mass:.9g}" diaginertia="{_f(ixx, iyy, izz)}"/>')
    a('      <joint name="x" type="slide" axis="1 0 0"/><joint name="y" type="slide" axis="0 1 0"/>'
      '<joint name="z" type="slide" axis="0 0 1"/><joint name="yaw" type="hinge" axis="0 0 1"/>')
    a(f'      <geom name="chassis" type="capsule" pos="0 0 {cz:.9g}" size="{_f(r, chl)}" mass="0" '
      f'group="{GROUP_ROBOT}" material="robot" contype="{ch[0]}" conaffinity="{ch[1]}"/>')
    cr = s.caster_radius
    for k, sx in enumerate((s.caster_offset, -s.caster_offset)):
        # frictionless casters: condim 1 on both caster and floor gives a normal-only contact
        a(f'      <geom name="caster_{k}" type="sphere" size="{cr:.9g}" pos="{_f(sx, 0.0, cr - rw)}" mass="0" '
          f'condim="1" group="{GROUP_ROBOT}" material="robot" contype="{wh[0]}" conaffinity="{wh[1]}"/>')
    for k, (x, y, yaw) in enumerate(s.lrf_sites()):
        if lrf_at_centre:
            x, y = 0.0, 0.0
        a(f'      <site name="lrf_{k}" pos="{_f(x, y, s.lrf_height - rw)}" euler="0 0 {yaw:.9g}" size="0.03"/>')
    iw = s.wheel_inertia
    for name, sy in (("wheel_l", 0.5 * s.track), ("wheel_r", -0.5 * s.track)):
        a(f'      <body name="{name}" pos="{_f(0.0, sy, 0.0)}">')
        a(f'        <inertial pos="0 0 0" mass="{s.wheel_mass:.9g}" diaginertia="{_f(iw, iw, iw)}"/>')
        a(f'        <joint name="{name}" type="hinge" axis="0 1 0"/>')
        a(f'        <geom name="{name}" type="sphere" size="{rw:.9g}" mass="0" condim="3" '
          f'friction="{s.wheel_friction} 0.005 0.0001" group="{GROUP_ROBOT}" material="robot" '
          f'contype="{wh[0]}" conaffinity="{wh[1]}"/>')
        a('      </body>')
    a('    </body>')
    a('  </worldbody>')
    a('  <actuator>')
    for name in ("wheel_l", "wheel_r"):
        a(f'    <velocity name="{name}" joint="{name}" kv="{kv:.9g}" forcelimited="true" '
          f'forcerange="{_f(-tau, tau)}"/>')
    a('  </actuator>')
    a('</mujoco>')
    return "\n".join(out) + "\n"
