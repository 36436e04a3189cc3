"""Numpy twin of :mod:`attend_jax.obs.maps`: robot-centred local maps, exact EDT and LDM, without JAX.

Same geometry and the same float32 operation order as the JAX module, so the two agree cell for cell
(``tests/test_runtime_parity.py`` checks it on random scenes for every resolution):

* window of side ``window_m`` (2.5 m) centred on the robot, aligned with its heading; row 0 = robot front,
  column 0 = robot left; a robot-frame point ``(x, y)`` lands in
  ``row = floor((window_m/2 - x) / cell)``, ``col = floor((window_m/2 - y) / cell)``, ``cell = window_m / N``;
* channel 0: cells holding at least one valid LIDAR hit; channel 1: cells whose centre lies within
  ``person_radius`` of the segment ``p -> p + v t_pred`` of the target; channel 2: the union of the same for
  the other persons;
* LDM: per channel the exact Euclidean distance (in cells) from each cell centre to the nearest occupied cell,
  divided by N; an empty channel is sqrt(2).

EDT algorithm (exact, integer arithmetic, different from the JAX one on purpose: the JAX unrolled chains
of minima do not suit numpy).  The squared distance separates over the two axes,
``D^2(i, j) = min_j' (j - j')^2 + g(i, j')^2`` with ``g(i, j')`` the 1-D distance along column ``j'`` to
its nearest occupied cell.  A column without any occupied cell never wins the minimum, so only the ``M``
occupied columns are candidates: ``g`` comes from two running max/min accumulations (O(N M)) and the
minimum is one ``(M, N, N)`` broadcast reduced over its first axis.  The transform is run in whichever
orientation has fewer occupied lines (the EDT is symmetric under transposition), which keeps ``M`` small
for walls, persons and capsules.  Measured cost: ``scripts/bench_runtime.py``.
"""

from __future__ import annotations

import math

import numpy as np

F32 = np.float32

#: value returned by :func:`distance_transform` where the mask has no occupied cell (as ``maps.EMPTY_DISTANCE``)
EMPTY_DISTANCE: float = float("inf")

_SQRT2 = F32(math.sqrt(2.0))


def _edt_sq_cols(mask: np.ndarray) -> np.ndarray:
    """Squared EDT (int32, in cells^2) of a non-empty (H, W) bool mask, candidates = occupied columns."""
    h, w = mask.shape
    cand = np.flatnonzero(mask.any(axis=0))  # (M,) occupied columns
    m = mask[:, cand]  # (H, M)
    idx = np.arange(h, dtype=np.int32)[:, None]  # (H, 1)
    big = np.int32(4 * (h + w))  # farther than any cell: the sentinel of the accumulations
    up = np.maximum.accumulate(np.where(m, idx, -big), axis=0)  # nearest occupied row at or above
    dn = np.minimum.accumulate(np.where(m, idx, big)[::-1], axis=0)[::-1]  # ... at or below
    g = np.minimum(idx - up, dn - idx)  # (H, M) exact 1-D distance, finite: each column has a hit
    jj = np.arange(w, dtype=np.int32)
    dcol = (jj[None, :] - cand[:, None].astype(np.int32)) ** 2  # (M, W): (j - j')^2
    # (M, H, W) candidates; reducing the leading axis is a chain of contiguous elementwise minima.
    return np.minimum.reduce((g * g).T[:, :, None] + dcol[:, None, :], axis=0)


def distance_transform(mask: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance transform of a binary map (numpy twin of ``maps.distance_transform``).

    Args:
      mask: (H, W) bool, True = occupied.

    Returns:
      (H, W) float32: distance in cells from each cell centre to the nearest occupied cell centre (0 on
      occupied cells), ``scipy.ndimage.distance_transform_edt(~mask)``; all ``EMPTY_DISTANCE`` (+inf) if the
      mask is empty.
    """
    mask = np.asarray(mask, bool)
    if not mask.any():
        return np.full(mask.shape, F32(EMPTY_DISTANCE))
    n_cols = int(np.count_nonzero(mask.any(axis=0)))
    n_rows = int(np.count_nonzero(mask.any(axis=1)))
    d2 = _edt_sq_cols(mask) if n_cols <= n_rows else _edt_sq_cols(mask.T).T
    return np.sqrt(d2.astype(F32))


def cell_centres(resolution: int, window_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Robot-frame cell centres: ``cx`` (N, 1) float32 forward [m] of each row, ``cy`` (1, N) left [m] of each column."""
    cell = F32(window_m / resolution)
    idx = np.arange(resolution, dtype=F32)
    half = F32(window_m / 2.0)
    c = half - (idx + F32(0.5)) * cell
    return c[:, None], c[None, :]


def points_to_cells(xy: np.ndarray, resolution: int, window_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robot-frame points (M, 2) [m] -> (row (M,) int32, col (M,) int32, inside (M,) bool).

    Row/col are meaningful only where ``inside``; non-finite points are never inside.
    """
    xy = np.asarray(xy, F32)
    cell = F32(window_m / resolution)
    half = F32(window_m / 2.0)
    with np.errstate(invalid="ignore"):
        fr = np.floor((half - xy[:, 0]) / cell)
        fc = np.floor((half - xy[:, 1]) / cell)
    inside = (fr >= 0) & (fr < resolution) & (fc >= 0) & (fc < resolution)  # False for NaN
    row = np.where(inside, fr, 0).astype(np.int32)
    col = np.where(inside, fc, 0).astype(np.int32)
    return row, col, inside


def rasterise_points(xy: np.ndarray, valid: np.ndarray, resolution: int, window_m: float) -> np.ndarray:
    """(N, N) bool: the cells holding at least one valid point of ``xy`` (M, 2) [m]; ``valid`` (M,) bool."""
    row, col, inside = points_to_cells(xy, resolution, window_m)
    keep = np.asarray(valid, bool) & inside
    grid = np.zeros((resolution, resolution), bool)
    grid[row[keep], col[keep]] = True
    return grid


def rasterise_capsules(
    pos: np.ndarray, vel: np.ndarray, valid: np.ndarray, resolution: int, window_m: float, t_pred_s: float,
    radius: float,
) -> np.ndarray:
    """(K, N, N) bool: cells whose centre is within ``radius`` [m] of the segment p -> p + v t_pred.

    pos (K, 2) [m], vel (K, 2) [m/s] robot frame, valid (K,) bool, t_pred_s [s].  All False where invalid.
    """
    cx, cy = cell_centres(resolution, window_m)
    a = np.asarray(pos, F32)
    s = np.asarray(vel, F32) * F32(t_pred_s)  # (K, 2) segment vector
    ss = s[:, 0] * s[:, 0] + s[:, 1] * s[:, 1]  # (K,)
    dx = cx[None] - a[:, 0, None, None]  # (K, N, 1)
    dy = cy[None] - a[:, 1, None, None]  # (K, 1, N)
    sx = s[:, 0, None, None]
    sy = s[:, 1, None, None]
    t = (dx * sx + dy * sy) / np.maximum(ss, F32(1e-12))[:, None, None]
    t = np.where(ss[:, None, None] > 0.0, np.clip(t, F32(0.0), F32(1.0)), F32(0.0))  # zero length: the disc
    ex = dx - t * sx
    ey = dy - t * sy
    inside = ex * ex + ey * ey <= F32(radius) ** 2
    return inside & np.asarray(valid, bool)[:, None, None]


def local_maps(
    hit_xy: np.ndarray,
    hit_valid: np.ndarray,
    target_pos: np.ndarray,
    target_vel: np.ndarray,
    target_valid: bool,
    others_pos: np.ndarray,
    others_vel: np.ndarray,
    others_valid: np.ndarray,
    resolution: int,
    window_m: float = 2.5,
    t_pred_s: float = 1.0,
    person_radius: float = 0.25,
) -> np.ndarray:
    """The three binary local maps (numpy twin of ``maps.local_maps``).

    Args (robot frame, m and m/s): hit_xy (n_beams, 2), hit_valid (n_beams,) bool; target_pos, target_vel (2,),
    target_valid bool; others_pos, others_vel (K, 2), others_valid (K,) bool (K may be 0); resolution N;
    window_m [m]; t_pred_s [s]; person_radius [m].

    Returns:
      (3, N, N) bool: obstacles, target capsule, union of the others' capsules.
    """
    out = np.zeros((3, resolution, resolution), bool)
    out[0] = rasterise_points(hit_xy, hit_valid, resolution, window_m)
    others_pos = np.asarray(others_pos, F32).reshape(-1, 2)
    others_vel = np.asarray(others_vel, F32).reshape(-1, 2)
    others_valid = np.asarray(others_valid, bool).reshape(-1)
    if bool(target_valid):
        out[1] = rasterise_capsules(np.asarray(target_pos, F32)[None], np.asarray(target_vel, F32)[None],
                                    np.ones(1, bool), resolution, window_m, t_pred_s, person_radius)[0]
    # Cull capsules whose bounding box (segment +- radius, padded by a cell for rounding) misses the window:
    # they cannot cover a cell centre, and skipping them is most of the cost in a crowd.
    end = others_pos + others_vel * F32(t_pred_s)
    reach = F32(window_m / 2.0 + person_radius + window_m / resolution)
    near = (np.minimum(others_pos, end) <= reach).all(axis=1) & (np.maximum(others_pos, end) >= -reach).all(axis=1)
    sel = others_valid & near
    if sel.any():
        out[2] = rasterise_capsules(others_pos[sel], others_vel[sel], np.ones(int(sel.sum()), bool), resolution,
                                    window_m, t_pred_s, person_radius).any(axis=0)
    return out


def ego_trace_points(cmd: np.ndarray, t_pred_s: float, front_m: float, segments: int) -> np.ndarray:
    """(segments + 1, 2) float32 robot-frame points of the robot's front point over t_pred_s at ``cmd`` =
    (v, omega), the exact arc (numpy twin of ``maps.ego_trace_points`` and ``robot.unicycle_step``)."""
    v, w = F32(cmd[0]), F32(cmd[1])
    t = np.linspace(0.0, t_pred_s, segments + 1, dtype=F32)
    small = abs(float(w)) < 1e-6  # robot._W_EPS
    th = w * t
    if small:
        x, y = v * t * np.cos(F32(0.5) * w * t), v * t * np.sin(F32(0.5) * w * t)
    else:
        x, y = v / w * np.sin(th), -v / w * (np.cos(th) - F32(1.0))
    th = np.angle(np.exp(1j * th.astype(np.float64))).astype(F32)  # wrapped, as the JAX pose
    return np.stack([x + F32(front_m) * np.cos(th), y + F32(front_m) * np.sin(th)], -1).astype(F32)


def ego_motion_map(cmd: np.ndarray, resolution: int, window_m: float, t_pred_s: float, front_m: float,
                   mark_m: float, segments: int) -> np.ndarray:
    """(N, N) bool: cells within ``mark_m`` of the ego-motion trace (numpy twin of ``maps.ego_motion_map``)."""
    pts = ego_trace_points(np.asarray(cmd, F32), t_pred_s, front_m, segments)
    vel = (pts[1:] - pts[:-1]) / F32(t_pred_s)
    return rasterise_capsules(pts[:-1], vel, np.ones(segments, bool), resolution, window_m, t_pred_s,
                              mark_m).any(axis=0)


def route_segments(start: np.ndarray, start_valid: bool, pts: np.ndarray, valid: np.ndarray, length_m: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, seg_valid) of the route ahead cut at ``length_m`` (numpy twin of ``maps.route_segments``)."""
    pts = np.asarray(pts, F32).reshape(-1, 2)
    valid = np.asarray(valid, bool).reshape(-1)
    first = np.asarray(start, F32) if start_valid else pts[0]
    nodes = np.concatenate([first[None], pts], axis=0)
    a, b = nodes[:-1], nodes[1:]
    seg_valid = valid & (bool(start_valid) | bool(valid[0]))
    d = b - a
    length = np.where(seg_valid, np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]), F32(0.0)).astype(F32)
    before = (np.cumsum(length, dtype=F32) - length).astype(F32)
    keep = seg_valid & (before < F32(length_m))
    frac = np.clip((F32(length_m) - before) / np.maximum(length, F32(1e-6)), F32(0.0), F32(1.0)).astype(F32)
    return a, (a + frac[:, None] * d).astype(F32), keep


def route_field(a: np.ndarray, b: np.ndarray, seg_valid: np.ndarray, resolution: int, window_m: float
                ) -> np.ndarray:
    """(N, N) float32: distance to the nearest valid segment over ``window_m``, capped at sqrt(2) (numpy twin
    of ``maps.route_field``, the ``obs.route_hint`` channel)."""
    if not np.any(seg_valid):
        return np.full((resolution, resolution), _SQRT2, F32)
    a, b = np.asarray(a, F32)[seg_valid], np.asarray(b, F32)[seg_valid]
    cx, cy = cell_centres(resolution, window_m)
    q = np.stack(np.broadcast_arrays(cx, cy), axis=-1)[:, :, None, :]  # (N, N, 1, 2)
    ab = b - a
    rel = q - a
    u = np.clip(np.sum(rel * ab, -1) / np.maximum(np.sum(ab * ab, -1), F32(1e-12)), F32(0.0), F32(1.0))
    e = rel - u[..., None] * ab
    d = np.sqrt(np.sum(e * e, -1)).min(axis=-1) / F32(window_m)
    return np.minimum(d, _SQRT2).astype(F32)


def ldm(maps: np.ndarray) -> np.ndarray:
    """(C, N, N) bool -> (C, N, N) float32 in [0, sqrt(2)]: EDT / N per channel, empty channel = sqrt(2)."""
    maps = np.asarray(maps, bool)
    n = maps.shape[-1]
    out = np.empty(maps.shape, F32)
    for c in range(maps.shape[0]):
        if maps[c].any():
            # XLA rewrites the JAX twin's ``/ N`` as ``* (1/N)`` in float32; the same here keeps it bit-equal.
            out[c] = distance_transform(maps[c]) * F32(1.0 / n)
        else:
            out[c] = _SQRT2
    return out
