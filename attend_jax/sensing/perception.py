"""Perception model: what the robot's person detector/tracker reports for each person (SPEC "Perception").

Written for one env with ``P`` people; the caller vmaps over envs.  Per step and person:

- position = true position + N(0, pos_std^2) per axis (m);
- velocity = exponential smoothing of the finite differences of the *reported* (noisy) positions,
  ``v <- vel_alpha * (p_t - p_{t-1}) / dt + (1 - vel_alpha) * v``; a track that (re)appears starts with
  velocity 0 (no history) and its first difference is taken on the next visible step;
  or, with ``tracker = kalman`` (``PerceptionParams.kalman``), the velocity of a constant-velocity Kalman
  filter per person and axis fed the reported positions: state (p, v), transition p <- p + v dt, process
  noise of a white-noise acceleration (std ``accel_std``: Q = accel_std^2 [[dt^4/4, dt^3/2], [dt^3/2, dt^2]]),
  measurement noise ``pos_std``^2.  A new track starts at the measured position with velocity 0 and variances
  (pos_std^2, init_vel_std^2), so its first report is 0 as with the EMA.  The reported position stays the raw
  measurement either way;
- height = true height + N(0, height_std^2) (m);
- body orientation = wrap(true yaw + N(0, yaw_std^2)) to [-pi, pi) (rad; the CNN estimator of ref. [30]).

``enabled`` is a traced float (1.0 = noisy detector, 0.0 = ground truth), so one compiled step serves
both and a batch may mix them.  With ``enabled = 0`` the noise terms vanish exactly; the velocity is then
the smoothed difference of the true positions, unless the caller passes ``true_vel``, in which case the
true velocity is reported (the simplest ground truth).  With ``enabled = 1`` and ``true_vel`` given, the
estimate from noisy differences is still what is reported.

Caution (measured, see docs/CLASSIFIER.md): with the SPEC defaults (pos_std 0.05 m, vel_alpha 0.5,
dt 0.1 s) the velocity noise is ~0.29 m/s per axis, so a standing person's reported speed exceeds the
cascade's 0.1 m/s walking threshold on ~94 % of steps.  The Kalman tracker (accel_std 1.0 m/s^2) gives
~0.09 m/s per axis for a walker at a constant 1 m/s (0.05 m/s with 0.5 m/s^2; tests/test_perception.py).
The adaptive run (configs/combined.yaml) therefore uses the Kalman tracker with accel_std 0.3 m/s^2: 0.036 m/s
per axis, a still person reads as moving on ~2 % of steps, a stop is seen after ~1.1 s (docs/MODEL.md).

``TrackState.report`` keeps the step's :class:`Detections`, so the env state carries what the robot's
classifier reads (:mod:`attend_jax.eval.adaptive`).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct

from attend_jax import rng
from attend_jax.config import PerceptionConfig
from attend_jax.sim.robot import wrap_angle  # the one [-pi, pi) wrap of the package


@struct.dataclass
class PerceptionParams:
    """Traced noise parameters of the detector (float32 scalars)."""

    enabled: jax.Array | float = 1.0  # () 1.0 = noisy detector, 0.0 = ground truth (any value in [0, 1] scales noise)
    pos_std: jax.Array | float = 0.05  # () m, per-axis position noise
    vel_alpha: jax.Array | float = 0.5  # () in (0, 1], smoothing factor of the finite-difference velocity
    height_std: jax.Array | float = 0.04  # () m, height noise
    yaw_std: jax.Array | float = math.radians(15.0)  # () rad, body-orientation noise
    accel_std: jax.Array | float = 1.0  # () m/s^2, kalman: white-noise acceleration std
    init_vel_std: jax.Array | float = 1.0  # () m/s, kalman: velocity std of a new track
    # static: the velocity estimate is a constant-velocity Kalman filter's (else the EMA of differences)
    kalman: bool = struct.field(pytree_node=False, default=False)

    @classmethod
    def from_config(cls, cfg: PerceptionConfig) -> PerceptionParams:
        """Params from the ``perception`` config section (yaw given there in degrees)."""
        return cls(
            enabled=1.0 if cfg.enabled else 0.0,
            pos_std=float(cfg.pos_std),
            vel_alpha=float(cfg.vel_alpha),
            height_std=float(cfg.height_std),
            yaw_std=math.radians(cfg.yaw_std_deg),
            accel_std=float(cfg.accel_std),
            init_vel_std=float(cfg.init_vel_std),
            kalman=cfg.tracker == "kalman",
        )


@struct.dataclass
class Detections:
    """What the detector reports this step."""

    pos: jax.Array  # (P, 2) float32 m
    vel: jax.Array  # (P, 2) float32 m/s
    height: jax.Array  # (P,) float32 m
    yaw: jax.Array  # (P,) float32 rad in [-pi, pi)
    valid: jax.Array  # (P,) bool, the person was detected (visible) this step


@struct.dataclass
class TrackState:
    """Per-person tracker memory."""

    last_pos: jax.Array  # (P, 2) float32 m, last reported position
    vel: jax.Array  # (P, 2) float32 m/s, smoothed velocity (kalman: the filtered velocity)
    initialised: jax.Array  # (P,) bool, the track has a previous position
    kf_pos: jax.Array  # (P, 2) float32 m, kalman: the filtered position (zeros with the EMA)
    cov: jax.Array  # (P, 3) float32, kalman: the covariance (pp [m^2], pv [m^2/s], vv [m^2/s^2]), both axes
    # what the detector reported on the step that made this state (world frame): the robot's classifier reads the
    # tracks of the current state from here (attend_jax.eval.adaptive), as the runtime reads its tracker's output
    report: Detections


def init_tracks(num_people: int) -> TrackState:
    """Empty tracks for ``num_people`` (static) people."""
    return TrackState(
        last_pos=jnp.zeros((num_people, 2), jnp.float32),
        vel=jnp.zeros((num_people, 2), jnp.float32),
        initialised=jnp.zeros((num_people,), bool),
        kf_pos=jnp.zeros((num_people, 2), jnp.float32),
        cov=jnp.zeros((num_people, 3), jnp.float32),
        report=Detections(pos=jnp.zeros((num_people, 2), jnp.float32), vel=jnp.zeros((num_people, 2), jnp.float32),
                          height=jnp.zeros((num_people,), jnp.float32), yaw=jnp.zeros((num_people,), jnp.float32),
                          valid=jnp.zeros((num_people,), bool)),
    )


def kalman_update(pos: jax.Array, tracks: TrackState, params: PerceptionParams, dt: jax.Array | float,
                  meas_var: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """One predict + update of the constant-velocity filter for measurements ``pos`` (P, 2) [m] with variance
    ``meas_var`` [m^2]: (filtered position (P, 2), velocity (P, 2), covariance (P, 3)).  Tracks that are not
    initialised start at ``pos`` with velocity 0 and covariance (meas_var, 0, init_vel_std^2)."""
    dt = jnp.asarray(dt, jnp.float32)
    qa = jnp.asarray(params.accel_std, jnp.float32) ** 2
    cpp, cpv, cvv = tracks.cov[:, 0], tracks.cov[:, 1], tracks.cov[:, 2]
    # predict: x <- F x, C <- F C F^T + Q with F = [[1, dt], [0, 1]]
    p_pred = tracks.kf_pos + tracks.vel * dt
    ppp = cpp + 2.0 * dt * cpv + dt * dt * cvv + qa * dt ** 4 / 4.0
    ppv = cpv + dt * cvv + qa * dt ** 3 / 2.0
    pvv = cvv + qa * dt * dt
    # update with H = [1, 0]; the tiny floor keeps the gain finite for a noise-free detector
    s = ppp + meas_var + 1e-12
    k0, k1 = ppp / s, ppv / s
    innov = pos - p_pred
    p_new = p_pred + k0[:, None] * innov
    v_new = tracks.vel + k1[:, None] * innov
    cov = jnp.stack([(1.0 - k0) * ppp, (1.0 - k0) * ppv, pvv - k1 * ppv], axis=-1)
    init = tracks.initialised
    cov0 = jnp.stack([jnp.broadcast_to(meas_var, cpp.shape), jnp.zeros_like(cpp),
                      jnp.full_like(cpp, jnp.asarray(params.init_vel_std, jnp.float32) ** 2)], axis=-1)
    return (jnp.where(init[:, None], p_new, pos), jnp.where(init[:, None], v_new, 0.0),
            jnp.where(init[:, None], cov, cov0))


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
    pos = true_pos + en * params.pos_std * rng.normal(k_pos, (n, 2))  # rng.normal: jax.random.normal's bits
    height = true_height + en * params.height_std * rng.normal(k_h, (n,))
    yaw = wrap_angle(true_yaw + en * params.yaw_std * rng.normal(k_yaw, (n,)))
    vis = jnp.asarray(visible, bool)
    if params.kalman:
        meas_var = (en * jnp.asarray(params.pos_std, jnp.float32)) ** 2
        kf_pos, vel_est, kf_cov = kalman_update(pos, tracks, params, dt, meas_var)
        kf_pos, kf_cov = jnp.where(vis[:, None], kf_pos, 0.0), jnp.where(vis[:, None], kf_cov, 0.0)
    else:
        diff = (pos - tracks.last_pos) / dt
        smoothed = params.vel_alpha * diff + (1.0 - params.vel_alpha) * tracks.vel
        vel_est = jnp.where(tracks.initialised[:, None], smoothed, 0.0)
        kf_pos, kf_cov = tracks.kf_pos, tracks.cov  # unused by the EMA
    if true_vel is None:
        vel = vel_est
    else:
        vel = en * vel_est + (1.0 - en) * true_vel
    det = Detections(
        pos=jnp.where(vis[:, None], pos, tracks.last_pos).astype(jnp.float32),
        vel=jnp.where(vis[:, None], vel, 0.0).astype(jnp.float32),
        height=height.astype(jnp.float32),
        yaw=yaw.astype(jnp.float32),
        valid=vis,
    )
    new_tracks = TrackState(
        last_pos=jnp.where(vis[:, None], pos, tracks.last_pos),
        vel=jnp.where(vis[:, None], vel_est, 0.0),
        initialised=vis,
        kf_pos=kf_pos,
        cov=kf_cov,
        report=det,
    )
    return det, new_tracks
