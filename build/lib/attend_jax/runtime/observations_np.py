"""Numpy twin of :mod:`attend_jax.obs.observations`: the four state representations (LDM, LM, LID, OI), no JAX.

Shapes, value ranges and the float32 operation order are those of the JAX builders (see that module's
table); ``tests/runtime/test_runtime_parity.py`` compares them on random scenes.  Everything is robot frame
(x forward, y left), metres and m/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from attend_jax.runtime import maps_np

F32 = np.float32

KINDS: tuple[str, ...] = ("ldm", "lm", "lid", "oi")
HIT_NONE, HIT_STATIC, HIT_TARGET, HIT_OTHER = 0, 1, 2, 3


@dataclass(frozen=True)
class ObsInputsNp:
    """What the robot senses in one step (numpy twin of ``observations.ObsInputs``)."""

    ranges: np.ndarray  # (n_beams,) float32 m, clipped scan ranges
    hit_kind: np.ndarray  # (n_beams,) int32: 0 none, 1 static/wall, 2 target, 3 other person
    hit_height: np.ndarray  # (n_beams,) float32 m, height of what each beam hit (0 for none)
    hit_xy: np.ndarray  # (n_beams, 2) float32 m, hit points
    hit_valid: np.ndarray  # (n_beams,) bool, the beam returned a hit
    target_pos: np.ndarray  # (2,) float32 m
    target_vel: np.ndarray  # (2,) float32 m/s
    target_valid: bool  # the target is detected
    others_pos: np.ndarray  # (K, 2) float32 m
    others_vel: np.ndarray  # (K, 2) float32 m/s
    others_valid: np.ndarray  # (K,) bool
    robot_cmd: np.ndarray | None = None  # (2,) m/s, rad/s, the command being executed (ego-motion channel)
    route_xy: np.ndarray | None = None  # (M, 2) float32 m, the user's remaining route waypoints in order


@dataclass(frozen=True)
class ObsParams:
    """Observation parameters that ``policy.json`` does not carry (defaults = ``ObsConfig``/``LidarConfig``/
    ``PeopleConfig`` and the JAX builders' defaults).  Resolution, k_others and the OI size come from the
    policy's input shape."""

    window_m: float = 2.5  # m, side of the local-map window
    t_pred_s: float = 1.0  # s, horizon of the persons' swept capsules
    person_radius: float = 0.25  # m, person disc radius
    max_range: float = 20.0  # m, LIDAR max range (LID normalisation)
    oi_camera_height_m: float = 1.0  # m, virtual OI camera height
    oi_vfov_deg: float = 60.0  # deg, OI vertical field of view
    pos_scale_m: float = 5.0  # m, LID position normalisation
    vel_scale_mps: float = 2.0  # m/s, LID velocity normalisation
    ego_front_m: float = 0.3  # m, robot.radius: the ego-motion trace starts this far ahead (4-channel maps)
    ego_mark_m: float = 0.1  # m, obs.ego_mark_m
    ego_segments: int = 5  # obs.ego_segments
    route_hint_m: float = 0.0  # m, obs.route_hint_m of a policy with the route channel (0 = no such channel)


def beam_dirs(n_beams: int) -> tuple[np.ndarray, np.ndarray]:
    """(cos, sin) float32 (n_beams,) of beam k's robot-frame bearing 2 pi k / n_beams (as ``lidar._beam_dirs``)."""
    k = np.arange(n_beams, dtype=np.float64)
    ang = 2.0 * np.pi * k / n_beams
    return np.cos(ang).astype(F32), np.sin(ang).astype(F32)


def scan_points(ranges: np.ndarray, cos_sin: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Robot-frame hit points (n_beams, 2) float32 [m] of a scan (as ``lidar.raycast_points``)."""
    r = np.asarray(ranges, F32)
    c, s = cos_sin if cos_sin is not None else beam_dirs(r.shape[0])
    return np.stack([r * c, r * s], axis=-1)


def _maps(inp: ObsInputsNp, resolution: int, p: ObsParams, ego: bool = False) -> np.ndarray:
    cmd = (np.zeros(2, F32) if inp.robot_cmd is None else np.asarray(inp.robot_cmd, F32)) if ego else None
    return maps_np.local_maps(inp.hit_xy, inp.hit_valid, inp.target_pos, inp.target_vel, inp.target_valid,
                              inp.others_pos, inp.others_vel, inp.others_valid, resolution, p.window_m,
                              p.t_pred_s, p.person_radius,
                              ego=None if cmd is None else (cmd, p.ego_front_m, p.ego_mark_m, p.ego_segments))


def lm_observation(inp: ObsInputsNp, resolution: int, p: ObsParams = ObsParams(), ego: bool = False) -> np.ndarray:
    """LM: (3, N, N) float32 in {0, 1} (4 channels with ``ego``: the robot's own motion)."""
    return _maps(inp, resolution, p, ego).astype(F32)


def ldm_observation(inp: ObsInputsNp, resolution: int, p: ObsParams = ObsParams(), ego: bool = False) -> np.ndarray:
    """LDM: (3, N, N) float32 in [0, sqrt(2)] (4 channels with ``ego``; one more, last, with
    ``p.route_hint_m > 0``: the distance to the user's route ahead, from ``inp.route_xy``)."""
    out = maps_np.ldm(_maps(inp, resolution, p, ego))
    if p.route_hint_m <= 0.0:
        return out
    if inp.route_xy is None:
        raise ValueError("this policy's input has a route channel: ObsInputsNp.route_xy is needed")
    pts = np.asarray(inp.route_xy, F32).reshape(-1, 2)
    if pts.shape[0] == 0:  # past the final waypoint: no route ahead, the empty channel
        pts, valid = np.zeros((1, 2), F32), np.zeros(1, bool)
    else:
        valid = np.ones(pts.shape[0], bool)
    a, b, ok = maps_np.route_segments(inp.target_pos, bool(inp.target_valid), pts, valid, p.route_hint_m)
    return np.concatenate([out, maps_np.route_field(a, b, ok, resolution, p.window_m)[None]], axis=0)


def _track_features(pos: np.ndarray, vel: np.ndarray, valid: np.ndarray, p: ObsParams) -> np.ndarray:
    f = np.concatenate([np.asarray(pos, F32) / F32(p.pos_scale_m), np.asarray(vel, F32) / F32(p.vel_scale_mps)],
                       axis=-1)
    return np.where(np.asarray(valid, bool)[..., None], f, F32(0.0)).astype(F32)


def lid_observation(inp: ObsInputsNp, k_others: int, p: ObsParams = ObsParams()) -> np.ndarray:
    """LID: (n_beams + 4 + 4 k_others,) float32: ranges / max_range, target, the k nearest valid others."""
    ranges = np.clip(np.asarray(inp.ranges, F32) / F32(p.max_range), F32(0.0), F32(1.0))
    target = _track_features(inp.target_pos, inp.target_vel, np.asarray(inp.target_valid), p)
    opos = np.asarray(inp.others_pos, F32).reshape(-1, 2)
    ovel = np.asarray(inp.others_vel, F32).reshape(-1, 2)
    oval = np.asarray(inp.others_valid, bool).reshape(-1)
    d = np.where(oval, np.sqrt(opos[:, 0] * opos[:, 0] + opos[:, 1] * opos[:, 1]), np.inf)
    order = np.argsort(d, kind="stable")[:k_others]  # jnp.argsort is stable too
    pad = k_others - order.shape[0]
    pos = np.concatenate([opos[order], np.zeros((pad, 2), F32)])
    vel = np.concatenate([ovel[order], np.zeros((pad, 2), F32)])
    valid = np.concatenate([oval[order], np.zeros(pad, bool)])
    others = _track_features(pos, vel, valid, p).reshape(-1)
    return np.concatenate([ranges, target, others]).astype(F32)


def oi_observation(inp: ObsInputsNp, oi_height: int, oi_width: int, p: ObsParams = ObsParams()) -> np.ndarray:
    """OI: (3, oi_height, oi_width) float32 in {0, 1}: one-hot obstacle / target / other panorama."""
    ranges = np.asarray(inp.ranges, F32)
    n_beams = ranges.shape[0]
    cols = np.arange(oi_width, dtype=F32)
    beam = np.round(cols * F32(n_beams / oi_width)).astype(np.int32) % n_beams  # (W,)
    rho = np.maximum(ranges[beam], F32(1e-3))
    kind = np.asarray(inp.hit_kind, np.int32)[beam]
    height = np.asarray(inp.hit_height, F32)[beam]
    top = np.arctan2(height - F32(p.oi_camera_height_m), rho)  # (W,) rad
    bottom = np.arctan2(F32(-p.oi_camera_height_m), rho)
    vfov = F32(math.radians(p.oi_vfov_deg))
    rows = np.arange(oi_height, dtype=F32)
    elev = vfov / F32(2.0) - (rows + F32(0.5)) * (vfov / F32(oi_height))  # (H,) rad, row 0 at the top
    painted = (elev[:, None] >= bottom[None, :]) & (elev[:, None] <= top[None, :]) & (kind[None, :] != HIT_NONE)
    chan = np.arange(1, 4)[:, None, None]
    return (painted[None] & (kind[None, None, :] == chan)).astype(F32)


def build_observation(kind: str, inp: ObsInputsNp, shape: tuple[int, ...], p: ObsParams = ObsParams()) -> np.ndarray:
    """The observation of ``kind`` with the policy's input ``shape`` ((3, N, N), (3, H, W) or (n,); a map
    input with a 4th channel besides the route channel (``p.route_hint_m > 0``, LDM) carries the ego-motion
    channel built from ``inp.robot_cmd``)."""
    if kind == "ldm":
        return ldm_observation(inp, shape[-1], p, ego=shape[0] - int(p.route_hint_m > 0.0) == 4)
    if kind == "lm":
        return lm_observation(inp, shape[-1], p, ego=shape[0] == 4)
    if kind == "lid":
        n_beams = np.asarray(inp.ranges).shape[0]
        k, rem = divmod(shape[0] - n_beams - 4, 4)
        if rem or k < 0:
            raise ValueError(f"lid input of {shape[0]} values does not fit {n_beams} beams + 4 + 4 k")
        return lid_observation(inp, k, p)
    if kind == "oi":
        return oi_observation(inp, shape[1], shape[2], p)
    raise ValueError(f"obs kind: {kind!r} is not one of {KINDS}")
