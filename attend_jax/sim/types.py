"""State pytrees of the simulator.  Every array field carries its shape for ONE environment.

P = ``env.max_people`` (slot 0 is the target), S = ``env.max_walls``, C = ``env.max_discs``, R routes,
M = ``env.max_route_points``, Mt = M + 2 target-plan waypoints, B = ``lidar.n_beams``.
"""

from __future__ import annotations

import jax
from flax import struct


@struct.dataclass
class WorldArrays:
    """A world padded to fixed sizes (see :func:`attend_jax.sim.world.to_arrays`).  Part of the traced params."""

    walls: jax.Array  # (S, 4) float32 segments x1, y1, x2, y2 [m]
    wall_mask: jax.Array  # (S,) bool, True for real segments
    discs: jax.Array  # (C, 3) float32 x, y, r [m]: pillars, then chair bodies
    disc_height: jax.Array  # (C,) float32 [m]
    disc_mask: jax.Array  # (C,) bool
    disc_is_chair: jax.Array  # (C,) bool
    routes: jax.Array  # (R, M, 2) float32 waypoints [m], padded by repeating the last one
    route_len: jax.Array  # (R,) int32 waypoints per route (0 = padding)
    route_mask: jax.Array  # (R,) bool
    chair_pose: jax.Array  # (K, 3) float32 seat x, y [m], facing yaw [rad]
    chair_route: jax.Array  # (K,) int32 route index the chair is accessed from
    chair_access: jax.Array  # (K,) int32 waypoint index of that route
    chair_mask: jax.Array  # (K,) bool
    spot_pos: jax.Array  # (T, 2) float32 talk-spot position [m]
    spot_route: jax.Array  # (T,) int32
    spot_access: jax.Array  # (T,) int32
    spot_mask: jax.Array  # (T,) bool
    areas: jax.Array  # (A, 4) float32 crowd rectangles xmin, ymin, xmax, ymax [m]
    area_mask: jax.Array  # (A,) bool
    designated_route: jax.Array  # () int32 evaluation route index
    combined: jax.Array  # (4,) int32 route, stand_at waypoint, chair, talk spot (route -1: none)
    bounds: jax.Array  # (4,) float32 xmin, ymin, xmax, ymax [m]


@struct.dataclass
class RobotState:
    pose: jax.Array  # (3,) float32 x, y [m], yaw [rad] in [-pi, pi)
    cmd: jax.Array  # (2,) float32 last command v [m/s], omega [rad/s]
    prev_cmd: jax.Array  # (2,) float32 command before that (for the acceleration rewards)


@struct.dataclass
class PeopleState:
    """All people, slot 0 the target.  Inactive slots are parked far away and masked everywhere."""

    pos: jax.Array  # (P, 2) float32 [m]
    vel: jax.Array  # (P, 2) float32 [m/s]
    yaw: jax.Array  # (P,) float32 body orientation [rad]
    height: jax.Array  # (P,) float32 current (detector) height [m]
    stand_height: jax.Array  # (P,) float32 standing height [m]
    seat_height: jax.Array  # (P,) float32 seated height [m]
    desired_speed: jax.Array  # (P,) float32 preferred walking speed [m/s]
    active: jax.Array  # (P,) bool
    mode: jax.Array  # (P,) int32 0 walker on a route, 1 standing, 2 talking group, 3 target (scenario), 4 replayed
    route: jax.Array  # (P,) int32 route followed by walkers
    wp_idx: jax.Array  # (P,) int32 index of the next waypoint
    wp_dir: jax.Array  # (P,) int32 +1 / -1 direction along the route (walkers turn round at the ends)
    face_yaw: jax.Array  # (P,) float32 orientation held while not walking [rad]
    #: () int32 step of the replayed tracks the replayed slots are at (attend_jax.sim.replay); None (an empty
    #: pytree) without a crowd replay
    replay_t: object = None


@struct.dataclass
class TargetState:
    """The target person's scenario machine (see :mod:`attend_jax.sim.scenarios`)."""

    plan: jax.Array  # (Mt, 2) float32 waypoints of the target's plan [m]
    plan_len: jax.Array  # () int32
    plan_event: jax.Array  # (Mt,) int32 dwell on arrival: 0 none, 1 stand, 2 sit, 3 talk
    plan_dwell: jax.Array  # (Mt,) float32 dwell duration [s]
    plan_face: jax.Array  # (Mt,) float32 yaw to face while dwelling [rad]
    idx: jax.Array  # () int32 next waypoint
    phase: jax.Array  # () int32 0 walk, 1 turn (before sitting), 2 dwell, 3 stand-up, 4 finished
    phase_t: jax.Array  # () float32 time spent in the phase [s]
    dwell_kind: jax.Array  # () int32 event of the current / last dwell
    dwell_len: jax.Array  # () float32 [s]
    dwells_left: jax.Array  # () int32 dwell events still ahead
    walk_on_t: jax.Array  # () float32 time walked since the last dwell ended [s] (goal for stand/sit/talk)
    user_state: jax.Array  # () int32 ground-truth UserState
    goal: jax.Array  # () bool the scenario's goal is reached


@struct.dataclass
class EnvState:
    robot: RobotState
    people: PeopleState
    target: TargetState
    tracks: object  # perception.TrackState of all P people
    discs: jax.Array  # (C, 3) float32 this episode's static discs (pillars jittered at reset) [m]
    ranges: jax.Array  # (B,) float32 last scan [m]
    hit: jax.Array  # (B,) int32 what each beam hit: -1 none, 0..S-1 wall, S..S+C-1 disc, S+C+p person p
    unseen_t: jax.Array  # () float32 time since the target was last observed [s]
    t: jax.Array  # () float32 episode time [s]
    steps: jax.Array  # () int32 episode steps
    key: jax.Array  # PRNG key of this episode (only used to derive per-episode randomness)
    #: mujoco.mjx.Data of this env (``sim.backend = mjx``: robot joints, mocap people / discs, contacts); None
    #: (an empty pytree) for the kinematic backend
    mjx_data: object = None
