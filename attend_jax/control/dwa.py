"""A predictive, acceleration-limited attendant: the dynamic window approach (Fox, Burgard & Thrun 1997)
adapted to attending.  A second non-learned baseline beside :mod:`attend_jax.control.geometric`, and the teacher
that the learner imitates (``train.expert = dwa``).

Every control period it scores ``n_v`` x ``n_w`` candidate *goal velocities* spanning the whole velocity
space (``v_min`` .. ``v_max``, ``-w_max`` .. ``w_max``).  Each candidate is approached from the current
command at the acceleration limits ``acc_v`` / ``acc_w`` and then held, over ``horizon_steps`` periods,
against predictions of the people; the first command of every candidate therefore lies in the *dynamic
window* around the current command.  It returns the cheapest candidate's first command (or, with
``goal_velocity``, its goal velocity).

People prediction (the ``dwa`` config section, :class:`attend_jax.config.DWAConfig`): by default
(``model_predict``) the people are predicted by rolling the simulator's own crowd model forward
(:func:`predict_people`: the social force and the target's scenario machine, :func:`attend_jax.sim.step.people_step`,
with the robot driving on at its current command), so a walker's push on the target is seen coming; with
``plan_aware`` only, the target walks its plan and the others keep their velocity; with neither, everybody
keeps their velocity.  Of the two side spots the teacher takes the nearer one, or near a tie the one to the
robot's left (``side_tie_m``), reached (standing / sitting / talking) by way of a carrot that leads the robot round the user
on the spot's circle (``orbit_lead_deg``); a side spot blocked by a wall or a static disc, or (sitting / talking) lying in
the turn the user makes onto its next leg when the dwell ends (``walk_on_sweep_deg``), is given up for the
other side, else the spot straight behind the target is taken (``fall_behind``).  Cost of one candidate (all
terms summed over the horizon steps k = 1..H, time-weighted towards the end):

- **position**: squared distance of the predicted robot to the predicted preferred spot of the user state
  (walking / standing: straight behind the target, (-0.9, 0) m in its frame of motion, or with a side
  offset on the side the robot is nearer to, see ``walk_behind_m`` / ``walk_side_m``; sitting: 1.3 m at +-45 deg in front;
  talking: 1.0 m at +-90 deg);
- **heading**: walking / standing, |wrapped(robot yaw - target yaw)|; sitting / talking, the bearing of
  the target from the robot (eqs. 3-4 in spirit);
- **clearance**: a quadratic barrier when the disc clearance to a person (the target included, with its
  own margin), a wall or a static disc falls below ``margin_m``, and an infeasibility cost when a
  predicted pose overlaps one;
- **visibility**: a penalty when the target's predicted position leaves the local-map window (the lost
  rule);
- **acceleration**: the reward's own terms (1)-(2) for the step from the current command.

Inputs are privileged: the true positions and velocities of the people (from the env state), the target's
plan, the crowd model itself and the world's walls and discs (a map).  That is deliberate for a teacher
("learning by cheating", Chen et al. 2019); the student sees only its observation.  The geometric attendant
uses the detector's tracks.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp

from attend_jax.config import DWAConfig
from attend_jax.control.geometric import preferred_offsets
from attend_jax.sim.params import EnvStatic
from attend_jax.sim.robot import to_body_frame, unicycle_step, wrap_angle
from attend_jax.sim.scenarios import PH_WALK
from attend_jax.sim.types import EnvState, TargetState
from attend_jax.user_state import UserState

if TYPE_CHECKING:
    from attend_jax.sim.step import PhysicsParams


#: the DWA's knobs are the ``dwa`` config section (units and meanings there); one instance is closed over by the
#: jitted functions, so its fields are Python constants (a different value retraces)
DWAParams = DWAConfig

DEFAULT_DWA = DWAParams()


def predict_along_plan(target: TargetState, pos: jax.Array, speed: jax.Array, yaw0: jax.Array,
                       times: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The target's positions (T, 2) [m] and directions of motion (T,) [rad] at ``times`` (T,) [s] if it
    walks at ``speed`` [m/s] from ``pos`` through its remaining plan waypoints (``target.idx`` on) and
    stops at the first one with a dwell event (or at the plan's end).  ``yaw0`` is the direction used
    before the first segment of non-zero length (and throughout when it does not move)."""
    mt = target.plan.shape[0]
    k = jnp.arange(mt)
    raw = target.idx + k
    valid = raw < target.plan_len
    ev = valid & (target.plan_event[jnp.clip(raw, 0, mt - 1)] > 0)
    stop = jnp.where(ev.any(), jnp.argmax(ev), mt)  # index (in k) of the first dwell waypoint
    last = jnp.where(valid, k, 0).max()
    src = jnp.clip(target.idx + jnp.minimum(jnp.minimum(k, stop), last), 0, mt - 1)
    nodes = jnp.concatenate([pos[None], target.plan[src]], axis=0)  # (Mt + 1, 2)
    seg = nodes[1:] - nodes[:-1]  # (Mt, 2)
    length = jnp.linalg.norm(seg, axis=-1)
    cum = jnp.concatenate([jnp.zeros((1,)), jnp.cumsum(length)])  # (Mt + 1,)
    # direction of each segment, zero-length ones inheriting the previous direction (yaw0 before any)
    raw_yaw = jnp.arctan2(seg[:, 1], seg[:, 0])
    moving = length > 1e-4

    def fill(prev: jax.Array, x: tuple[jax.Array, jax.Array]) -> tuple[jax.Array, jax.Array]:
        y = jnp.where(x[1], x[0], prev)
        return y, y

    _, seg_yaw = jax.lax.scan(fill, yaw0, (raw_yaw, moving))
    dist = jnp.minimum(speed * times, cum[-1])  # (T,)
    j = jnp.clip(jnp.searchsorted(cum, dist, side="right") - 1, 0, mt - 1)
    frac = jnp.clip((dist - cum[j]) / jnp.maximum(length[j], 1e-6), 0.0, 1.0)
    xy = nodes[j] + frac[:, None] * seg[j]
    return xy, seg_yaw[j]


def pick_side(pose: jax.Array, spots: jax.Array, tie_m: float) -> jax.Array:
    """() int32: which of the two side ``spots`` (2, 2) [m, world] the robot at ``pose`` (3,) heads for: the
    nearer one, or, when their distances differ by less than ``tie_m`` [m], the one further to the robot's left
    (``DWAConfig.side_tie_m``)."""
    dist = jnp.linalg.norm(spots - pose[:2], axis=-1)
    left = to_body_frame(spots, pose)[:, 1]  # how far to the robot's left
    return jnp.where(jnp.abs(dist[0] - dist[1]) < tie_m, jnp.argmax(left), jnp.argmin(dist)).astype(jnp.int32)


def walk_on_swept(offs: jax.Array, user_pos: jax.Array, user_yaw: jax.Array, next_wp: jax.Array,
                  sweep_deg: float, max_deg: float) -> jax.Array:
    """(2,) bool: which side spots, ``offs`` (2, 2) [m] in the user's body frame, lie inside the turn a user at
    ``user_pos`` [m] facing ``user_yaw`` [rad] makes onto the leg to ``next_wp`` [m], widened by ``sweep_deg``;
    none when that turn exceeds ``max_deg`` either way (``DWAConfig.walk_on_sweep_deg``)."""
    to = next_wp - user_pos
    turn = wrap_angle(jnp.arctan2(to[1], to[0]) - user_yaw)  # from its facing
    bearing = jnp.arctan2(offs[:, 1], offs[:, 0])  # the side spots from its facing
    return ((bearing * turn > 0.0) & (jnp.abs(bearing) < jnp.abs(turn) + jnp.deg2rad(sweep_deg))
            & (jnp.abs(turn) < jnp.deg2rad(max_deg)))


def orbit_aim(robot_xy: jax.Array, user_pos: jax.Array, spot: jax.Array, lead_deg: float
              ) -> tuple[jax.Array, jax.Array]:
    """(2,) [m] where a robot at ``robot_xy`` heads on its way round a user at ``user_pos`` to ``spot`` (all
    world frame): ``spot`` itself when its bearing from the user is within ``lead_deg`` of the robot's, else the
    point ``lead_deg`` further round from the robot's bearing, the shorter way, at the spot's distance from the
    user (``DWAConfig.orbit_lead_deg``); and () bool, whether it is that carrot (the robot is still going round)."""
    r_vec, s_vec = robot_xy - user_pos, spot - user_pos
    phi_r = jnp.arctan2(r_vec[1], r_vec[0])
    delta = wrap_angle(jnp.arctan2(s_vec[1], s_vec[0]) - phi_r)
    lead = jnp.deg2rad(lead_deg)
    a = phi_r + jnp.sign(delta) * lead
    carrot = user_pos + jnp.linalg.norm(s_vec) * jnp.stack([jnp.cos(a), jnp.sin(a)])
    going_round = jnp.abs(delta) > lead
    return jnp.where(going_round, carrot, spot), going_round


def dwa_action(state: EnvState, user_state: jax.Array, v_max: jax.Array, w_max: jax.Array, dt: jax.Array,
               robot_radius: jax.Array, person_radius: jax.Array, walls: jax.Array, wall_mask: jax.Array,
               disc_mask: jax.Array, window_half_m: jax.Array, acc_t_thresh: jax.Array,
               acc_r_thresh: jax.Array, p: DWAParams = DEFAULT_DWA, goal_velocity: bool = False,
               pred: tuple[jax.Array, jax.Array] | None = None) -> jax.Array:
    """(2,) action in [-1, 1] for one env (see the module docstring).

    ``goal_velocity`` (static): return the chosen candidate's goal velocity instead of its first command.
    The first command is acceleration-limited, so it depends on the current command, which a memoryless
    student cannot observe.  The goal velocity depends mostly on the scene, so it is the label such a student
    can learn.  ``pred``: the people's predicted positions and velocities (``horizon_steps + lead_steps``,
    P, 2) at steps 1.. ahead (:func:`predict_people`), used when ``p.model_predict``."""
    pose = state.robot.pose
    v0, w0 = state.robot.cmd[0], state.robot.cmd[1]
    # candidate goal velocities over the whole velocity space; each is approached at the acceleration
    # limits and then held, so the first command of every candidate lies inside the dynamic window
    vg, wg = jnp.meshgrid(jnp.linspace(p.v_min, 1.0, p.n_v) * v_max, jnp.linspace(-1.0, 1.0, p.n_w) * w_max,
                          indexing="ij")
    # (K,) m/s.  Note: the grid's lower end is v_min * v_max (a unit slip), clipped back to v_min, so the
    # lowest two candidates are v_min and v_min * v_max + step; kept as is, the published numbers used it
    vg = jnp.maximum(vg, p.v_min).reshape(-1)
    wg = wg.reshape(-1)  # (K,) rad/s
    h = p.horizon_steps
    t = dt * jnp.arange(1, h + 1, dtype=jnp.float32)  # (H,)
    step_v, step_w = p.acc_v * dt, p.acc_w * dt
    v, w = jnp.full_like(vg, v0), jnp.full_like(wg, w0)
    x = jnp.broadcast_to(pose, (vg.shape[0], 3))
    poses, first = [], None
    for _ in range(h):
        v = v + jnp.clip(vg - v, -step_v, step_v)
        w = w + jnp.clip(wg - w, -step_w, step_w)
        if first is None:
            first = (v, w)
        x = jax.vmap(unicycle_step, in_axes=(0, 0, None))(x, jnp.stack([v, w], -1), dt)
        poses.append(x)
    traj = jnp.stack(poses, axis=1)  # (K, H, 3)
    vv, ww = first  # (K,) the command each candidate gives now
    xy = traj[..., :2]
    tw = t / t[-1]  # time weights, growing to 1 at the horizon

    ppl = state.people
    t_pos, t_vel = ppl.pos[0], ppl.vel[0]
    t_speed = jnp.linalg.norm(t_vel)
    # the walking frame follows the direction of motion (the body yaw jitters at waypoints)
    t_yaw = jnp.where(t_speed > p.moving_mps, jnp.arctan2(t_vel[1], t_vel[0]), ppl.yaw[0])
    offs, face = preferred_offsets(user_state, p.walk_behind_m, p.walk_side_m, p.stand_behind_m, p.stand_side_m)
    lead = jnp.where(face, 0.0, p.lead_s)
    c, s = jnp.cos(t_yaw), jnp.sin(t_yaw)
    rot = jnp.array([[c, -s], [s, c]])
    # the side is chosen once from the current pose (no chattering between the two lobes): the nearer one
    now_spots = t_pos + offs @ rot.T
    side = pick_side(pose, now_spots, p.side_tie_m)
    a, b = walls[:, :2], walls[:, 2:]
    ab = b - a
    discs = state.discs

    def obstacle_clearances(q: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(..., 2) points -> the clearance [m] of a robot disc there to each wall (..., S) and each static
        disc (..., C); 1e3 for masked-out slots."""
        rel = q[..., None, :] - a
        u = jnp.clip(jnp.sum(rel * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-9), 0.0, 1.0)
        dw = jnp.linalg.norm(rel - u[..., None] * ab, axis=-1) - robot_radius
        dd = jnp.linalg.norm(q[..., None, :] - discs[:, :2], axis=-1) - robot_radius - discs[:, 2]
        return jnp.where(wall_mask, dw, 1e3), jnp.where(disc_mask, dd, 1e3)

    def static_clearance(q: jax.Array) -> jax.Array:
        """(..., 2) points -> (...) clearance [m] of a robot disc there to the nearest wall or static disc."""
        dw, dd = obstacle_clearances(q)
        return jnp.minimum(dw.min(-1), dd.min(-1))

    use_model = p.model_predict and pred is not None
    if use_model:
        pp, pv = pred
        t_future = pp[:h, 0]  # (H, 2)
        lead_xy, lead_v = pp[p.lead_steps:p.lead_steps + h, 0], pv[p.lead_steps:p.lead_steps + h, 0]
        lead_moving = jnp.linalg.norm(lead_v, axis=-1) > p.moving_mps
        f_yaw = jnp.where(lead_moving, jnp.arctan2(lead_v[:, 1], lead_v[:, 0]), t_yaw)
    elif p.plan_aware:
        tgt = state.target
        walking = tgt.phase == PH_WALK
        speed = jnp.where(walking, jnp.maximum(t_speed, ppl.desired_speed[0]), 0.0)
        t_future, _ = predict_along_plan(tgt, t_pos, speed, t_yaw, t)  # (H, 2)
        lead_xy, lead_yaw = predict_along_plan(tgt, t_pos, speed, t_yaw, t + lead)
        # the spot turns with the predicted direction of motion while the target walks; a target that
        # stands, sits or talks keeps its body frame
        f_yaw = jnp.where(walking & (speed > p.moving_mps), lead_yaw, t_yaw)
    orbiting = jnp.bool_(False)
    if use_model or p.plan_aware:
        cf, sf = jnp.cos(f_yaw), jnp.sin(f_yaw)
        # candidate spots: the two sides and (walking / standing) straight behind the target
        cands = jnp.concatenate([offs, jnp.array([[-p.behind_m, 0.0]])], axis=0)  # (3, 2)
        spots = lead_xy[None] + jnp.stack([cf * cands[:, :1] - sf * cands[:, 1:],
                                           sf * cands[:, :1] + cf * cands[:, 1:]], -1)  # (3, H, 2)
        # a spot is free when a robot disc there keeps spot_clear_m from walls and discs all the horizon;
        # take the nearer side if free, else the other side if free, else (walking) fall in behind
        free = jnp.min(static_clearance(spots), axis=-1) > p.spot_clear_m  # (3,)
        if p.walk_on_sweep_deg > 0.0:
            # sitting / talking: the side spot inside the user's turn onto its walk-on leg counts as blocked
            tgt = state.target
            mt = tgt.plan.shape[0]
            nxt = tgt.plan[jnp.clip(jnp.minimum(tgt.idx + 1, tgt.plan_len - 1), 0, mt - 1)]
            swept = walk_on_swept(offs, t_pos, ppl.yaw[0], nxt, p.walk_on_sweep_deg, p.walk_on_sweep_max_deg)
            free = free & ~(face & jnp.concatenate([swept, jnp.zeros(1, bool)]))
        other = 1 - side
        pick = jnp.where(free[side], side, jnp.where(free[other], other, jnp.where(face, side, 2)))
        pick = jnp.where(p.fall_behind, pick, side)
        spot = spots[pick]  # (H, 2)
        if p.orbit_lead_deg > 0.0:  # static: standing / sitting / talking, the way round the user to the spot
            aim, going_round = orbit_aim(pose[:2], t_pos, spot[0], p.orbit_lead_deg)
            orbiting = (face | (user_state == UserState.STANDING)) & going_round
            spot = jnp.where(orbiting, jnp.broadcast_to(aim, spot.shape), spot)
    else:
        t_future = t_pos + t_vel * t[:, None]  # (H, 2)
        spot = t_future + lead * t_vel + (offs[side] @ rot.T)  # (H, 2)
    pos_cost = jnp.sum(tw * jnp.sum((xy - spot) ** 2, axis=-1), axis=-1)

    to_t = t_future[None] - xy  # (K, H, 2)
    bearing = wrap_angle(jnp.arctan2(to_t[..., 1], to_t[..., 0]) - traj[..., 2])
    head_err = jnp.where(face, jnp.abs(bearing), jnp.abs(wrap_angle(traj[..., 2] - t_yaw)))
    if p.orbit_lead_deg > 0.0 and (use_model or p.plan_aware):  # static: on the way round, the heading term
        # points the robot along it
        to_aim = spot[None] - xy  # (K, H, 2)
        along = jnp.abs(wrap_angle(jnp.arctan2(to_aim[..., 1], to_aim[..., 0]) - traj[..., 2]))
        head_err = jnp.where(orbiting, along, head_err)
    head_cost = jnp.sum(tw * head_err, axis=-1)

    # people (target with its own margin), constant velocity
    fut = ppl.pos[None] + ppl.vel[None] * t[:, None, None]  # (H, P, 2)
    fut = pred[0][:h] if use_model else fut.at[:, 0].set(t_future)  # the target as predicted above
    dp = jnp.linalg.norm(xy[:, :, None, :] - fut[None], axis=-1) - robot_radius - person_radius  # (K, H, P)
    is_t = jnp.arange(ppl.pos.shape[0]) == 0
    marg = jnp.where(is_t, p.target_margin_m, p.margin_m)
    dp = jnp.where(ppl.active, dp, 1e3)
    # walls and static discs
    dwall, ddisc = obstacle_clearances(xy)  # (K, H, S), (K, H, C)
    clear = jnp.concatenate([dp, dwall, ddisc], axis=-1)  # (K, H, N)
    margins = jnp.concatenate([marg, jnp.full(walls.shape[:1], p.margin_m), jnp.full(discs.shape[:1], p.margin_m)])
    barrier = jnp.sum(jnp.maximum(margins - clear, 0.0) ** 2, axis=-1)  # (K, H)
    overlap = jnp.any(clear < 0.0, axis=-1)
    disc_t = 1.0 - 0.5 * tw  # a predicted overlap far ahead counts less (the prediction is crude)
    safety = jnp.sum(p.w_clear * barrier + p.w_collide * disc_t * overlap, axis=-1)

    # visibility: the target inside the window (robot frame)
    cth, sth = jnp.cos(traj[..., 2]), jnp.sin(traj[..., 2])
    bx = cth * to_t[..., 0] + sth * to_t[..., 1]
    by = -sth * to_t[..., 0] + cth * to_t[..., 1]
    out = jnp.maximum(jnp.abs(bx), jnp.abs(by)) > window_half_m
    vis_cost = p.w_visible * jnp.sum(out, axis=-1)

    acc_t = jnp.abs(vv - v0) / dt
    acc_r = jnp.abs(ww - w0) / dt
    acc_cost = p.w_acc * (jnp.maximum(acc_t - acc_t_thresh, 0.0) + jnp.maximum(acc_r - acc_r_thresh, 0.0))

    cost = p.w_pos * pos_cost + p.w_heading * head_cost + safety + vis_cost + acc_cost
    k = jnp.argmin(cost)
    if goal_velocity:
        return jnp.stack([vg[k] / v_max, wg[k] / w_max])
    return jnp.stack([vv[k] / v_max, ww[k] / w_max])


def predict_people(state: EnvState, phys: PhysicsParams, static: EnvStatic, steps: int
                   ) -> tuple[jax.Array, jax.Array]:
    """The people's positions and velocities (steps, P, 2) at 1..steps periods ahead: the simulator's crowd
    model (:func:`attend_jax.sim.step.people_step`) rolled forward with the robot driving on at its current
    command (its own pose integrated alongside), for ``DWAParams.model_predict``.  The order per period is
    :func:`attend_jax.sim.step.physics_step`'s: the robot moves first and the people react to its new pose."""
    from attend_jax.sim.step import people_step

    def body(c: tuple, _: None) -> tuple:
        ppl, tgt, pose = c
        pose = unicycle_step(pose, state.robot.cmd, phys.sim.dt)
        ppl, tgt = people_step(ppl, tgt, state.discs, pose, state.robot.cmd, phys, static)
        return (ppl, tgt, pose), (ppl.pos, ppl.vel)

    _, (pos, vel) = jax.lax.scan(body, (state.people, state.target, state.robot.pose), None, length=steps)
    return pos, vel
