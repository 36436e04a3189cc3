"""Robot-centred local maps and their exact Euclidean distance transform (paper Sec. IV-A, SPEC "Local maps").

All functions are written for ONE env and are pure, jittable and vmappable; shape arguments are static
Python ints.

Window geometry (robot frame: x forward, y left, metres)
-------------------------------------------------------
The window is a square of side ``window_m`` centred on the robot and aligned with its heading, split into
``N x N`` cells of side ``cell = window_m / N`` (2.5 m / 50 = 5 cm).  Row 0 is the robot's FRONT, column 0
its LEFT, so a point ``(x, y)`` lands in::

    row = floor((window_m / 2 - x) / cell),   col = floor((window_m / 2 - y) / cell)

and is inside the window iff ``0 <= row < N`` and ``0 <= col < N`` (half-open: ``x = +window_m/2`` is in
row 0, ``x = -window_m/2`` is outside).  The centre of cell ``(r, c)`` is
``x = window_m/2 - (r + 0.5) cell``, ``y = window_m/2 - (c + 0.5) cell``.  An obstacle 1 m ahead lands in
row ``floor((1.25 - 1.0) / 0.05) = 5``.

Channels (``local_maps``)
-------------------------
0. obstacles: every cell containing at least one valid LIDAR hit point (people are hit by the scan too);
1. target: every cell whose CENTRE lies in the capsule swept by the target's disc (radius
   ``person_radius``) moving at constant velocity from ``p`` to ``p + v t_pred`` (closed set: distance
   from the centre to the segment ``<= person_radius``);
2. other persons: the same rule, the union over all valid others.

Distance transform
------------------
``distance_transform`` (re-exported from :mod:`attend_jax.obs.edt`) is the exact Euclidean distance
transform, equal to ``scipy.ndimage.distance_transform_edt(~mask)``; :func:`ldm` normalises it per channel
with ``edt.normalised_distances``.  Both, and the cell marking of :func:`rasterise_points`, run native FFI
kernels on CPU when they are built, else pure JAX, with the same results bit for bit (the switch
``impl``, the config key ``obs.edt``: ``attend_jax/obs/edt.py``).  The capsule tests stay in JAX: XLA:CPU
contracts their multiply-adds into FMAs, which a native kernel could not reproduce bit for bit.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

# EMPTY_DISTANCE and distance_transform are re-exported: callers take the EDT from this module
from attend_jax.obs import edt_ffi
from attend_jax.obs.edt import EMPTY_DISTANCE, distance_transform, native_or_jax, normalised_distances  # noqa: F401


def cell_centres(resolution: int, window_m: float) -> tuple[jax.Array, jax.Array]:
    """Robot-frame coordinates of the cell centres.

    Returns:
      ``(cx, cy)``: ``cx`` (N, 1) float32, the x (forward, m) of row r's centres; ``cy`` (1, N) float32,
      the y (left, m) of column c's centres.
    """
    cell = window_m / resolution
    idx = jnp.arange(resolution, dtype=jnp.float32)
    half = jnp.float32(window_m / 2.0)
    cx = half - (idx + 0.5) * cell
    cy = half - (idx + 0.5) * cell
    return cx[:, None], cy[None, :]


def points_to_cells(xy: jax.Array, resolution: int, window_m: float) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Map robot-frame points to (row, col) cells.

    Args:
      xy: (M, 2) float, robot frame, m.

    Returns:
      ``(row, col, inside)``: (M,) int32 row and column (meaningful only where inside), (M,) bool
      ``inside`` = the point lies in the window.
    """
    cell = window_m / resolution
    half = window_m / 2.0
    row = jnp.floor((half - xy[:, 0]) / cell).astype(jnp.int32)
    col = jnp.floor((half - xy[:, 1]) / cell).astype(jnp.int32)
    inside = (row >= 0) & (row < resolution) & (col >= 0) & (col < resolution)
    return row, col, inside


def rasterise_points(xy: jax.Array, valid: jax.Array, resolution: int, window_m: float, impl: str = "auto"
                     ) -> jax.Array:
    """Binary map of the cells containing at least one valid point.

    Args:
      xy: (M, 2) float, robot frame, m.  valid: (M,) bool.
      impl: who marks the cells (the indices are computed here either way): ``"auto"`` | ``"jax"`` (a
        scatter) | ``"ffi"`` (``edt_ffi.cells_call``), as in :func:`attend_jax.obs.edt.distance_transform`.

    Returns:
      (N, N) bool.
    """
    row, col, inside = points_to_cells(xy, resolution, window_m)
    n2 = resolution * resolution
    # Points that are invalid or outside get an out-of-range index, which mode="drop" discards.
    flat = jnp.where(valid & inside, row * resolution + col, n2)

    def scatter(f: jax.Array) -> jax.Array:
        return jnp.zeros((n2,), dtype=bool).at[f].set(True, mode="drop").reshape(resolution, resolution)

    return native_or_jax(flat, scatter, lambda f: edt_ffi.cells_call(f, resolution), impl)


def rasterise_capsules(
    pos: jax.Array, vel: jax.Array, valid: jax.Array, resolution: int, window_m: float, t_pred_s: float, radius: float
) -> jax.Array:
    """Per-capsule binary maps: cells whose centre lies within ``radius`` of the segment p -> p + v t_pred.

    Args:
      pos: (K, 2) float, robot frame, m.  vel: (K, 2) float, robot frame, m/s.  valid: (K,) bool.
      t_pred_s: s, prediction horizon.  radius: m, person disc radius.

    Returns:
      (K, N, N) bool; all False for invalid entries.
    """
    cx, cy = cell_centres(resolution, window_m)  # (N, 1), (1, N)
    a = pos.astype(jnp.float32)
    s = (vel * t_pred_s).astype(jnp.float32)  # (K, 2) segment vector
    ss = jnp.sum(s * s, axis=-1)  # (K,)
    dx = cx[None] - a[:, 0, None, None]  # (K, N, 1)
    dy = cy[None] - a[:, 1, None, None]  # (K, 1, N)
    sx = s[:, 0, None, None]
    sy = s[:, 1, None, None]
    # Projection parameter onto the segment, clamped to [0, 1]; a zero-length segment is the disc.
    t = (dx * sx + dy * sy) / jnp.maximum(ss, 1e-12)[:, None, None]
    t = jnp.where(ss[:, None, None] > 0.0, jnp.clip(t, 0.0, 1.0), 0.0)
    ex = dx - t * sx
    ey = dy - t * sy
    inside = ex * ex + ey * ey <= jnp.float32(radius) ** 2
    return inside & valid[:, None, None]


def local_maps(
    hit_xy: jax.Array,
    hit_valid: jax.Array,
    target_pos: jax.Array,
    target_vel: jax.Array,
    target_valid: jax.Array,
    others_pos: jax.Array,
    others_vel: jax.Array,
    others_valid: jax.Array,
    resolution: int,
    window_m: float = 2.5,
    t_pred_s: float = 1.0,
    person_radius: float = 0.25,
    impl: str = "auto",
    others_slots: int | None = None,
) -> jax.Array:
    """The three binary local maps (LM) of one env.

    Args (robot frame: x forward, y left; metres, m/s):
      hit_xy: (n_beams, 2) LIDAR hit points.  hit_valid: (n_beams,) bool (False = no return).
      target_pos, target_vel: (2,) the detected target.  target_valid: () bool.
      others_pos, others_vel: (K, 2) the detected other persons.  others_valid: (K,) bool.
      resolution: static N.  window_m: m, window side.  t_pred_s: s, horizon of the swept capsule.
      person_radius: m, disc radius of a person.
      impl: who marks the obstacle cells, as in :func:`rasterise_points` (the same bits either way).
      others_slots: static, :func:`capsule_union`'s ``max_slots`` for the others (None: every capsule).

    Returns:
      (3, N, N) bool: obstacles, target capsule, union of the others' capsules (module docstring).
    """
    obstacles = rasterise_points(hit_xy, hit_valid, resolution, window_m, impl)
    target = rasterise_capsules(target_pos[None], target_vel[None], jnp.reshape(target_valid, (1,)), resolution,
                                window_m, t_pred_s, person_radius)[0]
    others = capsule_union(others_pos, others_vel, others_valid, resolution, window_m, t_pred_s, person_radius,
                           max_slots=others_slots)
    return jnp.stack([obstacles, target, others])


#: m, what :func:`capsules_near_window` adds to its bounds: far above the float32 rounding of the capsule test
NEAR_MARGIN_M: float = 1.0e-3


def capsules_near_window(pos: jax.Array, vel: jax.Array, valid: jax.Array, window_m: float, t_pred_s: float,
                         radius: float) -> jax.Array:
    """(K,) bool: the valid capsules (as in :func:`rasterise_capsules`) whose bounding box, grown by ``radius``
    and :data:`NEAR_MARGIN_M`, meets the window.  A capsule outside it has no cell centre within ``radius``
    of its segment, so it marks no cell."""
    a = pos.astype(jnp.float32)
    e = a + (vel * t_pred_s).astype(jnp.float32)
    m = 0.5 * window_m + radius + NEAR_MARGIN_M
    return valid & jnp.all(jnp.maximum(a, e) >= -m, axis=-1) & jnp.all(jnp.minimum(a, e) <= m, axis=-1)


def capsule_union(
    pos: jax.Array, vel: jax.Array, valid: jax.Array, resolution: int, window_m: float, t_pred_s: float, radius: float,
    max_slots: int | None = None,
) -> jax.Array:
    """``jnp.any(rasterise_capsules(...), axis=0)``: the union of K capsules, (N, N) bool.

    Same test per cell and capsule, but as one running minimum of squared distances over the K capsules
    (a Python loop over the static K): XLA fuses it into a single pass over the cells instead of
    materialising K maps and reducing them, which measured ~2x cheaper for K = 11 at N = 50.

    ``max_slots`` (static): only the first ``max_slots`` capsules of :func:`capsules_near_window` are tested
    (the others mark nothing).  The map is then the same bits as with every capsule *if at most
    ``max_slots`` capsules are near the window*, which the caller must check (``AttendEnv.step_batch`` does,
    for the whole batch, and otherwise builds the maps with every capsule): the minimum over the same
    squared distances is exact in any order.  At B = 4096 env steps (walk config, random actions) 95 % of
    the envs have no other person near the window and none more than 3, while the cell tests of 11
    capsules were ~12 % of the step."""
    if max_slots is not None and max_slots < pos.shape[0]:
        near = capsules_near_window(pos, vel, valid, window_m, t_pred_s, radius)
        order = jnp.argsort(~near, stable=True)[:max_slots]  # the near capsules first, in slot order
        pos, vel, valid = pos[order], vel[order], near[order]
    cx, cy = cell_centres(resolution, window_m)  # (N, 1), (1, N)
    r2 = jnp.float32(radius) ** 2
    best = jnp.full((resolution, resolution), jnp.inf, jnp.float32)
    for k in range(pos.shape[0]):
        a = pos[k].astype(jnp.float32)
        sv = (vel[k] * t_pred_s).astype(jnp.float32)
        ss = jnp.sum(sv * sv)
        dx = cx - a[0]
        dy = cy - a[1]
        t = (dx * sv[0] + dy * sv[1]) / jnp.maximum(ss, 1e-12)
        t = jnp.where(ss > 0.0, jnp.clip(t, 0.0, 1.0), 0.0)
        ex = dx - t * sv[0]
        ey = dy - t * sv[1]
        best = jnp.minimum(best, jnp.where(valid[k], ex * ex + ey * ey, jnp.inf))
    return best <= r2


def ego_trace_points(cmd: jax.Array, t_pred_s: float, front_m: float, segments: int) -> jax.Array:
    """(segments + 1, 2) robot-frame points [m] of the robot's front point (``front_m`` ahead of its centre)
    at ``k / segments * t_pred_s``, k = 0..segments, driving the command ``cmd`` = (v [m/s], omega [rad/s])
    exactly along its arc from the robot's current pose (the window's centre, heading +x)."""
    from attend_jax.sim.robot import unicycle_step

    t = jnp.linspace(0.0, t_pred_s, segments + 1, dtype=jnp.float32)
    poses = jax.vmap(lambda dt: unicycle_step(jnp.zeros(3, jnp.float32), cmd.astype(jnp.float32), dt))(t)
    return poses[:, :2] + front_m * jnp.stack([jnp.cos(poses[:, 2]), jnp.sin(poses[:, 2])], -1)


def ego_motion_map(cmd: jax.Array, resolution: int, window_m: float, t_pred_s: float, front_m: float,
                   mark_m: float, segments: int) -> jax.Array:
    """(N, N) bool: the cells within ``mark_m`` of the trace of :func:`ego_trace_points` (the robot's own
    motion channel, ``obs.ego_motion``): a short mark just ahead at rest, a line forward when driving, an
    arc around the centre when turning on the spot."""
    pts = ego_trace_points(cmd, t_pred_s, front_m, segments)
    seg_vel = (pts[1:] - pts[:-1]) / jnp.float32(t_pred_s)  # capsule_union sweeps p -> p + v t_pred
    return capsule_union(pts[:-1], seg_vel, jnp.ones((segments,), bool), resolution, window_m, t_pred_s, mark_m)


def route_segments(start: jax.Array, start_valid: jax.Array, pts: jax.Array, valid: jax.Array, length_m: float
                   ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The user's route ahead as ``M`` segments, cut at ``length_m`` along the path (``obs.route_hint``).

    Args:
      start: (2,) m, where the route starts (the detected target); start_valid: () bool.
      pts: (M, 2) m, the remaining waypoints in order, robot frame; valid: (M,) bool, a prefix of True.
      length_m: m, path length kept from the first node on.

    Returns:
      ``(a, b, seg_valid)``: (M, 2), (M, 2), (M,) bool; segment j runs from node j to node j + 1 of
      ``[start, pts...]`` (an undetected start is replaced by the first waypoint: a zero-length segment).
    """
    first = jnp.where(start_valid, start, pts[0])
    nodes = jnp.concatenate([first[None], pts], axis=0)  # (M + 1, 2)
    a, b = nodes[:-1], nodes[1:]
    seg_valid = valid & (start_valid | valid[0])
    length = jnp.where(seg_valid, jnp.linalg.norm(b - a, axis=-1), 0.0)
    before = jnp.cumsum(length) - length  # path length up to each segment's start
    keep = seg_valid & (before < length_m)
    frac = jnp.clip((length_m - before) / jnp.maximum(length, 1e-6), 0.0, 1.0)
    return a, a + frac[:, None] * (b - a), keep


def route_field(a: jax.Array, b: jax.Array, seg_valid: jax.Array, resolution: int, window_m: float) -> jax.Array:
    """(N, N) float32 in [0, sqrt(2)]: the distance from each cell centre to the nearest valid segment
    ``a -> b`` (robot frame, m), over ``window_m``, capped at sqrt(2) like an LDM channel (sqrt(2) everywhere
    without a segment).  Analytic, so a route that runs outside the window still shapes the field inside it:
    the LDM channel of ``obs.route_hint``."""
    cx, cy = cell_centres(resolution, window_m)
    q = jnp.stack(jnp.broadcast_arrays(cx, cy), axis=-1)[:, :, None, :]  # (N, N, 1, 2)
    ab = b - a
    u = jnp.clip(jnp.sum((q - a) * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-12), 0.0, 1.0)  # (N, N, M)
    d = jnp.linalg.norm(q - a - u[..., None] * ab, axis=-1)
    d = jnp.min(jnp.where(seg_valid, d, jnp.inf), axis=-1) / jnp.float32(window_m)
    return jnp.minimum(d, jnp.float32(math.sqrt(2.0)))


def ldm(maps: jax.Array, impl: str = "auto") -> jax.Array:
    """Local distance maps (LDM) from the binary maps.

    Args:
      maps: (C, N, N) bool.
      impl: EDT implementation, ``"auto"`` | ``"jax"`` | ``"ffi"`` (``obs.edt``, :mod:`attend_jax.obs.edt`).
        All give the same float32 values.

    Returns:
      (C, N, N) float32 in [0, sqrt(2)]: per channel the exact EDT in cells divided by N; a channel with no
      occupied cell is filled with sqrt(2) (the largest normalised distance across the window).
    """
    return normalised_distances(maps, math.sqrt(2.0), impl)
