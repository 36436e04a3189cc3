"""Reward functions of the paper (Sec. IV-D, eqs. (1)-(7)) and the per-state reward sets (SPEC "Rewards").

Every term is a pure, jittable function of scalars or arrays (broadcasting).  Angles are wrapped to
[-pi, pi) before any comparison.  The constants are keyword arguments with the SPEC defaults, so a traced
:class:`RewardParams` can pass them.

- (1) ``trans_acc(acc)    = 0.3 - acc`` if ``acc > 0.3`` [m/s^2] else 0
- (2) ``rot_acc(acc)      = pi/6 - acc`` if ``acc > pi/6`` [rad/s^2] else 0
- (3) ``heading_walk(t)   = -1`` if ``t > pi/2`` else 0, ``t = theta_wd = |wrap(theta_robot - theta_target)|``
- (4) ``heading_sit_talk(t) = pi/4 - t`` if ``t > pi/4`` else 0, ``t = theta_heading`` = |wrap(bearing to the
  target - theta_robot)|
- (5) ``position_walk(x, y) = 1 - d`` if ``d > 1.0`` else ``distrib(x, y)``
- (6) ``position_sit(x, y)  = exp(-s_d (d - 1.3)^2) max(exp(-s_th D(th, pi/4)^2), exp(-s_th D(th, -pi/4)^2))``
- (7) ``position_talk(x, y)`` = (6) with ``d_talk = 1.0`` and angles ``+-pi/2``

with ``(x, y)`` the robot position in the target's body frame [m], ``d = |(x, y)|``, ``th = atan2(y, x)``,
``D`` the wrapped angle difference, ``s_d = 16`` 1/m^2, ``s_th = 8`` 1/rad^2.  Thresholds are strict
(``>``): a value exactly at the threshold gives 0.
"""

from __future__ import annotations

import math

import flax.struct
import jax
import jax.numpy as jnp
from jax import lax

from attend_jax.config import RewardConfig
from attend_jax.reward.prior import CompanionPrior, default_prior, distrib, load_prior
from attend_jax.sim.robot import wrap_angle  # the one [-pi, pi) wrap of the package

PI = math.pi


def trans_acc(acc: jax.Array, thresh: float | jax.Array = 0.3) -> jax.Array:
    """Eq. (1): ``thresh - acc`` if ``acc > thresh`` else 0; acc [m/s^2] >= 0."""
    acc = jnp.asarray(acc, dtype=jnp.float32)
    return jnp.where(acc > thresh, thresh - acc, 0.0)


def rot_acc(acc: jax.Array, thresh: float | jax.Array = PI / 6) -> jax.Array:
    """Eq. (2): ``thresh - acc`` if ``acc > thresh`` else 0; acc [rad/s^2] >= 0."""
    acc = jnp.asarray(acc, dtype=jnp.float32)
    return jnp.where(acc > thresh, thresh - acc, 0.0)


def heading_walk(theta_wd: jax.Array, thresh: float | jax.Array = PI / 2) -> jax.Array:
    """Eq. (3): -1 if ``|wrap(theta_wd)| > thresh`` else 0 (theta_wd [rad], wrapped here)."""
    t = jnp.abs(wrap_angle(theta_wd))
    return jnp.where(t > thresh, -1.0, 0.0).astype(jnp.float32)


def heading_sit_talk(theta_heading: jax.Array, thresh: float | jax.Array = PI / 4) -> jax.Array:
    """Eq. (4): ``thresh - t`` if ``t > thresh`` else 0, ``t = |wrap(theta_heading)|`` [rad]."""
    t = jnp.abs(wrap_angle(theta_heading))
    return jnp.where(t > thresh, thresh - t, 0.0).astype(jnp.float32)


def position_walk(
    x: jax.Array, y: jax.Array, prior: CompanionPrior | None = None, far_m: float | jax.Array = 1.0
) -> jax.Array:
    """Eq. (5): ``1 - d`` if ``d > far_m`` else ``distrib(x, y)``; (x, y) [m] in the target's body frame."""
    prior = default_prior() if prior is None else prior
    d = jnp.hypot(x, y)
    return jnp.where(d > far_m, 1.0 - d, distrib(x, y, prior)).astype(jnp.float32)


def _two_lobe_position(x, y, d_pref, theta_pref, s_d, s_th) -> jax.Array:
    d = jnp.hypot(x, y)
    th = jnp.arctan2(y, x)
    radial = jnp.exp(-s_d * (d - d_pref) ** 2)
    left = jnp.exp(-s_th * wrap_angle(th - theta_pref) ** 2)
    right = jnp.exp(-s_th * wrap_angle(th + theta_pref) ** 2)
    return (radial * jnp.maximum(left, right)).astype(jnp.float32)


def position_sit(
    x: jax.Array,
    y: jax.Array,
    d_sit: float | jax.Array = 1.3,
    theta: float | jax.Array = PI / 4,
    s_d: float | jax.Array = 16.0,
    s_th: float | jax.Array = 8.0,
) -> jax.Array:
    """Eq. (6): preferred distance ``d_sit`` [m] at front-left / front-right ``+-theta`` [rad]; in [0, 1]."""
    return _two_lobe_position(x, y, d_sit, theta, s_d, s_th)


def position_talk(
    x: jax.Array,
    y: jax.Array,
    d_talk: float | jax.Array = 1.0,
    theta: float | jax.Array = PI / 2,
    s_d: float | jax.Array = 16.0,
    s_th: float | jax.Array = 8.0,
) -> jax.Array:
    """Eq. (7): preferred distance ``d_talk`` [m] at the left / right ``+-theta`` [rad]; in [0, 1]."""
    return _two_lobe_position(x, y, d_talk, theta, s_d, s_th)


@flax.struct.dataclass
class RewardParams:
    """Traced reward constants and weights (one env's; vmap over it for sweeps)."""

    w_position: jax.Array  # () weight of eqs. (5)-(7)
    w_trans_acc: jax.Array  # () weight of eq. (1)
    w_rot_acc: jax.Array  # () weight of eq. (2)
    w_heading: jax.Array  # () weight of eqs. (3)/(4)
    w_episode_end: jax.Array  # () weight of the end-of-episode term
    acc_t_thresh: jax.Array  # () m/s^2
    acc_r_thresh: jax.Array  # () rad/s^2
    end_penalty: jax.Array  # () reward on collision or lost
    far_m: jax.Array  # () m, eq. (5)
    d_sit: jax.Array  # () m, eq. (6)
    d_talk: jax.Array  # () m, eq. (7)
    s_d: jax.Array  # () 1/m^2
    s_th: jax.Array  # () 1/rad^2
    theta_walk: jax.Array  # () rad, eq. (3) threshold (pi/2)
    theta_sit_talk: jax.Array  # () rad, eq. (4) threshold (pi/4)
    theta_sit: jax.Array  # () rad, eq. (6) lobe angle (pi/4)
    theta_talk: jax.Array  # () rad, eq. (7) lobe angle (pi/2)
    prior: CompanionPrior  # distrib(x, y) of eq. (5)

    @classmethod
    def from_config(cls, cfg: RewardConfig | None = None, prior: CompanionPrior | None = None) -> RewardParams:
        """From ``attend_jax.config.RewardConfig``; the prior from ``cfg.companion_prior`` ("" = SPEC default)
        unless ``prior`` is given."""
        cfg = RewardConfig() if cfg is None else cfg
        if prior is None:
            prior = load_prior(cfg.companion_prior) if cfg.companion_prior else default_prior()
        f = lambda v: jnp.asarray(v, dtype=jnp.float32)  # noqa: E731
        return cls(
            w_position=f(cfg.w_position),
            w_trans_acc=f(cfg.w_trans_acc),
            w_rot_acc=f(cfg.w_rot_acc),
            w_heading=f(cfg.w_heading),
            w_episode_end=f(cfg.w_episode_end),
            acc_t_thresh=f(cfg.acc_t_thresh),
            acc_r_thresh=f(cfg.acc_r_thresh),
            end_penalty=f(cfg.end_penalty),
            far_m=f(cfg.far_m),
            d_sit=f(cfg.d_sit),
            d_talk=f(cfg.d_talk),
            s_d=f(cfg.s_d),
            s_th=f(cfg.s_th),
            theta_walk=f(PI / 2),
            theta_sit_talk=f(PI / 4),
            theta_sit=f(PI / 4),
            theta_talk=f(PI / 2),
            prior=prior,
        )


STATE_REWARD_NAMES: tuple[str, ...] = ("walk", "stand", "sit", "talk")  # index = UserState value


def body_frame_position(robot_pose: jax.Array, target_pos: jax.Array, target_yaw: jax.Array) -> jax.Array:
    """Robot position in the target's body frame: (2,) [m] (x forward, y left of the target)."""
    d = robot_pose[:2] - target_pos
    c, s = jnp.cos(target_yaw), jnp.sin(target_yaw)
    return jnp.stack([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def reward_terms(
    user_state_name: str,
    robot_pose: jax.Array,
    prev_cmd: jax.Array,
    cmd: jax.Array,
    target_pos: jax.Array,
    target_yaw: jax.Array,
    collided: jax.Array,
    lost: jax.Array,
    dt: float | jax.Array,
    params: RewardParams,
) -> dict[str, jax.Array]:
    """The reward terms of one env step for a static user-state reward set.

    Args:
      user_state_name: static, 'walk' | 'stand' | 'sit' | 'talk'.
      robot_pose: (3,) world x, y [m], yaw [rad].  prev_cmd, cmd: (2,) (v [m/s], omega [rad/s]) of the
      previous and current step.  target_pos: (2,) world [m].  target_yaw: () rad (body orientation).
      collided, lost: () bool.  dt: s, control period.  params: :class:`RewardParams`.

    Returns:
      dict of () float32: ``relative_position``, ``trans_acc``, ``rot_acc``, ``heading``, ``episode_end``
      (unweighted terms) and ``total`` (the weighted sum).
    """
    if user_state_name not in STATE_REWARD_NAMES:
        raise ValueError(f"user_state_name: {user_state_name!r} is not one of {STATE_REWARD_NAMES}")
    acc_t = jnp.abs(cmd[0] - prev_cmd[0]) / dt
    acc_r = jnp.abs(cmd[1] - prev_cmd[1]) / dt
    r_trans = trans_acc(acc_t, params.acc_t_thresh)
    r_rot = rot_acc(acc_r, params.acc_r_thresh)
    xy = body_frame_position(robot_pose, target_pos, target_yaw)
    if user_state_name in ("walk", "stand"):
        theta_wd = wrap_angle(robot_pose[2] - target_yaw)
        r_head = heading_walk(theta_wd, params.theta_walk)
        r_pos = position_walk(xy[0], xy[1], params.prior, params.far_m)
    else:
        to_target = target_pos - robot_pose[:2]
        bearing = jnp.arctan2(to_target[1], to_target[0])
        r_head = heading_sit_talk(wrap_angle(bearing - robot_pose[2]), params.theta_sit_talk)
        if user_state_name == "sit":
            r_pos = position_sit(xy[0], xy[1], params.d_sit, params.theta_sit, params.s_d, params.s_th)
        else:
            r_pos = position_talk(xy[0], xy[1], params.d_talk, params.theta_talk, params.s_d, params.s_th)
    # one penalty per end event: a collision and a loss in the same step count twice (the paper's Table III)
    r_end = (params.end_penalty * (jnp.asarray(collided, jnp.float32) + jnp.asarray(lost, jnp.float32))).astype(jnp.float32)
    total = (
        params.w_position * r_pos
        + params.w_trans_acc * r_trans
        + params.w_rot_acc * r_rot
        + params.w_heading * r_head
        + params.w_episode_end * r_end
    )
    return {
        "relative_position": r_pos,
        "trans_acc": r_trans,
        "rot_acc": r_rot,
        "heading": r_head,
        "episode_end": r_end,
        "total": total.astype(jnp.float32),
    }


def reward_terms_by_state(
    state_int: jax.Array,
    robot_pose: jax.Array,
    prev_cmd: jax.Array,
    cmd: jax.Array,
    target_pos: jax.Array,
    target_yaw: jax.Array,
    collided: jax.Array,
    lost: jax.Array,
    dt: float | jax.Array,
    params: RewardParams,
) -> dict[str, jax.Array]:
    """:func:`reward_terms` with a traced user state (``UserState`` value 0..3, for the 'combined' scenario):
    all four sets are evaluated (they are cheap) and the one of ``state_int`` is selected."""
    sets = [
        reward_terms(name, robot_pose, prev_cmd, cmd, target_pos, target_yaw, collided, lost, dt, params)
        for name in STATE_REWARD_NAMES
    ]
    idx = jnp.clip(jnp.asarray(state_int, dtype=jnp.int32), 0, len(sets) - 1)
    return {k: lax.select_n(idx, *[s[k] for s in sets]) for k in sets[0]}
