"""The paper's user-state cascade (Sec. III-B) in plain numpy, for the robot runtime (no JAX import).

Rules, in the paper's order (SPEC "User-state classifier"):

1. speed ``|vel| > walk_speed`` (0.1 m/s, strict)                      -> WALKING
2. height ``< sit_ratio * ref_height`` (0.55 * 1.71 m, strict)          -> SITTING
3. another valid person within ``talk_radius`` (2.0 m, inclusive) whose orientation ray and the user's
   orientation ray intersect                                             -> TALKING
4. otherwise                                                             -> STANDING

Ray intersection.  The user's ray is ``p + s*u(yaw)``, the other's ``q + t*u(yaw_o)``, ``u(a) = (cos a,
sin a)``.  They intersect iff some ``s >= 0`` and ``t >= 0`` solve ``p + s*u = q + t*w`` (closed rays:
meeting exactly at an origin, ``s = 0`` or ``t = 0``, counts; two people at the same point intersect).
With ``det = cross(u, w)`` and ``d = q - p``: ``s = cross(d, w)/det``, ``t = cross(d, u)/det``; the signs
are tested without dividing.  Parallel rays (``|det| <= parallel_eps``, i.e. the directions differ from
parallel by less than ~1e-6 rad) intersect iff they lie on one line (``|cross(d, u)| <= collinear_eps_m``)
and overlap: facing each other head-on (``d.u >= 0``, the other is ahead of the user) or pointing the same
way (a collinear queue, where the rear ray contains the front one).  This is the exact closed-ray
definition, so the limit of nearly parallel rays is respected; head-on facing with exact orientations is
the canonical talking pose and is therefore TALKING.

Arithmetic is float32 with the same operation order as :mod:`attend_jax.classify.cascade` so the two agree bit
for bit on the comparisons (a test checks this on a large random set).  Every function broadcasts over
leading batch dimensions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from attend_jax.user_state import UserState

#: defaults of the cascade, shared with the JAX version
WALK_SPEED = 0.1  # m/s, rule 1 threshold (strict >)
SIT_RATIO = 0.55  # rule 2: height < SIT_RATIO * REF_HEIGHT
REF_HEIGHT = 1.71  # m, H: mean height of Japanese men in their twenties (paper)
TALK_RADIUS = 2.0  # m, rule 3: other person within this distance (inclusive), Hall's social distance
PARALLEL_EPS = 1e-6  # |sin(angle between rays)| at or below which rays are treated as parallel
COLLINEAR_EPS_M = 1e-5  # m, perpendicular offset at or below which parallel rays are on one line

F32 = np.float32


@dataclass(frozen=True)
class CascadeParams:
    """Thresholds of the cascade (plain floats; the JAX twin is ``attend_jax.classify.cascade.ClassifierParams``)."""

    walk_speed: float = WALK_SPEED  # m/s
    sit_ratio: float = SIT_RATIO  # dimensionless
    ref_height: float = REF_HEIGHT  # m
    talk_radius: float = TALK_RADIUS  # m
    parallel_eps: float = PARALLEL_EPS  # dimensionless (sine)
    collinear_eps_m: float = COLLINEAR_EPS_M  # m


def _cross(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    return ax * by - ay * bx


def rays_intersect(
    p: np.ndarray, yaw: np.ndarray, q: np.ndarray, yaw_o: np.ndarray, params: CascadeParams = CascadeParams()
) -> np.ndarray:
    """Whether the closed rays from ``p`` along ``yaw`` and from ``q`` along ``yaw_o`` intersect.

    Args: p, q (..., 2) m; yaw, yaw_o (...) rad.  Broadcasts.  Returns bool (...).
    """
    p = np.asarray(p, F32)
    q = np.asarray(q, F32)
    yaw = np.asarray(yaw, F32)
    yaw_o = np.asarray(yaw_o, F32)
    ux, uy = np.cos(yaw), np.sin(yaw)
    wx, wy = np.cos(yaw_o), np.sin(yaw_o)
    dx = q[..., 0] - p[..., 0]
    dy = q[..., 1] - p[..., 1]
    det = _cross(ux, uy, wx, wy)
    s_num = _cross(dx, dy, wx, wy)
    t_num = _cross(dx, dy, ux, uy)
    s_ok = np.where(det > 0, s_num >= 0, s_num <= 0)
    t_ok = np.where(det > 0, t_num >= 0, t_num <= 0)
    parallel = np.abs(det) <= F32(params.parallel_eps)
    collinear = np.abs(t_num) <= F32(params.collinear_eps_m)
    same_dir = (ux * wx + uy * wy) > 0
    ahead = (dx * ux + dy * uy) >= 0
    par_hit = collinear & (same_dir | ahead)
    return np.where(parallel, par_hit, s_ok & t_ok)


def cascade_evidence(
    pos: np.ndarray,
    vel: np.ndarray,
    height: np.ndarray,
    yaw: np.ndarray,
    others_pos: np.ndarray,
    others_yaw: np.ndarray,
    others_valid: np.ndarray,
    params: CascadeParams = CascadeParams(),
) -> np.ndarray:
    """The three tests of the cascade, each evaluated on its own (no short-circuit).

    Args: pos (..., 2) m, vel (..., 2) m/s, height (...) m, yaw (...) rad, others_pos (..., K, 2) m,
    others_yaw (..., K) rad, others_valid (..., K) bool.
    Returns: bool (..., 3): [moving (speed > walk_speed), low (height < sit threshold), talk geometry].
    """
    pos = np.asarray(pos, F32)
    vel = np.asarray(vel, F32)
    height = np.asarray(height, F32)
    yaw = np.asarray(yaw, F32)
    others_pos = np.asarray(others_pos, F32)
    others_yaw = np.asarray(others_yaw, F32)
    others_valid = np.asarray(others_valid, bool)
    speed = np.sqrt(vel[..., 0] * vel[..., 0] + vel[..., 1] * vel[..., 1])
    moving = speed > F32(params.walk_speed)
    low = height < F32(params.sit_ratio) * F32(params.ref_height)
    dx = others_pos[..., 0] - pos[..., None, 0]
    dy = others_pos[..., 1] - pos[..., None, 1]
    near = np.sqrt(dx * dx + dy * dy) <= F32(params.talk_radius)
    hit = rays_intersect(pos[..., None, :], yaw[..., None], others_pos, others_yaw, params)
    talk = np.any(others_valid & near & hit, axis=-1)
    return np.stack(np.broadcast_arrays(moving, low, talk), axis=-1)


def state_from_evidence(evidence: np.ndarray) -> np.ndarray:
    """Apply the cascade's order to evidence bits (..., 3) -> int32 (...) ``UserState`` values."""
    evidence = np.asarray(evidence, bool)
    moving, low, talk = evidence[..., 0], evidence[..., 1], evidence[..., 2]
    out = np.where(
        moving,
        int(UserState.WALKING),
        np.where(low, int(UserState.SITTING), np.where(talk, int(UserState.TALKING), int(UserState.STANDING))),
    )
    return out.astype(np.int32)


def classify(
    pos: np.ndarray,
    vel: np.ndarray,
    height: np.ndarray | float,
    yaw: np.ndarray | float,
    others_pos: np.ndarray,
    others_yaw: np.ndarray,
    others_valid: np.ndarray,
    params: CascadeParams = CascadeParams(),
) -> np.ndarray:
    """User state by the paper's cascade; same signature and result as ``attend_jax.classify.cascade.classify``.

    Args: pos (2,) m, vel (2,) m/s, height () m, yaw () rad, others_pos (K, 2) m, others_yaw (K,) rad,
    others_valid (K,) bool (K may be 0).  Leading batch dimensions broadcast.
    Returns: int32 () (or (...)), a ``UserState`` value (WALKING 0, STANDING 1, SITTING 2, TALKING 3).
    """
    ev = cascade_evidence(pos, vel, height, yaw, others_pos, others_yaw, others_valid, params)
    return state_from_evidence(ev)
