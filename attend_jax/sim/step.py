"""The simulation step without observation or reward: robot, people, LIDAR, detector and episode events.

Everything here is a pure function of one environment; :mod:`attend_jax.env.env` adds the observation, the
reward and the auto-reset, and vmaps.  Order of one step (``dt`` = one control period):

1. the robot integrates its command exactly (:func:`attend_jax.sim.robot.unicycle_step`);
2. walkers advance their waypoints, the target's scenario gives its goal direction, the social force
   (walls, static discs, other people, the robot) accelerates everybody not held by a scenario, and people
   are integrated;
3. the scenario machine advances (arrivals, dwells, sitting, ground-truth user state);
4. the LIDAR scans walls, static discs and person discs from the robot's new pose;
5. the detector reports every person hit by at least one beam (noisy tracks);
6. events: collision (the robot disc overlaps a wall, a static disc or a person disc), lost (the target
   not observed for ``lost_after_s``; observed = part of its disc inside the local-map window and at least
   one beam hits it), goal (the scenario's), time limit (truncation, never terminal).

Backends (``EnvStatic.backend``, a static string: the Python ``if`` below picks one at trace time, so the
kinematic program is exactly the one without the switch):

* ``kinematic`` (default): steps 1, 4 and 6's collision as written above.
* ``mjx``: the robot is a MuJoCo rigid body (:class:`attend_jax.sim.mjx.MJXBackend`, one compiled model per
  world, passed to :func:`reset_physics` / :func:`physics_step` / :func:`sense` as ``mjx_backend``; its
  ``mjx.Data`` lives in ``EnvState.mjx_data``).  Step 2 runs first on the kinematic *prediction* of the robot
  pose and velocity (the people react to where the commanded robot would be; the social force is a model of
  intent, not of contact); then the MJX period integrates the robot against walls, discs and the people's
  mocap capsules (moved from their old to their new positions over the substeps), giving the robot's pose
  and the collision event (a chassis contact with penetration at any substep, so the robot is stopped by
  what it hits instead of passing through it); step 4 is :func:`attend_jax.sim.mjx.lidar.mjx_raycast` (the two
  corner LRFs merged into the same 360-degree beam layout and raw hit indices).  Noise, heights,
  visibility, the detector and the other events are shared code.  The walls of the MJX model are baked in,
  so with ``mjx`` the params' world must be the world the backend was built from (no mixed-world batches);
  the static discs' per-episode jitter is data (mocap positions) and works as in the kinematic backend.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from attend_jax import rng
from attend_jax.sensing import lidar
from attend_jax.sensing.perception import Detections, PerceptionParams, detect, init_tracks
from attend_jax.sim import people as crowd
from attend_jax.sim import replay, scenarios
from attend_jax.sim.params import EnvStatic, SimParams
from attend_jax.sim.robot import RobotParams, to_body_frame, unicycle_step, wrap_angle
from attend_jax.sim.social_force import SocialForceParams, integrate_people, social_force, social_force_autodiff
from attend_jax.sim.types import EnvState, PeopleState, RobotState, TargetState, WorldArrays
from attend_jax.sim.world import WALL_HEIGHT

if TYPE_CHECKING:  # the MJX backend imports mujoco; the kinematic path never does
    from attend_jax.sim.mjx import MJXBackend

HIT_NONE, HIT_STATIC, HIT_TARGET, HIT_OTHER = 0, 1, 2, 3


@struct.dataclass
class PhysicsParams:
    """Traced params of the simulation (everything but rewards)."""

    world: WorldArrays
    sim: SimParams
    robot: RobotParams
    social: SocialForceParams
    perception: PerceptionParams
    #: the lanes of a replayed real crowd (attend_jax.sim.replay.ReplayArrays); None without one
    replay: object = None


@struct.dataclass
class Events:
    collision: jax.Array  # () bool
    lost: jax.Array  # () bool
    goal: jax.Array  # () bool
    time_limit: jax.Array  # () bool
    observed: jax.Array  # () bool the target was observed this step


@struct.dataclass
class Sensing:
    """What the robot senses after a step (input of the observation builders)."""

    ranges: jax.Array  # (B,) float32 [m]
    hit: jax.Array  # (B,) int32 raw hit index (see EnvState.hit)
    hit_kind: jax.Array  # (B,) int32 0 none, 1 wall/static, 2 target, 3 other person
    hit_height: jax.Array  # (B,) float32 height of what was hit [m] (0 for none)
    visible: jax.Array  # (P,) bool person hit by >= 1 beam
    det: Detections  # detector output (world frame)


def _jitter_discs(key: jax.Array, world: WorldArrays, jitter: jax.Array) -> jax.Array:
    """Static discs with uniform position jitter (pillars only; chairs stay where their seat is)."""
    d = jax.random.uniform(key, world.discs[:, :2].shape, minval=-1.0, maxval=1.0) * jitter
    d = jnp.where(world.disc_is_chair[:, None], 0.0, d)
    return world.discs.at[:, :2].add(d)


def _check_backend(static: EnvStatic, mjx_backend: MJXBackend | None) -> bool:
    """True for the MJX backend (static); raises ValueError if it was asked for without a model."""
    if static.backend == "mjx":
        if mjx_backend is None:
            raise ValueError("sim.backend 'mjx' needs the compiled model: pass mjx_backend= (AttendEnv does)")
        return True
    if static.backend != "kinematic":
        raise ValueError(f"sim.backend: unknown {static.backend!r}")
    return False


def _hit_people(person: jax.Array, n_people: int) -> jax.Array:
    """(n_people,) bool: person p is hit by at least one beam (``person`` (n_beams,) int32: the hit person's
    slot, negative for a beam that hit none).  For up to 31 people one OR-reduction of per-beam bit masks
    over the beams; the (P, beams) comparison it replaces was materialised and cost ~10 ms per 4096 scans
    (of a ~150 ms env step), the bit mask ~1 ms.  The same booleans either way."""
    pid = jnp.arange(n_people)
    if n_people > 31:
        return jnp.any(person[None, :] == pid[:, None], axis=1)
    bits = jnp.where(person >= 0, jnp.left_shift(jnp.int32(1), jnp.clip(person, 0, 30)), 0).astype(jnp.int32)
    seen = jax.lax.reduce(bits, np.int32(0), jax.lax.bitwise_or, (0,))
    return (jnp.right_shift(seen, pid) & 1) == 1


def sense(key: jax.Array, pose: jax.Array, ppl: PeopleState, discs: jax.Array, tracks: object,
          p: PhysicsParams, static: EnvStatic, mjx_backend: MJXBackend | None = None,
          mjx_data: object = None) -> tuple[Sensing, object]:
    """Raycast from ``pose`` and run the detector.

    With ``static.backend == "mjx"`` the scan is ``mjx_raycast`` of ``mjx_data`` (the env's mjx.Data with
    current kinematics, whose robot pose is ``pose``) through ``mjx_backend``; ``discs`` and ``ppl.pos`` are
    then only used for heights, visibility and the detector (the model already holds them)."""
    w, sp = p.world, p.sim
    k_noise, k_det = jax.random.split(key)
    n_s, n_c = w.walls.shape[0], discs.shape[0]
    if _check_backend(static, mjx_backend):
        from attend_jax.sim.mjx.lidar import mjx_raycast

        # the same raw hit layout (wall i, S + disc j, S + C + person p, -1 none) as lidar.raycast
        ranges, _, hit = mjx_raycast(mjx_backend, mjx_data, static.n_beams, sp.lidar_max_range,
                                     sp.lidar_min_range)
    else:
        pdiscs = jnp.concatenate([ppl.pos, jnp.full((static.max_people, 1), sp.person_radius)], axis=1)
        all_discs = jnp.concatenate([discs, pdiscs], axis=0)
        mask = jnp.concatenate([w.disc_mask, ppl.active])
        ranges, hit = lidar.raycast(pose, w.walls, all_discs, static.n_beams, sp.lidar_max_range,
                                    wall_mask=w.wall_mask, disc_mask=mask, min_range=sp.lidar_min_range)
    if static.lidar_noise:
        noisy = ranges + sp.lidar_noise_std * rng.normal(k_noise, ranges.shape)  # jax.random.normal's bits
        ranges = jnp.where(hit >= 0, jnp.clip(noisy, sp.lidar_min_range, sp.lidar_max_range), ranges)
    person = hit - (n_s + n_c)
    kind = jnp.where(hit < 0, HIT_NONE, jnp.where(person < 0, HIT_STATIC,
                                                  jnp.where(person == 0, HIT_TARGET, HIT_OTHER)))
    height = jnp.where(
        hit < 0, 0.0,
        jnp.where(hit < n_s, WALL_HEIGHT,
                  jnp.where(person < 0, w.disc_height[jnp.clip(hit - n_s, 0, n_c - 1)],
                            ppl.height[jnp.clip(person, 0, static.max_people - 1)])))
    visible = _hit_people(person, static.max_people) & ppl.active
    det, tracks = detect(k_det, ppl.pos, ppl.yaw, ppl.height, visible, tracks, p.perception, sp.dt,
                         true_vel=ppl.vel)
    return Sensing(ranges=ranges, hit=hit, hit_kind=kind.astype(jnp.int32), hit_height=height.astype(jnp.float32),
                   visible=visible, det=det), tracks


def collision_kind(pose: jax.Array, ppl: PeopleState, discs: jax.Array, p: PhysicsParams) -> jax.Array:
    """() int32, what the robot disc at ``pose`` overlaps: 0 nothing, 1 the target, 2 another person, 3 a wall
    or static disc (the first of these that applies)."""
    w, r = p.world, p.robot.radius
    xy = pose[:2]
    a, b = w.walls[:, :2], w.walls[:, 2:]
    ab = b - a
    t = jnp.clip(jnp.sum((xy - a) * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-9), 0.0, 1.0)
    dw = jnp.linalg.norm(xy - (a + t[:, None] * ab), axis=-1)
    hit_wall = jnp.any(w.wall_mask & (dw < r))
    dd = jnp.linalg.norm(discs[:, :2] - xy, axis=-1)
    hit_disc = jnp.any(w.disc_mask & (dd < r + discs[:, 2]))
    dp = ppl.active & (jnp.linalg.norm(ppl.pos - xy, axis=-1) < r + p.sim.person_radius)
    kind = jnp.where(dp[0], 1, jnp.where(jnp.any(dp[1:]), 2, jnp.where(hit_wall | hit_disc, 3, 0)))
    return kind.astype(jnp.int32)


def robot_collides(pose: jax.Array, ppl: PeopleState, discs: jax.Array, p: PhysicsParams) -> jax.Array:
    """() bool, the robot disc overlaps a wall, a static disc or a person."""
    return collision_kind(pose, ppl, discs, p) > 0


def target_in_window(pose: jax.Array, target_pos: jax.Array, sp: SimParams) -> jax.Array:
    """() bool, part of the target's disc (centre ``target_pos`` (2,) [m]) lies inside the robot-centred square
    of side ``env.lost_window_m`` (the SPEC's local-map window; the window half of the lost rule)."""
    rel = to_body_frame(target_pos, pose)
    half = 0.5 * sp.lost_window_m + sp.person_radius
    return (jnp.abs(rel[0]) <= half) & (jnp.abs(rel[1]) <= half)


def target_observed(pose: jax.Array, ppl: PeopleState, visible: jax.Array, sp: SimParams) -> jax.Array:
    """Part of the target's disc inside the window and at least one beam on it (SPEC "Episode ends")."""
    return visible[0] & target_in_window(pose, ppl.pos[0], sp)


def reset_physics(key: jax.Array, p: PhysicsParams, static: EnvStatic, mjx_backend: MJXBackend | None = None
                  ) -> tuple[EnvState, Sensing]:
    """Draw a fresh episode: jittered world, target plan and start, robot start behind it, crowd.

    ``mjx_backend`` (required iff ``static.backend == "mjx"``): the robot starts at rest at the drawn pose in
    a fresh ``mjx.Data`` with the drawn people and jittered discs (``EnvState.mjx_data``)."""
    w, sp = p.world, p.sim
    use_mjx = _check_backend(static, mjx_backend)
    k_disc, k_plan, k_start, k_robot, k_crowd, k_tspeed, k_sense, k_ep = jax.random.split(key, 8)
    discs = _jitter_discs(k_disc, w, sp.obstacle_jitter_m)
    plan = scenarios.build_plan(k_plan, w, sp, static)
    target = scenarios.init_target(plan)

    # the target starts on the first leg, far enough along it that the robot fits behind on the same leg
    a, b = plan["plan"][0], plan["plan"][1]
    leg = b - a
    leg_len = jnp.linalg.norm(leg)
    u = leg / jnp.maximum(leg_len, 1e-6)
    behind = sp.robot_start_behind_m
    lo = jnp.minimum(behind + 0.5, leg_len - 0.3)
    hi = jnp.maximum(lo, jnp.minimum(leg_len - 0.6, behind + 2.5))
    s = jax.random.uniform(k_start, minval=lo, maxval=hi)
    t_pos = a + s * u
    heading = jnp.arctan2(u[1], u[0])
    k_al, k_lat, k_yaw = jax.random.split(k_robot, 3)
    j = sp.robot_start_jitter_m
    along = jax.random.uniform(k_al, minval=-j, maxval=jnp.minimum(j, 0.3))
    lat = jax.random.uniform(k_lat, minval=-1.0, maxval=1.0) * jnp.minimum(j, 0.12)
    normal = jnp.array([-u[1], u[0]])
    r_xy = t_pos - (behind + along) * u + lat * normal
    r_yaw = wrap_angle(heading + jax.random.uniform(k_yaw, minval=-0.2, maxval=0.2))
    pose = jnp.concatenate([r_xy, r_yaw[None]]).astype(jnp.float32)

    ppl = crowd.spawn_crowd(k_crowd, w, discs, jnp.stack([t_pos, r_xy]), sp, static, plan)
    t_speed = jnp.where(
        sp.target_speed_uniform,
        jax.random.uniform(k_tspeed, minval=sp.target_speed_min, maxval=sp.target_speed_max),
        jnp.clip(sp.target_speed_mean + sp.target_speed_std * jax.random.normal(k_tspeed),
                 sp.target_speed_min, sp.target_speed_max))
    ppl = ppl.replace(
        pos=ppl.pos.at[0].set(t_pos), yaw=ppl.yaw.at[0].set(heading), active=ppl.active.at[0].set(True),
        desired_speed=ppl.desired_speed.at[0].set(t_speed), face_yaw=ppl.face_yaw.at[0].set(heading),
    )
    if static.replay_lanes:  # static: the other people are a recorded crowd at this case's start time
        ppl = replay.start(jax.random.fold_in(k_crowd, 1), ppl, p.replay, static, jnp.stack([t_pos, r_xy]))
    tracks = init_tracks(static.max_people)
    mjx_data = None
    if use_mjx:
        # real discs first in the padded layout (world.to_arrays), the model has exactly those
        mjx_data = mjx_backend.reset(pose, ppl.pos, ppl.active, disc_xy=discs[:mjx_backend.n_discs, :2])
    sensing, tracks = sense(k_sense, pose, ppl, discs, tracks, p, static, mjx_backend, mjx_data)
    zero2 = jnp.zeros(2, jnp.float32)
    state = EnvState(
        robot=RobotState(pose=pose, cmd=zero2, prev_cmd=zero2), people=ppl, target=target, tracks=tracks,
        discs=discs,
        ranges=sensing.ranges, hit=sensing.hit, unseen_t=jnp.float32(0.0), t=jnp.float32(0.0),
        steps=jnp.int32(0), key=k_ep, mjx_data=mjx_data,
    )
    return state, sensing


def people_step(people: PeopleState, target: TargetState, discs: jax.Array, robot_pose: jax.Array,
                cmd: jax.Array, p: PhysicsParams, static: EnvStatic) -> tuple[PeopleState, TargetState]:
    """Step 2-3 of the module docstring: everybody's intent, the social force (the robot at ``robot_pose``
    driving at ``cmd``), integration and the target's scenario machine, over one period.  Also what the
    DWA teacher rolls forward to predict the people (:mod:`attend_jax.control.dwa`)."""
    w, sp = p.world, p.sim
    ppl, gdir = crowd.walker_intent(people, w, sp)
    tdir, t_walks = scenarios.target_intent(target, ppl.pos[0], sp)
    gdir = gdir.at[0].set(tdir)
    if static.replay_lanes:  # static: replayed people head where they walk (what the others' social force reads)
        gdir = replay.steer(ppl, gdir)
    slot0 = jnp.arange(static.max_people) == 0
    moving = (ppl.mode == crowd.MODE_WALK) | (slot0 & t_walks)
    desired = jnp.where(moving, ppl.desired_speed, 0.0)
    robot_vel = cmd[0] * jnp.stack([jnp.cos(robot_pose[2]), jnp.sin(robot_pose[2])])
    # static: people.social_force picks how the potentials' gradients are computed (the same model)
    force = social_force if static.social_force == "closed_form" else social_force_autodiff
    acc = force(ppl.pos, ppl.vel, gdir, desired, ppl.active, w.walls, w.wall_mask, discs,
                       w.disc_mask, robot_pose[:2], robot_vel, static.repelled_by_robot, p.social,
                       feels_robot=~slot0 | static.target_repelled_by_robot)
    held0 = scenarios.target_held(target)
    frozen = ~ppl.active | (slot0 & held0)
    vmax = sp.vmax_factor * ppl.desired_speed
    pos, vel = integrate_people(ppl.pos, ppl.vel, acc, vmax, sp.dt, frozen)
    caps = (static.backward_max_mps, static.target_backward_max_mps)
    if any(c is not None for c in caps):  # static: without a cap the step is the plain program
        # people.(target_)backward_max_mps: a walking person moves against its desired direction at most this fast
        crowd_cap = float("inf") if caps[0] is None else caps[0]
        target_cap = min(c for c in caps if c is not None)  # the lower of the two applies to the target
        along = jnp.sum(vel * gdir, axis=-1)
        back_max = jnp.where(slot0, target_cap, crowd_cap)
        excess = jnp.minimum(along + back_max, 0.0)  # < 0: backwards faster than allowed
        clamp = moving & ~frozen & (excess < 0.0)
        vel = jnp.where(clamp[:, None], vel - excess[:, None] * gdir, vel)
        pos = jnp.where(clamp[:, None], ppl.pos + vel * sp.dt, pos)
    ppl = ppl.replace(pos=pos, vel=vel)
    ppl = ppl.replace(yaw=crowd.update_yaw(ppl, held0))
    if static.replay_lanes:  # static: replayed people move to their next recorded sample, whatever the forces
        ppl = replay.advance(ppl, p.replay, static)
    target, ppl = scenarios.target_update(target, ppl, sp, static)
    return ppl, target


def physics_step(key: jax.Array, state: EnvState, cmd: jax.Array, p: PhysicsParams, static: EnvStatic,
                 mjx_backend: MJXBackend | None = None) -> tuple[EnvState, Sensing, Events]:
    """Advance one control period with the robot command ``cmd`` = (v [m/s], omega [rad/s]).

    ``mjx_backend`` (required iff ``static.backend == "mjx"``) steps ``state.mjx_data`` (module docstring)."""
    sp = p.sim
    use_mjx = _check_backend(static, mjx_backend)
    k_sense, _ = jax.random.split(key)
    dt = sp.dt
    # kinematic: the robot's new pose; mjx: the prediction the people's social force reacts to
    pose = unicycle_step(state.robot.pose, cmd, dt)

    ppl, target = people_step(state.people, state.target, state.discs, pose, cmd, p, static)

    mjx_data = None
    if use_mjx:
        mjx_data, pose, collision = mjx_backend.step(state.mjx_data, cmd, ppl.pos, dt, ppl.active)
    sensing, tracks = sense(k_sense, pose, ppl, state.discs, state.tracks, p, static, mjx_backend, mjx_data)
    if not use_mjx:
        collision = robot_collides(pose, ppl, state.discs, p)
    observed = target_observed(pose, ppl, sensing.visible, sp)
    unseen_t = jnp.where(observed, 0.0, state.unseen_t + dt)
    lost = unseen_t >= sp.lost_after_s - 0.5 * dt
    t = state.t + dt
    goal = target.goal & ~collision & ~lost
    terminated = collision | lost | target.goal
    time_limit = (t >= sp.time_limit_s - 0.5 * dt) & ~terminated
    new = state.replace(
        robot=RobotState(pose=pose, cmd=cmd.astype(jnp.float32), prev_cmd=state.robot.cmd),
        people=ppl, target=target, tracks=tracks, ranges=sensing.ranges, hit=sensing.hit,
        unseen_t=unseen_t, t=t, steps=state.steps + 1, mjx_data=mjx_data,
    )
    return new, sensing, Events(collision=collision, lost=lost, goal=goal, time_limit=time_limit,
                                observed=observed)
