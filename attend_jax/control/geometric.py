"""A non-learned geometric attendant: what the robot does without learning (issue 6 baseline, and the
policy of the rollout demo before a trained one exists).

For the current user state it drives to the state's preferred position around the target with a
proportional controller and an obstacle-avoidance term from the scan:

- walking / standing: beside and slightly behind the target, (x, y) = (-0.2, +-0.7) m in the target's body
  frame (the companion prior's lobes), on the side nearer to the robot, led by ``lead_s`` of the target's
  velocity; at the spot it matches the target's heading;
- sitting: 1.3 m at +-45 deg in front of the target (eq. 6); talking: 1.0 m at +-90 deg (eq. 7); at the spot
  it turns to face the target.

Inputs are what the robot has: the detector's track of the target (position, velocity) and the LIDAR
scan.  The target's body orientation comes from the simulator's person state (the detector's orientation
estimate is not kept in the tracks); that is the one privileged input, noted here on purpose.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from attend_jax.sim.robot import to_body_frame, wrap_angle
from attend_jax.sim.types import EnvState
from attend_jax.user_state import UserState


@struct.dataclass
class GeometricGains:
    k_v: float = 1.2  # 1/s, forward speed per metre of forward error
    k_w: float = 2.0  # 1/s, turn rate per radian of bearing error
    lead_s: float = 0.5  # s, walking goal leads the target by this much of its velocity
    arrive_m: float = 0.2  # m, within this the robot only turns to its heading goal
    avoid_m: float = 0.75  # m, scan points nearer than this in front slow the robot and push it aside
    k_avoid: float = 2.5  # rad/s per metre of intrusion
    stop_m: float = 0.4  # m, forward speed is zero when something is this near ahead


def preferred_offsets(state_id: jax.Array, walk_behind_m: float = 0.2, walk_side_m: float = 0.7,
                      stand_behind_m: float | None = None, stand_side_m: float | None = None
                      ) -> tuple[jax.Array, jax.Array]:
    """Preferred offsets (2 sides, 2) in the target frame for a user state, and whether the robot should face
    the target there (sitting / talking).  Walking: ``(-walk_behind_m, +-walk_side_m)`` (default the companion
    prior's lobes); standing: ``(-stand_behind_m, +-stand_side_m)``, the walking spot where None; sitting:
    1.3 m at +-45 deg in front (eq. 6); talking: 1.0 m at +-90 deg (eq. 7)."""
    walk = jnp.array([[-walk_behind_m, walk_side_m], [-walk_behind_m, -walk_side_m]])
    sb = walk_behind_m if stand_behind_m is None else stand_behind_m
    ss = walk_side_m if stand_side_m is None else stand_side_m
    walk = jnp.where(state_id == UserState.STANDING, jnp.array([[-sb, ss], [-sb, -ss]]), walk)
    c = 1.3 / jnp.sqrt(2.0)
    sit = jnp.array([[c, c], [c, -c]])
    talk = jnp.array([[0.0, 1.0], [0.0, -1.0]])
    return jnp.where(state_id == UserState.SITTING, sit, jnp.where(state_id == UserState.TALKING, talk, walk)), \
        (state_id == UserState.SITTING) | (state_id == UserState.TALKING)


DEFAULT_GAINS = GeometricGains()

#: the non-learned attendants :meth:`attend_jax.env.env.AttendEnv.expert_action` offers (``train.expert``)
EXPERT_KINDS = ("geometric", "dwa", "dwa_goal")


def geometric_action(state: EnvState, user_state: jax.Array, v_max: jax.Array, w_max: jax.Array,
                     n_beams: int, gains: GeometricGains = DEFAULT_GAINS) -> jax.Array:
    """(2,) action in [-1, 1] for one env."""
    pose = state.robot.pose
    t_pos = state.tracks.last_pos[0]
    t_vel = state.tracks.vel[0]
    t_yaw = state.people.yaw[0]
    offs, face_target = preferred_offsets(user_state)
    c, s = jnp.cos(t_yaw), jnp.sin(t_yaw)
    rot = jnp.array([[c, -s], [s, c]])
    lead = jnp.where(face_target, 0.0, gains.lead_s)
    goals = t_pos + lead * t_vel + offs @ rot.T  # (2, 2) world
    side = jnp.argmin(jnp.linalg.norm(goals - pose[:2], axis=-1))
    g = to_body_frame(goals[side], pose)
    dist = jnp.linalg.norm(g)
    bearing = jnp.arctan2(g[1], g[0])
    rel_t = to_body_frame(t_pos, pose)
    heading_goal = jnp.where(face_target, jnp.arctan2(rel_t[1], rel_t[0]), wrap_angle(t_yaw - pose[2]))
    t_speed = jnp.linalg.norm(t_vel)
    ff = jnp.where(face_target, 0.0, t_speed * jnp.cos(wrap_angle(t_yaw - pose[2])))
    far = dist > gains.arrive_m
    v = jnp.where(far, gains.k_v * g[0] + ff, 0.5 * ff)
    w = jnp.where(far & (jnp.abs(g[0]) > 0.05) | (dist > 0.6), gains.k_w * wrap_angle(bearing - jnp.where(
        g[0] < 0, jnp.pi, 0.0)), gains.k_w * heading_goal)
    # near and behind: back up instead of turning round
    w = jnp.where(far & (g[0] < 0) & (dist < 0.6), gains.k_w * heading_goal, w)

    # obstacle avoidance from the scan (all returns, people included, except the target's own beams)
    ang = 2.0 * jnp.pi * jnp.arange(n_beams) / n_beams
    ang = wrap_angle(ang)
    r = state.ranges
    front = jnp.abs(ang) < jnp.pi / 3
    near = front & (r < gains.avoid_m)
    intrusion = jnp.where(near, gains.avoid_m - r, 0.0)
    push = -jnp.sum(jnp.sign(ang + 1e-6) * intrusion) / jnp.maximum(jnp.sum(near), 1.0)
    w = w + gains.k_avoid * push
    min_front = jnp.min(jnp.where(front, r, jnp.inf))
    slow = jnp.clip((min_front - gains.stop_m) / (gains.avoid_m - gains.stop_m), 0.0, 1.0)
    v = jnp.where(v > 0, v * slow, v)
    behind = jnp.abs(ang) > 2 * jnp.pi / 3
    min_back = jnp.min(jnp.where(behind, r, jnp.inf))
    v = jnp.where(v < 0, v * jnp.clip((min_back - gains.stop_m) / 0.3, 0.0, 1.0), v)
    return jnp.clip(jnp.stack([v / v_max, w / w_max]), -1.0, 1.0)
