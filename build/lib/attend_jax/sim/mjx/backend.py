"""The MJX simulation step: a drop-in for the robot integration + collision part of ``sim.physics_step``.

One :meth:`MJXBackend.step` = one control period ``dt`` (0.1 s) = ``n_substeps`` MuJoCo steps of
``dt / n_substeps``.  Per call:

1. the command (v [m/s], omega [rad/s]) becomes wheel-speed targets by the differential-drive inverse
   kinematics ``w_l = (v - omega b/2) / r``, ``w_r = (v + omega b/2) / r`` (b track, r wheel radius); the
   velocity servos track them within their torque limit, so the robot accelerates at most ~1.0 m/s^2 and
   ~4.5 rad/s^2 (see :class:`attend_jax.sim.mjx.mjcf.MJXRobotSpec`);
2. the people's mocap capsules move linearly from their previous to their new social-force positions over the
   substeps (a person appearing from / going to the parking spot jumps at once instead of sweeping across
   the world);
3. ``collided`` is True if, at the start of any substep after the first or at the end of the period, MuJoCo
   reports a contact between the chassis and a wall, disc or person with distance < 0 (penetration).  The
   chassis is the SPEC's 0.30 m disc in plan view, so this is the SPEC's overlap test, evaluated on the
   physical trajectory (the robot is stopped by what it hits instead of passing through it);
4. the returned data has its kinematics (``geom_xpos``, ``site_xpos``) at the final state, ready for
   :func:`attend_jax.sim.mjx.lidar.mjx_raycast`.

Everything is written for one environment; ``jax.vmap`` :meth:`step` / :meth:`reset` over a batch of
``mjx.Data`` (the model is shared and closed over).
"""

from __future__ import annotations

import contextlib
import io

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from attend_jax.config import RobotConfig
from attend_jax.sim.mjx.mjcf import PARK_Z, MJXRobotSpec, world_to_mjcf
from attend_jax.sim.world import World, WorldSizes

with contextlib.redirect_stdout(io.StringIO()):  # mujoco.mjx prints "Failed to import warp" on stdout
    from mujoco import mjx

HIT_NONE, HIT_STATIC, HIT_TARGET, HIT_OTHER = 0, 1, 2, 3  # the same codes as attend_jax.sim.step


def _wrap(a: jax.Array) -> jax.Array:
    return (a + jnp.pi) % (2.0 * jnp.pi) - jnp.pi


class MJXBackend:
    """A compiled MJX model of one world with the robot and ``max_people`` person slots.

    Attributes (static, numpy / Python):
        mj_model: the ``mujoco.MjModel``; model: its ``mjx.Model`` (closed over by the pure methods).
        spec: build parameters; n_substeps: MuJoCo steps per control period; dt: the period [s].
        n_walls, n_discs, max_people: real wall / disc counts and person slots of the model.
        geom_hit: (ngeom,) int32 raw hit index of each geom in the padded layout of ``sim.sense``
            (wall i -> i, disc j -> S + j, person p -> S + C + p with S, C the padded sizes; others -1).
        geom_kind: (ngeom,) int32 HIT_* code of each geom.
    """

    def __init__(self, world: World, spec: MJXRobotSpec | None = None, *, robot_cfg: RobotConfig | None = None,
                 max_people: int = 12, sizes: WorldSizes | None = None, dt: float = 0.1,
                 lrf_at_centre: bool = False) -> None:
        self.spec = spec or MJXRobotSpec()
        self.robot_cfg = robot_cfg or RobotConfig()
        sizes = sizes or WorldSizes()
        self.max_people = int(max_people)
        self.dt = float(dt)
        self.n_substeps = max(1, int(round(self.dt / self.spec.timestep)))
        self.xml = world_to_mjcf(world, self.robot_cfg, self.max_people, self.spec, lrf_at_centre=lrf_at_centre)
        m = mujoco.MjModel.from_xml_string(self.xml)
        m.opt.timestep = self.dt / self.n_substeps
        self.mj_model = m
        self.model = mjx.put_model(m)
        self.n_walls = len(world.walls)
        self.n_discs = len(world.all_discs())
        if self.n_walls > sizes.max_walls or self.n_discs > sizes.max_discs:
            raise ValueError(f"{world.path}: {self.n_walls} walls / {self.n_discs} discs exceed the padded "
                             f"sizes {sizes.max_walls} / {sizes.max_discs}")

        def gid(name: str) -> int:
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)

        def bid(name: str) -> int:
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)

        hit = np.full(m.ngeom, -1, np.int32)
        kind = np.full(m.ngeom, HIT_NONE, np.int32)
        for i in range(self.n_walls):
            hit[gid(f"wall_{i}")], kind[gid(f"wall_{i}")] = i, HIT_STATIC
        for j in range(self.n_discs):
            hit[gid(f"disc_{j}")], kind[gid(f"disc_{j}")] = sizes.max_walls + j, HIT_STATIC
        for p in range(self.max_people):
            g = gid(f"person_{p}")
            hit[g] = sizes.max_walls + sizes.max_discs + p
            kind[g] = HIT_TARGET if p == 0 else HIT_OTHER
        self.geom_hit, self.geom_kind = hit, kind
        self.chassis_geom = gid("chassis")
        self.robot_bodies = (bid("robot"), bid("wheel_l"), bid("wheel_r"))
        self.disc_mocap = np.array([m.body_mocapid[bid(f"disc_{j}")] for j in range(self.n_discs)], np.int32)
        self.person_mocap = np.array([m.body_mocapid[bid(f"person_{p}")] for p in range(self.max_people)],
                                     np.int32)
        self.disc_z = np.array([m.body_pos[bid(f"disc_{j}")][2] for j in range(self.n_discs)], np.float32)
        self.person_z = float(0.5 * self.spec.person_height)
        jq = lambda n: int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)])  # noqa: E731
        self.q_x, self.q_y, self.q_z, self.q_yaw = jq("x"), jq("y"), jq("z"), jq("yaw")
        self._template = mjx.make_data(self.model)

    # ------------------------------------------------------------------------------------------------------
    def _mocap_people(self, people_pos: jax.Array, people_active: jax.Array | None) -> jax.Array:
        """(P, 2) positions (+ mask) -> (P, 3) mocap positions, inactive parked below the floor."""
        z = jnp.full((self.max_people, 1), self.person_z, jnp.float32)
        pos = jnp.concatenate([jnp.asarray(people_pos, jnp.float32), z], axis=1)
        if people_active is None:
            return pos
        park = jnp.array([0.0, 0.0, PARK_Z], jnp.float32)
        return jnp.where(jnp.asarray(people_active)[:, None], pos, park)

    def _contact_hit(self, d: mjx.Data) -> jax.Array:
        """() bool: a chassis contact with penetration (dist < 0); the chassis only collides with obstacles."""
        c = d._impl.contact
        on_chassis = (c.geom[:, 0] == self.chassis_geom) | (c.geom[:, 1] == self.chassis_geom)
        return jnp.any(on_chassis & (c.dist < 0.0))

    def pose(self, d: mjx.Data) -> jax.Array:
        """(3,) float32 x [m], y [m], yaw [rad] in [-pi, pi) of the robot centre."""
        q = d.qpos
        return jnp.stack([q[self.q_x], q[self.q_y], _wrap(q[self.q_yaw])]).astype(jnp.float32)

    def velocity(self, d: mjx.Data) -> jax.Array:
        """(2,) float32 measured forward speed [m/s] and yaw rate [rad/s] of the chassis."""
        qv = d.qvel
        yaw = d.qpos[self.q_yaw]
        # no free / ball joints: every joint has one qpos and one dof, so the addresses coincide
        v = jnp.cos(yaw) * qv[self.q_x] + jnp.sin(yaw) * qv[self.q_y]
        return jnp.stack([v, qv[self.q_yaw]]).astype(jnp.float32)

    def reset(self, pose: jax.Array, people_pos: jax.Array, people_active: jax.Array | None = None,
              disc_xy: jax.Array | None = None) -> mjx.Data:
        """Fresh data with the robot at rest at ``pose`` (3,), people at ``people_pos`` (P, 2) [m].

        ``disc_xy`` (C_real, 2) overrides the static discs' centres (per-episode jitter); default the world's.
        """
        d = self._template
        qpos = d.qpos.at[self.q_x].set(pose[0]).at[self.q_y].set(pose[1]).at[self.q_yaw].set(pose[2])
        mocap = d.mocap_pos.at[self.person_mocap].set(self._mocap_people(people_pos, people_active))
        if disc_xy is not None and self.n_discs:
            dz = jnp.asarray(self.disc_z)[:, None]
            mocap = mocap.at[self.disc_mocap].set(jnp.concatenate([jnp.asarray(disc_xy, jnp.float32), dz], 1))
        d = d.replace(qpos=qpos, mocap_pos=mocap)
        # kinematics only (geom/site poses for the first scan): the first mjx.step runs the full forward pass
        return mjx.kinematics(self.model, d)

    def wheel_targets(self, cmd: jax.Array) -> jax.Array:
        """(2,) command (v [m/s], omega [rad/s]) -> (2,) wheel speeds (left, right) [rad/s]."""
        half = 0.5 * self.spec.track
        v, w = cmd[0], cmd[1]
        return jnp.stack([v - w * half, v + w * half]) / self.spec.wheel_radius

    def step(self, d: mjx.Data, cmd: jax.Array, people_pos: jax.Array, dt: jax.Array | float | None = None,
             people_active: jax.Array | None = None) -> tuple[mjx.Data, jax.Array, jax.Array]:
        """Advance one control period.

        Args:
            d: the env's mjx.Data (from :meth:`reset` or a previous step).
            cmd: (2,) float32 (v [m/s], omega [rad/s]).
            people_pos: (P, 2) float32 people positions at the END of the period [m] (social-force output).
            dt: control period [s] (traced is fine); default the backend's ``dt``.  The substep count is static.
            people_active: (P,) bool, False slots are parked (default all active).

        Returns:
            (new data, pose (3,) float32 x, y, yaw in [-pi, pi), collided () bool).
        """
        m = self.model
        if dt is not None:
            m = m.replace(opt=m.opt.replace(timestep=jnp.asarray(dt, jnp.float32) / self.n_substeps))
        d = d.replace(ctrl=self.wheel_targets(jnp.asarray(cmd, jnp.float32)).astype(d.ctrl.dtype))
        start = d.mocap_pos[self.person_mocap]
        goal = self._mocap_people(people_pos, people_active)
        jump = (start[:, 2] < 0.5 * PARK_Z) | (goal[:, 2] < 0.5 * PARK_Z)
        n = self.n_substeps

        def substep(carry, i):
            dd, col = carry
            frac = (i + 1).astype(jnp.float32) / n
            pos = jnp.where(jump[:, None], goal, start + frac * (goal - start))
            dd = dd.replace(mocap_pos=dd.mocap_pos.at[self.person_mocap].set(pos))
            dd = mjx.step(m, dd)
            # contacts of mjx.step are those of the state at the substep's start; skip the first (= last
            # period's end, already reported)
            col = col | ((i > 0) & self._contact_hit(dd))
            return (dd, col), None

        (d, col), _ = jax.lax.scan(substep, (d, jnp.bool_(False)), jnp.arange(n))
        d = mjx.kinematics(m, d)
        d = mjx.collision(m, d)
        col = col | self._contact_hit(d)
        return d, self.pose(d), col
