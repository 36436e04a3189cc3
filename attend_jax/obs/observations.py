"""The four state representations of the paper (Sec. V-A): LDM, LM, LID, OI.

Each builder is a pure, jittable function of ONE env's :class:`ObsInputs` (robot frame: x forward, y left;
metres, m/s) and static shape arguments; the env vmaps it.  The inputs come from the DETECTED (noisy)
tracks and the scan.

==========  ====================================  ==========================================================
kind        shape                                 values
==========  ====================================  ==========================================================
``ldm``     (3, N, N) float32                     [0, sqrt(2)]: EDT of each local map / N (``maps.ldm``)
``lm``      (3, N, N) float32                     {0, 1}: the binary local maps (``maps.local_maps``)
``lid``     (n_beams + 4 + 4 k_others,) float32   ranges / max_range in [0, 1]; then target and the k nearest
                                                  others as (x / pos_scale_m, y / pos_scale_m,
                                                  vx / vel_scale_mps, vy / vel_scale_mps), zero when absent
``oi``      (3, oi_height, oi_width) float32      {0, 1}: one-hot obstacle / target / other panorama
==========  ====================================  ==========================================================

With ``obs.ego_motion`` the map kinds carry a 4th channel, (4, N, N): the robot's own motion at its current
command (:func:`attend_jax.obs.maps.ego_motion_map`), binary for LM, distance-transformed for LDM.  With
``obs.route_hint`` LDM carries one more (last) channel: the distance to the user's route ahead
(:func:`attend_jax.obs.maps.route_field`).

OI rendering (a panoramic camera at ``oi_camera_height_m`` above the floor)
--------------------------------------------------------------------------
Column ``c`` looks at robot-frame azimuth ``phi_c = 2 pi c / W`` (column 0 straight ahead, increasing to the
left, counter-clockwise, like the beams) and takes the scan's nearest beam, ``k = round(c n_beams / W) mod
n_beams`` (W = 360 columns from 720 beams: every second beam).  Row ``r`` (row 0 at the top) is the ray at
elevation ``e_r = vfov/2 - (r + 0.5) vfov / H``.  A beam that hit an object of height ``hit_height`` at range
``rho`` paints the rows whose elevation lies in ``[atan2(-h_cam, rho), atan2(hit_height - h_cam, rho)]``,
i.e. the object's vertical extent from the floor to its top seen from the camera, in the channel of what the
beam hit (0 static/wall, 1 target, 2 other person); a beam that hit nothing leaves its column empty.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp

from attend_jax.obs import maps as maps_lib

KINDS: tuple[str, ...] = ("ldm", "lm", "lid", "oi")

HIT_NONE, HIT_STATIC, HIT_TARGET, HIT_OTHER = 0, 1, 2, 3


@flax.struct.dataclass
class ObsInputs:
    """What the robot senses in one step, robot frame (x forward, y left), from the detected tracks."""

    ranges: jax.Array  # (n_beams,) m, clipped scan ranges
    hit_kind: jax.Array  # (n_beams,) int32: 0 none, 1 static/wall, 2 target, 3 other person
    hit_height: jax.Array  # (n_beams,) m, height of the object each beam hit (0 for none)
    hit_xy: jax.Array  # (n_beams, 2) m, hit points
    hit_valid: jax.Array  # (n_beams,) bool, the beam returned a hit
    target_pos: jax.Array  # (2,) m, detected target position
    target_vel: jax.Array  # (2,) m/s, detected target velocity
    target_valid: jax.Array  # () bool, the target is detected
    others_pos: jax.Array  # (K_all, 2) m
    others_vel: jax.Array  # (K_all, 2) m/s
    others_valid: jax.Array  # (K_all,) bool
    robot_cmd: jax.Array | None = None  # (2,) m/s, rad/s, the command the robot is executing (ego motion)
    route_xy: jax.Array | None = None  # (M, 2) m, the user's remaining waypoints in order (obs.route_hint)
    route_valid: jax.Array | None = None  # (M,) bool, a prefix of True


def observation_shape(
    kind: str, resolution: int, n_beams: int, k_others: int, oi_height: int, oi_width: int,
    ego_motion: bool = False, route_hint: bool = False,
) -> tuple[int, ...]:
    """Static shape of one env's observation of ``kind`` (``ego_motion``: LDM / LM with a 4th channel;
    ``route_hint``: LDM with one more, after it)."""
    if kind in ("ldm", "lm"):
        return (3 + int(ego_motion) + int(route_hint and kind == "ldm"), resolution, resolution)
    if kind == "lid":
        return (n_beams + 4 + 4 * k_others,)
    if kind == "oi":
        return (3, oi_height, oi_width)
    raise ValueError(f"obs kind: {kind!r} is not one of {KINDS}")


#: (front_m [m], mark_m [m], segments) of the ego-motion channel (``obs.ego_motion``; robot.radius,
#: obs.ego_mark_m, obs.ego_segments), or None without it
Ego = tuple[float, float, int] | None


def _maps(inp: ObsInputs, resolution: int, window_m: float, t_pred_s: float, person_radius: float,
          ego: Ego = None, edt: str = "auto", others_slots: int | None = None) -> jax.Array:
    m = maps_lib.local_maps(
        inp.hit_xy,
        inp.hit_valid,
        inp.target_pos,
        inp.target_vel,
        inp.target_valid,
        inp.others_pos,
        inp.others_vel,
        inp.others_valid,
        resolution,
        window_m,
        t_pred_s,
        person_radius,
        impl=edt,
        others_slots=others_slots,
    )
    if ego is None:
        return m
    front_m, mark_m, segments = ego
    own = maps_lib.ego_motion_map(inp.robot_cmd, resolution, window_m, t_pred_s, front_m, mark_m, segments)
    return jnp.concatenate([m, own[None]], axis=0)


def lm_observation(
    inp: ObsInputs, resolution: int, window_m: float = 2.5, t_pred_s: float = 1.0, person_radius: float = 0.25,
    ego: Ego = None, edt: str = "auto", others_slots: int | None = None,
) -> jax.Array:
    """LM: (3, N, N) float32 in {0, 1}, the binary local maps (4 channels with ``ego``; ``edt``: who marks
    the obstacle cells, ``obs.edt``; ``others_slots``: ``maps.capsule_union``'s ``max_slots``)."""
    return _maps(inp, resolution, window_m, t_pred_s, person_radius, ego, edt, others_slots).astype(jnp.float32)


def ldm_observation(
    inp: ObsInputs, resolution: int, window_m: float = 2.5, t_pred_s: float = 1.0, person_radius: float = 0.25,
    ego: Ego = None, route_m: float | None = None, edt: str = "auto", others_slots: int | None = None,
) -> jax.Array:
    """LDM: (3, N, N) float32 in [0, sqrt(2)], exact EDT / N of each local map, empty channel = sqrt(2)
    (4 channels with ``ego``: the robot's own motion, :func:`attend_jax.obs.maps.ego_motion_map`; one more with
    ``route_m``: the user's route ahead cut at ``route_m`` metres, :func:`attend_jax.obs.maps.route_field`).
    ``edt``: the EDT implementation, ``obs.edt`` (:mod:`attend_jax.obs.edt`; the same values either way);
    ``others_slots``: ``maps.capsule_union``'s ``max_slots`` (static; None = every capsule)."""
    out = maps_lib.ldm(_maps(inp, resolution, window_m, t_pred_s, person_radius, ego, edt, others_slots), edt)
    if route_m is None:
        return out
    a, b, ok = maps_lib.route_segments(inp.target_pos, inp.target_valid, inp.route_xy, inp.route_valid, route_m)
    return jnp.concatenate([out, maps_lib.route_field(a, b, ok, resolution, window_m)[None]], axis=0)


def _track_features(pos: jax.Array, vel: jax.Array, valid: jax.Array, pos_scale_m, vel_scale_mps) -> jax.Array:
    f = jnp.concatenate([pos / pos_scale_m, vel / vel_scale_mps], axis=-1)
    return jnp.where(valid[..., None], f, 0.0)


def lid_observation(
    inp: ObsInputs,
    k_others: int,
    max_range: float = 20.0,
    pos_scale_m: float = 5.0,
    vel_scale_mps: float = 2.0,
) -> jax.Array:
    """LID: (n_beams + 4 + 4 k_others,) float32.

    ``ranges / max_range`` in [0, 1], then the target ``(x, y) / pos_scale_m, (vx, vy) / vel_scale_mps``
    (zeros if not detected), then the ``k_others`` nearest valid others by distance, same four numbers,
    zero padded.  ``pos_scale_m`` (5 m, a few times the map window) and ``vel_scale_mps`` (2 m/s, above
    walking speed) keep the features of order 1; they are not clipped.
    """
    ranges = jnp.clip(inp.ranges / max_range, 0.0, 1.0)
    target = _track_features(inp.target_pos, inp.target_vel, inp.target_valid, pos_scale_m, vel_scale_mps)
    k_all = inp.others_pos.shape[0]
    d = jnp.where(inp.others_valid, jnp.linalg.norm(inp.others_pos, axis=-1), jnp.inf)
    if k_all >= k_others:
        order = jnp.argsort(d)[:k_others]
        pos, vel, valid = inp.others_pos[order], inp.others_vel[order], inp.others_valid[order]
    else:  # fewer slots than requested: pad
        pad = k_others - k_all
        order = jnp.argsort(d)
        pos = jnp.concatenate([inp.others_pos[order], jnp.zeros((pad, 2))], 0)
        vel = jnp.concatenate([inp.others_vel[order], jnp.zeros((pad, 2))], 0)
        valid = jnp.concatenate([inp.others_valid[order], jnp.zeros((pad,), bool)], 0)
    others = _track_features(pos, vel, valid, pos_scale_m, vel_scale_mps).reshape(-1)
    return jnp.concatenate([ranges, target, others]).astype(jnp.float32)


def oi_observation(
    inp: ObsInputs, oi_height: int, oi_width: int, camera_height_m: float = 1.0, vfov_deg: float = 60.0
) -> jax.Array:
    """OI: (3, oi_height, oi_width) float32 in {0, 1}, the panorama rendered from the scan (module docstring)."""
    n_beams = inp.ranges.shape[0]
    cols = jnp.arange(oi_width)
    beam = jnp.round(cols * (n_beams / oi_width)).astype(jnp.int32) % n_beams  # (W,)
    rho = jnp.maximum(inp.ranges[beam], 1e-3)
    kind = inp.hit_kind[beam]
    top = jnp.arctan2(inp.hit_height[beam] - camera_height_m, rho)  # (W,) rad
    bottom = jnp.arctan2(-camera_height_m, rho)
    vfov = jnp.deg2rad(vfov_deg)  # traced (params), so no math.radians
    rows = jnp.arange(oi_height, dtype=jnp.float32)
    elev = vfov / 2.0 - (rows + 0.5) * (vfov / oi_height)  # (H,) rad, row 0 at the top
    painted = (elev[:, None] >= bottom[None, :]) & (elev[:, None] <= top[None, :]) & (kind[None, :] != HIT_NONE)
    chan = jnp.arange(1, 4)[:, None, None]  # hit kind of channel 0, 1, 2
    return (painted[None] & (kind[None, None, :] == chan)).astype(jnp.float32)


def build_observation(
    kind: str,
    inputs: ObsInputs,
    resolution: int = 50,
    k_others: int = 5,
    oi_height: int = 32,
    oi_width: int = 360,
    window_m: float = 2.5,
    t_pred_s: float = 1.0,
    person_radius: float = 0.25,
    max_range: float = 20.0,
    oi_camera_height_m: float = 1.0,
    oi_vfov_deg: float = 60.0,
    pos_scale_m: float = 5.0,
    vel_scale_mps: float = 2.0,
    ego: Ego = None,
    route_m: float | None = None,
    edt: str = "auto",
    others_slots: int | None = None,
) -> jax.Array:
    """Dispatch on the static ``kind``; shape ``observation_shape(kind, ...)``.  The arguments mirror
    ``ObsConfig`` (resolution, k_others, oi_*, window_m, t_pred_s), ``LidarConfig.max_range`` and
    ``PeopleConfig.radius``; ``ego`` (static) adds the own-motion channel to LDM / LM (``obs.ego_motion``,
    from ``inputs.robot_cmd``), ``route_m`` (static) the user's-route channel to LDM (``obs.route_hint``,
    from ``inputs.route_xy``); ``edt`` (static) the EDT / cell-marking implementation of LDM / LM
    (``obs.edt``: ``"auto"`` | ``"jax"`` | ``"ffi"``, :mod:`attend_jax.obs.edt`); ``others_slots`` (static) the
    others' capsule slots of LDM / LM (``maps.capsule_union``'s ``max_slots``: exact only under its condition)."""
    if kind == "ldm":
        return ldm_observation(inputs, resolution, window_m, t_pred_s, person_radius, ego, route_m, edt, others_slots)
    if kind == "lm":
        return lm_observation(inputs, resolution, window_m, t_pred_s, person_radius, ego, edt, others_slots)
    if kind == "lid":
        return lid_observation(inputs, k_others, max_range, pos_scale_m, vel_scale_mps)
    if kind == "oi":
        return oi_observation(inputs, oi_height, oi_width, oi_camera_height_m, oi_vfov_deg)
    raise ValueError(f"obs kind: {kind!r} is not one of {KINDS}")
