"""Helbing & Molnar (1995) social force model, pure JAX, written for one env (vmap it over envs).

Acceleration of person a (all quantities in m, s):

    acc_a = (v0_a e_a - v_a) / tau                                  driving term
          + sum_b w(e_a, f_ab) f_ab,   f_ab = -grad_{r_ab} V(b_ab)   other people and the robot
          + sum_B f_aB,                f_aB = -grad_{r_a} U(|r_aB|)  walls and static discs

* Person-person potential ``V(b) = v0 exp(-b / sigma)`` with the semi-minor axis b of the ellipse through a
  whose foci are b's position and the point b reaches in ``ellipse_dt``:
  ``2b = sqrt((|r_ab| + |r_ab - s_b e_b|)^2 - s_b^2)``, ``s_b = |v_b| * ellipse_dt``, ``r_ab = r_a - r_b``.
  ``e_b`` is b's desired direction (``goal_dir``), as in the paper; for the robot it is the direction of its
  velocity (a robot at rest gives a circular potential).
* Obstacle potential ``U(d) = u0 exp(-d / r_obs)``, d the distance from the person's centre to the nearest
  point of a wall segment, or to a static disc's surface (``|r_a - c| - radius``, negative inside the disc,
  so a person overlapping a pillar is pushed out).
* Field of view: a force whose source lies within +-fov_deg/2 of ``e_a`` (``e_a . (-f) >= |f| cos(phi)``)
  has weight 1, otherwise ``fov_weight``.  As in the paper, only forces from people (and the robot) are
  weighted; walls act at full strength.
* The forces are ``jax.grad`` of the potentials (the numpy oracle uses finite differences).
* People with ``desired_speed == 0`` (standing, talking, sitting) feel ``-v_a / tau``: the driving term just
  damps their velocity to zero, and they still give way to pushes.
* Inactive (padding) people feel nothing (acc 0) and exert nothing.  The robot repels people like a person
  when ``robot_repels`` is true.
* NaN guards: coincident people (|r_ab| < 1e-6 m), a person exactly on a wall or at a disc centre get no force
  from that source (no direction is defined); all norms are computed as ``sqrt(max(|x|^2, 1e-12))`` so their
  gradients stay finite, and the ellipse's ``sqrt`` is clamped at 1e-12 for the same reason.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from attend_jax.config import PeopleConfig

_EPS2 = 1.0e-12  # m^2, floor under squared norms (finite gradients at 0)
_COINCIDENT_M = 1.0e-6  # m, below this a pair / a wall contact has no defined direction: no force


@struct.dataclass
class SocialForceParams:
    """Traced parameters of the social force (defaults from SPEC.md "People")."""

    tau: float = 0.5  # s, relaxation time of the driving term
    v0: float = 2.1  # m^2/s^2, person-person potential strength V0
    sigma: float = 0.3  # m, person-person potential range
    u0: float = 10.0  # m^2/s^2, obstacle potential strength U0
    r_obs: float = 0.2  # m, obstacle potential range R
    fov_deg: float = 200.0  # deg, full field of view 2*phi
    fov_weight: float = 0.5  # weight c of forces from sources outside the field of view
    ellipse_dt: float = 2.0  # s, step time of the elliptical potential (Helbing & Molnar use 2 s)

    @classmethod
    def from_config(cls, people: PeopleConfig, ellipse_dt: float = 2.0) -> SocialForceParams:
        """Read tau, v0, sigma, u0, r_obs, fov_deg, fov_weight from ``people``; ``ellipse_dt`` [s] is ours."""
        return cls(tau=people.tau, v0=people.v0, sigma=people.sigma, u0=people.u0, r_obs=people.r_obs,
                   fov_deg=people.fov_deg, fov_weight=people.fov_weight, ellipse_dt=ellipse_dt)


def _norm(x: jax.Array) -> jax.Array:
    return jnp.sqrt(jnp.maximum(jnp.sum(x * x, axis=-1), _EPS2))


def _ped_potential(r_ab: jax.Array, step: jax.Array, e_b: jax.Array, params: SocialForceParams) -> jax.Array:
    """V(b(r_ab)) for arrays r_ab (..., 2), step (...) [m], e_b (..., 2) -> (...) [m^2/s^2]."""
    n1 = _norm(r_ab)
    n2 = _norm(r_ab - step[..., None] * e_b)
    b = 0.5 * jnp.sqrt(jnp.maximum((n1 + n2) ** 2 - step**2, _EPS2))
    return params.v0 * jnp.exp(-b / params.sigma)


def _nearest_on_segments(p: jax.Array, walls: jax.Array) -> jax.Array:
    """Nearest point of each segment to each point: p (P, 2), walls (S, 4) -> (P, S, 2)."""
    a, e = walls[None, :, :2], walls[None, :, 2:] - walls[None, :, :2]
    ee = jnp.maximum(jnp.sum(e * e, axis=-1), _EPS2)
    u = jnp.clip(jnp.sum((p[:, None, :] - a) * e, axis=-1) / ee, 0.0, 1.0)
    return a + u[..., None] * e


def social_force_autodiff(
    pos: jax.Array,
    vel: jax.Array,
    goal_dir: jax.Array,
    desired_speed: jax.Array,
    active: jax.Array,
    walls: jax.Array,
    wall_mask: jax.Array,
    discs: jax.Array,
    disc_mask: jax.Array,
    robot_pos: jax.Array,
    robot_vel: jax.Array,
    robot_repels: bool | jax.Array,
    params: SocialForceParams,
    feels_robot: jax.Array | None = None,
) -> jax.Array:
    """:func:`social_force` as ``jax.grad`` of the potentials with (..., 2) vectors: the previous
    implementation, kept as its oracle (``tests/sim/test_social_force.py``) and the env's default
    (``people.social_force``).  Same arguments and result.
    """
    n = pos.shape[0]
    # sources: the people, then the robot
    rspeed = _norm(robot_vel)
    rdir = jnp.where(rspeed > 1e-6, robot_vel / rspeed, 0.0)
    src_pos = jnp.concatenate([pos, robot_pos[None]], axis=0)  # (P+1, 2)
    src_step = jnp.concatenate([_norm(vel), jnp.where(rspeed > 1e-6, rspeed, 0.0)[None]]) * params.ellipse_dt
    src_dir = jnp.concatenate([goal_dir, rdir[None]], axis=0)
    src_on = jnp.concatenate([active, jnp.asarray(robot_repels, bool)[None]])

    r_ab = pos[:, None, :] - src_pos[None, :, :]  # (P, P+1, 2)
    step = jnp.broadcast_to(src_step[None, :], r_ab.shape[:2])
    e_b = jnp.broadcast_to(src_dir[None], r_ab.shape)
    grad_v = jax.grad(lambda r: jnp.sum(_ped_potential(r, step, e_b, params)))(r_ab)
    f_ab = -grad_v
    feels = jnp.ones((n,), bool) if feels_robot is None else feels_robot
    col_on = jnp.concatenate([jnp.ones((n, n), bool), feels[:, None]], axis=1)  # robot column: feelers only
    pair_on = (active[:, None] & src_on[None, :] & col_on
               & ~jnp.eye(n, n + 1, dtype=bool)
               & (jnp.sum(r_ab * r_ab, axis=-1) >= _COINCIDENT_M**2))
    cosphi = jnp.cos(jnp.deg2rad(0.5 * params.fov_deg))
    in_view = jnp.sum(goal_dir[:, None, :] * (-f_ab), axis=-1) >= _norm(f_ab) * cosphi
    w = jnp.where(in_view, 1.0, params.fov_weight)
    f_people = jnp.sum(jnp.where(pair_on[..., None], w[..., None] * f_ab, 0.0), axis=1)

    def u_total(p: jax.Array) -> jax.Array:
        near = _nearest_on_segments(p, walls)
        d_w = _norm(p[:, None, :] - near)
        on_w = wall_mask[None, :] & (d_w >= _COINCIDENT_M)
        u_w = jnp.where(on_w, params.u0 * jnp.exp(-d_w / params.r_obs), 0.0)
        d_c = _norm(p[:, None, :] - discs[None, :, :2])
        on_c = disc_mask[None, :] & (d_c >= _COINCIDENT_M)
        u_c = jnp.where(on_c, params.u0 * jnp.exp(-(d_c - discs[None, :, 2]) / params.r_obs), 0.0)
        return jnp.sum(u_w) + jnp.sum(u_c)

    f_obs = -jax.grad(u_total)(pos)
    drive = (desired_speed[:, None] * goal_dir - vel) / params.tau
    acc = drive + f_people + f_obs
    return jnp.where(active[:, None], acc, 0.0)


def social_force(
    pos: jax.Array,
    vel: jax.Array,
    goal_dir: jax.Array,
    desired_speed: jax.Array,
    active: jax.Array,
    walls: jax.Array,
    wall_mask: jax.Array,
    discs: jax.Array,
    disc_mask: jax.Array,
    robot_pos: jax.Array,
    robot_vel: jax.Array,
    robot_repels: bool | jax.Array,
    params: SocialForceParams,
    feels_robot: jax.Array | None = None,
) -> jax.Array:
    """Social-force acceleration of every person in one env.

    The gradients of the potentials in closed form, on separate x and y arrays of shape (P, sources)
    (:func:`social_force_autodiff` is the same model as ``jax.grad`` of the potentials; they agree to float
    rounding).  Per pair, with ``n1 = |r|``, ``d2 = r - s e``, ``n2 = |d2|``, ``2b = sqrt((n1 + n2)^2 - s^2)``:
    ``f = -dV/dr = V / sigma * (n1 + n2) / (2 * 2b) * (r / n1 + d2 / n2)``; per wall / disc, with ``q`` the
    vector from its nearest point to the person and ``d = |q|``: ``f = U(d) / r_obs * q / d`` (for a wall with
    the chain rule through the nearest point, which only removes ``q``'s rounding error along the segment).  The guards of the autodiff form
    carry over: a clamped norm or ellipse root contributes no gradient.  Measured at B = 4096 envs
    (12 people, 16 walls, 12 discs): ~40 ms of a ~155 ms env step for the autodiff form, whose
    (..., 2)-vector kernels XLA:CPU could not vectorise or fuse.

    Args:
        pos, vel: (P, 2) float32 [m], [m/s].
        goal_dir: (P, 2) float32 unit desired directions (also the facing used by the field of view).
        desired_speed: (P,) float32 [m/s], >= 0 (0 = standing still).
        active: (P,) bool; padding slots feel and exert nothing.
        walls: (S, 4) float32 x1, y1, x2, y2 [m]; wall_mask (S,) bool.
        discs: (C, 3) float32 static discs x, y, r [m]; disc_mask (C,) bool.
        robot_pos, robot_vel: (2,) float32 [m], [m/s].
        robot_repels: bool (static or traced) - the robot repels people like a person.
        params: :class:`SocialForceParams`.
        feels_robot: optional (P,) bool - who of the people feels the robot's force (default: all).

    Returns:
        acc (P, 2) float32 [m/s^2]; zero rows for inactive people.
    """
    n = pos.shape[0]
    px, py = pos[:, 0], pos[:, 1]
    # sources: the people, then the robot
    rspeed = _norm(robot_vel)
    rdir = jnp.where(rspeed > 1e-6, robot_vel / rspeed, 0.0)
    src_x = jnp.concatenate([px, robot_pos[:1]])  # (P+1,)
    src_y = jnp.concatenate([py, robot_pos[1:2]])
    src_step = jnp.concatenate([_norm(vel), jnp.where(rspeed > 1e-6, rspeed, 0.0)[None]]) * params.ellipse_dt
    src_ex = jnp.concatenate([goal_dir[:, 0], rdir[:1]])
    src_ey = jnp.concatenate([goal_dir[:, 1], rdir[1:2]])
    src_on = jnp.concatenate([active, jnp.asarray(robot_repels, bool)[None]])

    rx = px[:, None] - src_x[None, :]  # (P, P+1)
    ry = py[:, None] - src_y[None, :]
    st = src_step[None, :]
    q1 = rx * rx + ry * ry
    n1 = jnp.sqrt(jnp.maximum(q1, _EPS2))
    dx2 = rx - st * src_ex[None, :]
    dy2 = ry - st * src_ey[None, :]
    q2 = dx2 * dx2 + dy2 * dy2
    n2 = jnp.sqrt(jnp.maximum(q2, _EPS2))
    h = (n1 + n2) ** 2 - st**2
    root = jnp.sqrt(jnp.maximum(h, _EPS2))  # 2b
    v = params.v0 * jnp.exp(-0.5 * root / params.sigma)
    coef = jnp.where(h > _EPS2, v / params.sigma * 0.5 * (n1 + n2) / root, 0.0)
    g1 = jnp.where(q1 > _EPS2, 1.0 / n1, 0.0)
    g2 = jnp.where(q2 > _EPS2, 1.0 / n2, 0.0)
    fx = coef * (g1 * rx + g2 * dx2)
    fy = coef * (g1 * ry + g2 * dy2)
    feels = jnp.ones((n,), bool) if feels_robot is None else feels_robot
    col_on = jnp.concatenate([jnp.ones((n, n), bool), feels[:, None]], axis=1)  # robot column: feelers only
    pair_on = (active[:, None] & src_on[None, :] & col_on
               & ~jnp.eye(n, n + 1, dtype=bool)
               & (q1 >= _COINCIDENT_M**2))
    cosphi = jnp.cos(jnp.deg2rad(0.5 * params.fov_deg))
    in_view = -(goal_dir[:, 0, None] * fx + goal_dir[:, 1, None] * fy) >= (
        jnp.sqrt(jnp.maximum(fx * fx + fy * fy, _EPS2)) * cosphi)
    w = jnp.where(pair_on, jnp.where(in_view, 1.0, params.fov_weight), 0.0)

    # walls: nearest point of each segment, (P, S)
    ax, ay = walls[None, :, 0], walls[None, :, 1]
    ex, ey = walls[None, :, 2] - ax, walls[None, :, 3] - ay
    ee = jnp.maximum(ex * ex + ey * ey, _EPS2)
    t = ((px[:, None] - ax) * ex + (py[:, None] - ay) * ey) / ee
    u = jnp.clip(t, 0.0, 1.0)
    qx = px[:, None] - (ax + u * ex)
    qy = py[:, None] - (ay + u * ey)
    d_w = jnp.sqrt(jnp.maximum(qx * qx + qy * qy, _EPS2))
    on_w = wall_mask[None, :] & (d_w >= _COINCIDENT_M)
    k_w = jnp.where(on_w, params.u0 * jnp.exp(-d_w / params.r_obs) / params.r_obs / d_w, 0.0)
    # the nearest point's motion along the segment (the chain rule through u inside the segment) removes
    # q's rounding error along it: exactly zero in exact arithmetic, ~1e-4 of the force near a long wall in
    # float32, so it is kept, as the autodiff form has it
    along = jnp.where((t > 0.0) & (t < 1.0), (qx * ex + qy * ey) / ee, 0.0)
    qx, qy = qx - along * ex, qy - along * ey
    # static discs, (P, C)
    cx = px[:, None] - discs[None, :, 0]
    cy = py[:, None] - discs[None, :, 1]
    d_c = jnp.sqrt(jnp.maximum(cx * cx + cy * cy, _EPS2))
    on_c = disc_mask[None, :] & (d_c >= _COINCIDENT_M)
    k_c = jnp.where(on_c, params.u0 * jnp.exp(-(d_c - discs[None, :, 2]) / params.r_obs) / params.r_obs / d_c, 0.0)
    f_x = jnp.sum(w * fx, axis=1) + jnp.sum(k_w * qx, axis=1) + jnp.sum(k_c * cx, axis=1)
    f_y = jnp.sum(w * fy, axis=1) + jnp.sum(k_w * qy, axis=1) + jnp.sum(k_c * cy, axis=1)
    drive = (desired_speed[:, None] * goal_dir - vel) / params.tau
    acc = drive + jnp.stack([f_x, f_y], axis=-1)
    return jnp.where(active[:, None], acc, 0.0)


def speed_limit(desired_speed: jax.Array, vmax_factor: float | jax.Array = 1.3,
                standing_vmax: float | jax.Array = 0.5) -> jax.Array:
    """Per-person speed limit [m/s]: ``vmax_factor * desired_speed`` (SPEC), but at least ``standing_vmax``
    (default 0.5 m/s), so a standing person (desired speed 0) can still step aside when pushed instead of
    being pinned in place; its driving term damps that motion back to rest."""
    return jnp.maximum(vmax_factor * desired_speed, standing_vmax)


def integrate_people(
    pos: jax.Array, vel: jax.Array, acc: jax.Array, vmax: jax.Array, dt: float | jax.Array, frozen: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Semi-implicit Euler step: ``v' = clip_speed(v + acc dt, vmax)``, ``p' = p + v' dt``.

    Args:
        pos, vel, acc: (P, 2) float32 [m], [m/s], [m/s^2].
        vmax: (P,) float32 [m/s] speed limits (see :func:`speed_limit`).
        dt: [s] step.
        frozen: (P,) bool; frozen people (driven by a scenario, e.g. a seated target) keep pos and vel.

    Returns:
        (pos, vel) (P, 2) float32.
    """
    v = vel + acc * dt
    speed = _norm(v)
    v = v * jnp.minimum(1.0, vmax / speed)[:, None]
    p = pos + v * dt
    keep = frozen[:, None]
    return jnp.where(keep, pos, p), jnp.where(keep, vel, v)


__all__ = ["SocialForceParams", "social_force", "social_force_autodiff", "integrate_people", "speed_limit"]
