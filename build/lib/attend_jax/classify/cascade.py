"""The paper's user-state cascade (Sec. III-B) in JAX: jittable, vmappable, written for one user.

The rules, the ray-intersection definition (closed rays; parallel rays intersect only when collinear and
overlapping) and the strict/inclusive comparisons are documented in :mod:`attend_jax.classify.cascade_np`, the
numpy twin used by the robot runtime.  Both compute in float32 with the same operation order, so they
agree on every input (tested on a large random set and on hand-made edge cases).

Example::

    import jax, jax.numpy as jnp
    from attend_jax.classify.cascade import classify
    s = jax.jit(classify)(jnp.zeros(2), jnp.zeros(2), 1.7, 0.0,
                          jnp.array([[1.0, 0.0]]), jnp.array([jnp.pi]), jnp.array([True]))
    # s == UserState.TALKING (3): two people facing each other 1 m apart
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from attend_jax.classify import cascade_np as _np
from attend_jax.user_state import UserState


@struct.dataclass
class ClassifierParams:
    """Traced thresholds of the cascade (float32 scalars; sweepable with vmap)."""

    walk_speed: jax.Array | float = _np.WALK_SPEED  # () m/s, rule 1 (strict >)
    sit_ratio: jax.Array | float = _np.SIT_RATIO  # () rule 2: height < sit_ratio * ref_height
    ref_height: jax.Array | float = _np.REF_HEIGHT  # () m, H = 1.71
    talk_radius: jax.Array | float = _np.TALK_RADIUS  # () m, rule 3 (inclusive <=)
    parallel_eps: jax.Array | float = _np.PARALLEL_EPS  # () |sin| below which rays are parallel
    collinear_eps_m: jax.Array | float = _np.COLLINEAR_EPS_M  # () m, collinearity tolerance


#: module-level default (immutable pytree)
DEFAULT_PARAMS = ClassifierParams()


def _f(x: jax.Array | float) -> jax.Array:
    return jnp.asarray(x, jnp.float32)


def rays_intersect(
    p: jax.Array, yaw: jax.Array, q: jax.Array, yaw_o: jax.Array, params: ClassifierParams = DEFAULT_PARAMS
) -> jax.Array:
    """Whether the closed rays from ``p`` (2,) along ``yaw`` () and from ``q`` (2,) along ``yaw_o`` () meet.

    Returns bool ().  See :func:`attend_jax.classify.cascade_np.rays_intersect` for the definition.
    """
    p, q, yaw, yaw_o = _f(p), _f(q), _f(yaw), _f(yaw_o)
    ux, uy = jnp.cos(yaw), jnp.sin(yaw)
    wx, wy = jnp.cos(yaw_o), jnp.sin(yaw_o)
    dx = q[0] - p[0]
    dy = q[1] - p[1]
    det = ux * wy - uy * wx
    s_num = dx * wy - dy * wx
    t_num = dx * uy - dy * ux
    s_ok = jnp.where(det > 0, s_num >= 0, s_num <= 0)
    t_ok = jnp.where(det > 0, t_num >= 0, t_num <= 0)
    parallel = jnp.abs(det) <= _f(params.parallel_eps)
    collinear = jnp.abs(t_num) <= _f(params.collinear_eps_m)
    same_dir = (ux * wx + uy * wy) > 0
    ahead = (dx * ux + dy * uy) >= 0
    par_hit = collinear & (same_dir | ahead)
    return jnp.where(parallel, par_hit, s_ok & t_ok)


def cascade_evidence(
    pos: jax.Array,
    vel: jax.Array,
    height: jax.Array | float,
    yaw: jax.Array | float,
    others_pos: jax.Array,
    others_yaw: jax.Array,
    others_valid: jax.Array,
    params: ClassifierParams = DEFAULT_PARAMS,
) -> jax.Array:
    """The cascade's three tests, each on its own.

    Args: pos (2,) m, vel (2,) m/s, height () m, yaw () rad, others_pos (K, 2) m, others_yaw (K,) rad,
    others_valid (K,) bool.
    Returns: bool (3,) = [speed > walk_speed, height < sit threshold, talk geometry with some other].
    """
    pos, vel, height, yaw = _f(pos), _f(vel), _f(height), _f(yaw)
    others_pos, others_yaw = _f(others_pos), _f(others_yaw)
    speed = jnp.sqrt(vel[0] * vel[0] + vel[1] * vel[1])
    moving = speed > _f(params.walk_speed)
    low = height < _f(params.sit_ratio) * _f(params.ref_height)
    dx = others_pos[:, 0] - pos[0]
    dy = others_pos[:, 1] - pos[1]
    near = jnp.sqrt(dx * dx + dy * dy) <= _f(params.talk_radius)
    hit = jax.vmap(rays_intersect, in_axes=(None, None, 0, 0, None))(pos, yaw, others_pos, others_yaw, params)
    talk = jnp.any(jnp.asarray(others_valid, bool) & near & hit)
    return jnp.stack([moving, low, talk])


def state_from_evidence(evidence: jax.Array) -> jax.Array:
    """Apply the cascade's order to evidence bits (3,) bool -> int32 () ``UserState`` value."""
    moving, low, talk = evidence[0], evidence[1], evidence[2]
    return jnp.where(
        moving,
        jnp.int32(UserState.WALKING),
        jnp.where(
            low,
            jnp.int32(UserState.SITTING),
            jnp.where(talk, jnp.int32(UserState.TALKING), jnp.int32(UserState.STANDING)),
        ),
    ).astype(jnp.int32)


def classify(
    pos: jax.Array,
    vel: jax.Array,
    height: jax.Array | float,
    yaw: jax.Array | float,
    others_pos: jax.Array,
    others_yaw: jax.Array,
    others_valid: jax.Array,
    params: ClassifierParams = DEFAULT_PARAMS,
) -> jax.Array:
    """User state of one person by the paper's cascade.

    Args: pos (2,) m, vel (2,) m/s, height () m, yaw () rad (the user); others_pos (K, 2) m,
    others_yaw (K,) rad, others_valid (K,) bool (K may be 0; the user must not be among them).
    Returns: int32 (), a ``UserState`` value (WALKING 0, STANDING 1, SITTING 2, TALKING 3).
    """
    return state_from_evidence(
        cascade_evidence(pos, vel, height, yaw, others_pos, others_yaw, others_valid, params)
    )
