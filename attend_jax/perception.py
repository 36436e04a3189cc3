"""Perception model: what the robot's person detector/tracker reports for each person (SPEC "Perception").

Written for one env with ``P`` people; the caller vmaps over envs.  Per step and person:

- position = true position + N(0, pos_std^2) per axis (m);
- velocity = exponential smoothing of the finite differences of the *reported* (noisy) positions,
  ``v <- vel_alpha * (p_t - p_{t-1}) / dt + (1 - vel_alpha) * v``; a track that (re)appears starts with
  velocity 0 (no history) and its first difference is taken on the next visible step;
- height = true height + N(0, height_std^2) (m);
- body orientation = wrap(true yaw + N(0, yaw_std^2)) to [-pi, pi) (rad; the CNN estimator of ref. [30]).

``enabled`` is a traced float (1.0 = noisy detector, 0.0 = ground truth), so one compiled step serves
both and a batch may mix them.  With ``enabled = 0`` the noise terms vanish exactly; the velocity is then
the smoothed difference of the true positions, unless the caller passes ``true_vel``, in which case the
true velocity is reported (the simplest ground truth).  With ``enabled = 1`` and ``true_vel`` given, the
estimate from noisy differences is still what is reported.

Caution (measured, see docs/CLASSIFIER.md): with the SPEC defaults (pos_std 0.05 m, vel_alpha 0.5,
dt 0.1 s) the velocity noise is ~0.29 m/s per axis, so a standing person's reported speed exceeds the
cascade's 0.1 m/s walking threshold on ~94 % of steps.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct

from attend_jax.config import PerceptionConfig
from attend_jax.robot import wrap_angle  # the one [-pi, pi) wrap of the package


@struct.dataclass
class PerceptionParams:
    """Traced noise parameters of the detector (float32 scalars)."""

    enabled: jax.Array | float = 1.0  # () 1.0 = noisy detector, 0.0 = ground truth (any value in [0, 1] scales noise)
    pos_std: jax.Array | float = 0.05  # () m, per-axis position noise
    vel_alpha: jax.Array | float = 0.5  # () in (0, 1], smoothing factor of the finite-difference velocity
    height_std: jax.Array | float = 0.04  # () m, height noise
    yaw_std: jax.Array | float = math.radians(15.0)  # () rad, body-orientation noise

    @classmethod
    def from_config(cls, cfg: PerceptionConfig) -> PerceptionParams:
        """Params from the ``perception`` config section (yaw given there in degrees)."""
        return cls(
            enabled=1.0 if cfg.enabled else 0.0,
            pos_std=float(cfg.pos_std),
            vel_alpha=float(cfg.vel_alpha),
            height_std=float(cfg.height_std),
            yaw_std=math.radians(cfg.yaw_std_deg),
        )


@struct.dataclass
class TrackState:
    """Per-person tracker memory."""

    last_pos: jax.Array  # (P, 2) float32 m, last reported position
    vel: jax.Array  # (P, 2) float32 m/s, smoothed velocity
    initialised: jax.Array  # (P,) bool, the track has a previous position


@struct.dataclass
class Detections:
    """What the detector reports this step."""

    pos: jax.Array  # (P, 2) float32 m
    vel: jax.Array  # (P, 2) float32 m/s
    height: jax.Array  # (P,) float32 m
    yaw: jax.Array  # (P,) float32 rad in [-pi, pi)
    valid: jax.Array  # (P,) bool, the person was detected (visible) this step


def init_tracks(num_people: int) -> TrackState:
    """Empty tracks for ``num_people`` (static) people."""
    return TrackState(
        last_pos=jnp.zeros((num_people, 2), jnp.float32),
        vel=jnp.zeros((num_people, 2), jnp.float32),
        initialised=jnp.zeros((num_people,), bool),
    )


def detect(
    key: jax.Array,
    true_pos: jax.Array,
    true_yaw: jax.Array,
    true_height: jax.Array,
    visible: jax.Array,
    tracks: TrackState,
    params: PerceptionParams,
    dt: jax.Array | float,
    true_vel: jax.Array | None = None,
) -> tuple[Detections, TrackState]:
    """One detector step for ``P`` people.

    Args:
        key: PRNG key.
        true_pos: (P, 2) m.  true_yaw: (P,) rad.  true_height: (P,) m.
        visible: (P,) bool, whether the detector sees the person this step.
        tracks: the previous :class:`TrackState`.
        params: :class:`PerceptionParams`.
        dt: () s since the previous call.
        true_vel: optional (P, 2) m/s, reported instead of the estimate when ``params.enabled == 0``.
    Returns:
        (Detections, new TrackState).  Invisible people report their last track values with valid False;
        their track is dropped so a reappearance restarts the velocity at 0.
    """
    k_pos, k_h, k_yaw = jax.random.split(key, 3)
    n = true_pos.shape[0]
    en = jnp.asarray(params.enabled, jnp.float32)
    pos = true_pos + en * params.pos_std * jax.random.normal(k_pos, (n, 2))
    height = true_height + en * params.height_std * jax.random.normal(k_h, (n,))
    yaw = wrap_angle(true_yaw + en * params.yaw_std * jax.random.normal(k_yaw, (n,)))
    diff = (pos - tracks.last_pos) / dt
    smoothed = params.vel_alpha * diff + (1.0 - params.vel_alpha) * tracks.vel
    vel_est = jnp.where(tracks.initialised[:, None], smoothed, 0.0)
    if true_vel is None:
        vel = vel_est
    else:
        vel = en * vel_est + (1.0 - en) * true_vel
    vis = jnp.asarray(visible, bool)
    new_tracks = TrackState(
        last_pos=jnp.where(vis[:, None], pos, tracks.last_pos),
        vel=jnp.where(vis[:, None], vel_est, 0.0),
        initialised=vis,
    )
    det = Detections(
        pos=jnp.where(vis[:, None], pos, tracks.last_pos).astype(jnp.float32),
        vel=jnp.where(vis[:, None], vel, 0.0).astype(jnp.float32),
        height=height.astype(jnp.float32),
        yaw=yaw.astype(jnp.float32),
        valid=vis,
    )
    return det, new_tracks
