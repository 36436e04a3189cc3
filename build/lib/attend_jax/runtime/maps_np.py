"""Numpy twin of :mod:`attend_jax.obs.maps`: robot-centred local maps, exact EDT and LDM, without JAX.

Same geometry and the same float32 operation order as the JAX module, so the two agree cell for cell
(``tests/runtime/test_runtime_parity.py`` checks it on random scenes for every resolution):

* window of side ``window_m`` (2.5 m) centred on the robot, aligned with its heading; row 0 = robot front,
  column 0 = robot left; a robot-frame point ``(x, y)`` lands in
  ``row = floor((window_m/2 - x) / cell)``, ``col = floor((window_m/2 - y) / cell)``, ``cell = window_m / N``;
* channel 0: cells holding at least one valid LIDAR hit; channel 1: cells whose centre lies within
  ``person_radius`` of the segment ``p -> p + v t_pred`` of the target; channel 2: the union of the same for
  the other persons;
* LDM: per channel the exact Euclidean distance (in cells) from each cell centre to the nearest occupied cell,
  divided by N; an empty channel is sqrt(2).

Written for numpy's cost model, which on one observation is per call (~1 us), not per cell: the capsules of
an observation (target, others, ego trace) are tested in one vectorised pass over boxes around them, and the
EDT of all channels is one pass.

EDT algorithm (exact, integer arithmetic, different from the JAX one on purpose: the JAX unrolled chains
of minima do not suit numpy).  The squared distance separates over the two axes,
``D^2(i, j) = min_j' (j - j')^2 + g(i, j')^2`` with ``g(i, j')`` the 1-D distance along column ``j'`` to
its nearest occupied cell.  A column without any occupied cell never wins the minimum, so only the ``M``
occupied columns are candidates: ``g`` comes from two running max/min accumulations (O(N M)) and the
minimum is an ``(M, N, N)`` broadcast reduced over its first axis, per channel.  A square channel is
transformed in whichever orientation has fewer occupied lines (the EDT is symmetric under transposition),
which keeps ``M`` small for walls, persons and capsules.  Integers are int16 up to N = 128 (every squared
distance fits); the LDM value of each squared distance comes from a table.  Measured cost:
``scripts/bench_runtime.py``.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

F32 = np.float32

#: value returned by :func:`distance_transform` where the mask has no occupied cell (as ``maps.EMPTY_DISTANCE``)
EMPTY_DISTANCE: float = float("inf")

_SQRT2 = F32(math.sqrt(2.0))


@lru_cache(maxsize=16)
def _edt_tables(h: int, w: int) -> tuple[type, np.ndarray, np.ndarray]:
    """For (H, W) masks: the integer dtype (int16 when every squared distance fits, N <= 128: twice the SIMD
    lanes of int32), row indices (H, 1) and the table ``sq[j', j] = (j - j')^2`` (W, W), read-only."""
    dt = np.int16 if (h - 1) ** 2 + (w - 1) ** 2 <= np.iinfo(np.int16).max else np.int32
    rows = np.arange(h, dtype=dt)[:, None]
    j = np.arange(w)
    sq = ((j[None, :] - j[:, None]) ** 2).astype(dt)
    for a in (rows, sq):
        a.setflags(write=False)
    return dt, rows, sq


def _edt_sq(masks: np.ndarray, cand: np.ndarray, counts: list[int]) -> np.ndarray:
    """Squared EDT (integer, cells^2) of a stack (C, H, W) of non-empty bool masks; ``cand`` (C, W) bool marks
    each mask's occupied columns (the only candidates, module docstring), ``counts`` their number per mask."""
    _, h, w = masks.shape
    dt, rows, sq = _edt_tables(h, w)
    ci, cj = np.nonzero(cand)  # (M,) mask and column of each candidate, mask-major
    m = masks.transpose(1, 0, 2)[:, ci, cj]  # (H, M) the candidate columns
    big = dt(2 * (h + w))  # farther than any cell: the sentinel of the accumulations
    up = np.maximum.accumulate(np.where(m, rows, -big), axis=0)  # nearest occupied row at or above
    dn = np.minimum.accumulate(np.where(m, rows, big)[::-1], axis=0)[::-1]  # ... at or below
    g = np.minimum(rows - up, dn - rows)  # (H, M) exact 1-D distance, finite: each column has a hit
    g *= g
    d2 = g.T[:, :, None] + sq[cj][:, None, :]  # (M, H, W): (j - j')^2 + g(i, j')^2 for every candidate j'
    if len(counts) == 1:
        return np.minimum.reduce(d2, axis=0)[None]
    # per mask the minimum over its candidates, a chain of contiguous (H, W) minima (``minimum.reduceat``
    # computes the same in one call, but through a strided loop that measured ~10x slower here)
    out = np.empty((len(counts), h, w), dt)
    a = 0
    for k, c in enumerate(counts):
        np.minimum.reduce(d2[a:a + c], axis=0, out=out[k])
        a += c
    return out


def _edt_stack(masks: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """Squared EDT of the non-empty masks of a stack (C, H, W): ``(d2 (C', H, W), their indices)``.
    A square mask is transformed in whichever orientation has fewer occupied lines (module docstring)."""
    c, h, w = masks.shape
    occ = masks.any(axis=1)  # (C, W) occupied columns
    n_col = occ.sum(axis=1).tolist()
    sel = [k for k in range(c) if n_col[k]]
    flip: list[int] = []  # positions in sel run on the transpose: fewer occupied rows than columns
    if h == w and sel:
        occ_r = masks.any(axis=2)  # (C, H) occupied rows
        n_row = occ_r.sum(axis=1).tolist()
        flip = [i for i, k in enumerate(sel) if n_row[k] < n_col[k]]
    if not sel:
        return np.zeros((0, h, w), np.int32), sel
    m, cand = (masks, occ) if len(sel) == c else (masks[sel], occ[sel])
    counts = [n_col[k] for k in sel]
    if flip:
        m, cand = m.copy(), cand.copy()
        m[flip] = m[flip].transpose(0, 2, 1)
        cand[flip] = occ_r[[sel[i] for i in flip]]
        for i in flip:
            counts[i] = n_row[sel[i]]
    d2 = _edt_sq(m, cand, counts)
    if flip:
        d2[flip] = d2[flip].transpose(0, 2, 1)
    return d2, sel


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
    if mask.shape[0] != mask.shape[1] and np.count_nonzero(mask.any(axis=0)) > np.count_nonzero(mask.any(axis=1)):
        return distance_transform(mask.T).T  # _edt_stack turns only square masks
    d2, sel = _edt_stack(mask[None])
    if not sel:
        return np.full(mask.shape, F32(EMPTY_DISTANCE))
    return np.sqrt(d2[0].astype(F32))


@lru_cache(maxsize=16)
def _ldm_table(d2_max: int, n: int) -> np.ndarray:
    """LDM value of each squared distance 0 .. d2_max (cells^2): ``sqrt(float32(d2)) * float32(1 / n)``, the
    same float32 operations as computing it per cell.  XLA rewrites the JAX twin's ``/ N`` as ``* (1/N)`` in
    float32; the same here keeps it bit-equal."""
    tab = np.sqrt(np.arange(d2_max + 1).astype(F32)) * F32(1.0 / n)
    tab.setflags(write=False)
    return tab


@lru_cache(maxsize=16)
def _centres(resolution: int, window_m: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`cell_centres`, cached read-only (the capsule test reads slices of them)."""
    cx, cy = cell_centres(resolution, window_m)
    for a in (cx, cy):
        a.setflags(write=False)
    return cx, cy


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
    grid = np.zeros((resolution, resolution), bool)
    _points_into(grid, xy, valid, window_m)
    return grid


def _points_into(grid: np.ndarray, xy: np.ndarray, valid: np.ndarray, window_m: float) -> None:
    """Set the cells of ``grid`` (N, N) bool holding a valid point: ``points_to_cells`` on both axes at once."""
    n = grid.shape[0]
    # no errstate needed: window_m / 2 - (+-inf or NaN) is +-inf or NaN without a warning, and neither passes
    f = np.floor((F32(window_m / 2.0) - np.asarray(xy, F32)) / F32(window_m / n))  # (M, 2) row, column
    ok = (f >= 0) & (f < n)
    keep = ok[:, 0] & ok[:, 1]
    keep &= np.asarray(valid, bool)
    flat = f[:, 0] * F32(n)  # integral floats < N^2: exact
    np.add(flat, f[:, 1], out=flat, where=keep)  # only where kept: -inf + inf elsewhere would warn
    grid.reshape(-1)[flat[keep].astype(np.intp)] = True


@lru_cache(maxsize=16)
def _box_tables(resolution: int, window_m: float) -> tuple[np.ndarray, np.ndarray]:
    """``runs[i, d]`` (N, N) float32: the centre of cell i + d (clamped to the last cell; a box never reads past
    it), and ``offsets[d, e] = d N + e`` (N, N) intp, the flat offset of a box cell from the box's corner."""
    c = _centres(resolution, window_m)[1][0]
    idx = np.arange(resolution)
    runs = c[np.minimum(idx[:, None] + idx[None, :], resolution - 1)]
    offsets = idx[:, None] * resolution + idx[None, :]
    for t in (runs, offsets):
        t.setflags(write=False)
    return runs, offsets


Capsules = tuple[np.ndarray, np.ndarray, float, float, int]  # pos (K, 2) m, vel (K, 2) m/s, t_pred s, radius m, channel


def _capsules_into(out: np.ndarray, groups: list[Capsules], window_m: float) -> None:
    """OR capsules into the channels of ``out`` (C, N, N) bool: per group ``(pos, vel, t_pred_s, radius,
    channel)`` the cells whose centre lies within ``radius`` of ``p -> p + v t_pred`` (``rasterise_capsules``'s
    test, the same float32 operations per cell).

    All capsules of all groups go through ONE vectorised evaluation, each over a box of cells around it
    (its bounding box grown by its radius plus a cell, a margin far above float32 rounding: the cells outside
    fail the test), every box of the largest box's size (shifted inside the window; the extra cells get the
    exact test too), and the cells inside are set through their flat index.  numpy's cost here is per call,
    not per cell, so a fixed ~30 calls for any number of capsules beats ~17 per capsule (or the full window
    per capsule); capsules whose box misses the window (most of a crowd) are dropped first."""
    n = out.shape[-1]
    half, inv_cell = window_m / 2.0, n / window_m
    a_parts, s_parts, r2, grow, chan = [], [], [], [], []
    for pos, vel, t_pred_s, radius, ch in groups:
        a = np.asarray(pos, F32).reshape(-1, 2)
        a_parts.append(a)
        s_parts.append(np.asarray(vel, F32).reshape(-1, 2) * F32(t_pred_s))  # (K, 2) segment vectors
        k = a.shape[0]
        r2 += [F32(radius) ** 2] * k
        grow += [(radius + window_m / n) * inv_cell] * k  # in cells
        chan += [ch * n * n] * k
    a = np.concatenate(a_parts) if len(a_parts) > 1 else a_parts[0]
    s = np.concatenate(s_parts) if len(s_parts) > 1 else s_parts[0]
    keep, i0s, j0s = [], [], []
    h = w = 0
    underflow = False  # a segment too short for float32 s.s > 0 (then t = 0 needs the explicit select)
    for k, ((ax, ay), (sx, sy)) in enumerate(zip(a.tolist(), s.tolist(), strict=True)):
        underflow |= 0.0 < abs(sx) + abs(sy) < 1e-18
        # row i's centre half - (i + 1/2) cell is within g cells of the segment's x extent for i in
        # [lo - g - 1/2, hi + g - 1/2], lo / hi the smaller / larger of (half - x) / cell at its two ends:
        # rows floor(lo - g - 1/2) (one wider) .. floor(hi + g + 1/2) (exclusive), clamped to [0, n]; columns alike
        g = grow[k]
        u, v = (half - ax) * inv_cell, (half - ax - sx) * inv_cell
        i0, i1 = (u, v) if u < v else (v, u)
        u, v = (half - ay) * inv_cell, (half - ay - sy) * inv_cell
        j0, j1 = (u, v) if u < v else (v, u)
        i0, i1, j0, j1 = i0 - g - 0.5, i1 + g + 0.5, j0 - g - 0.5, j1 + g + 0.5
        if not (i0 < n and j0 < n and i1 > 0 and j1 > 0):  # misses the window (or NaN): most of a crowd
            continue
        i0, j0 = (0 if i0 <= 0 else math.floor(i0)), (0 if j0 <= 0 else math.floor(j0))
        i1, j1 = (n if i1 >= n else math.floor(i1)), (n if j1 >= n else math.floor(j1))
        keep.append(k)
        i0s.append(i0)
        j0s.append(j0)
        h, w = max(h, i1 - i0), max(w, j1 - j0)
    if not keep:
        return
    if len(keep) < a.shape[0]:
        a, s = a[keep], s[keep]
    i0s = [min(i, n - h) for i in i0s]  # every box h x w, inside the window
    j0s = [min(j, n - w) for j in j0s]
    runs, offsets = _box_tables(n, window_m)
    dx = (runs[i0s, :h] - a[:, 0, None])[:, :, None]  # (K, h, 1): the box's row centres - x
    dy = (runs[j0s, :w] - a[:, 1, None])[:, None, :]  # (K, 1, w)
    sx = s[:, 0, None, None]
    sy = s[:, 1, None, None]
    ss = (s * s).sum(axis=1)  # (K,) s_x^2 + s_y^2, the same two-term float32 sum
    t = (dx * sx + dy * sy) / np.maximum(ss, F32(1e-12))[:, None, None]
    np.minimum(np.maximum(t, F32(0.0), out=t), F32(1.0), out=t)  # clip to the segment
    # a zero-length segment is the disc, t = 0: for s = 0 exactly the lines above already gave t = +-0, and
    # dx - (+-0) s = dx bit for bit; only a float32 underflow of s.s needs the select
    if underflow:
        t = np.where(ss[:, None, None] > 0.0, t, F32(0.0))
    ex = dx - t * sx
    ey = dy - t * sy
    inside = ex * ex + ey * ey <= np.array([r2[k] for k in keep], F32)[:, None, None]  # (K, h, w)
    flat = np.array([chan[k] + i * n + j for k, i, j in zip(keep, i0s, j0s, strict=True)])[:, None, None]
    out.reshape(-1)[(flat + offsets[:h, :w])[inside]] = True


def rasterise_capsules(
    pos: np.ndarray, vel: np.ndarray, valid: np.ndarray, resolution: int, window_m: float, t_pred_s: float,
    radius: float,
) -> np.ndarray:
    """(K, N, N) bool: cells whose centre is within ``radius`` [m] of the segment p -> p + v t_pred.

    pos (K, 2) [m], vel (K, 2) [m/s] robot frame, valid (K,) bool, t_pred_s [s].  All False where invalid.
    """
    pos, vel = np.asarray(pos, F32).reshape(-1, 2), np.asarray(vel, F32).reshape(-1, 2)
    out = np.zeros((pos.shape[0], resolution, resolution), bool)
    idx = np.flatnonzero(np.asarray(valid, bool).reshape(-1)).tolist()
    if idx:
        _capsules_into(out, [(pos[k], vel[k], t_pred_s, radius, k) for k in idx], window_m)
    return out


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
    ego: tuple[np.ndarray, float, float, int] | None = None,
) -> np.ndarray:
    """The three binary local maps (numpy twin of ``maps.local_maps``).

    Args (robot frame, m and m/s): hit_xy (n_beams, 2), hit_valid (n_beams,) bool; target_pos, target_vel (2,),
    target_valid bool; others_pos, others_vel (K, 2), others_valid (K,) bool (K may be 0); resolution N;
    window_m [m]; t_pred_s [s]; person_radius [m]; ego: ``(cmd (2,) m/s rad/s, front_m, mark_m, segments)``
    adds the ego-motion channel (:func:`ego_motion_map`) as a 4th.

    Returns:
      (3, N, N) bool (4 with ``ego``): obstacles, target capsule, union of the others' capsules (, ego motion).
    """
    out = np.zeros((3 if ego is None else 4, resolution, resolution), bool)
    _points_into(out[0], hit_xy, hit_valid, window_m)
    groups: list[Capsules] = []
    if bool(target_valid):
        groups.append((target_pos, target_vel, t_pred_s, person_radius, 1))
    valid = np.asarray(others_valid, bool).reshape(-1)
    if valid.all():
        groups.append((others_pos, others_vel, t_pred_s, person_radius, 2))
    elif valid.any():
        groups.append((np.asarray(others_pos, F32).reshape(-1, 2)[valid],
                       np.asarray(others_vel, F32).reshape(-1, 2)[valid], t_pred_s, person_radius, 2))
    if ego is not None:
        groups.append(_ego_capsules(ego[0], t_pred_s, ego[1], ego[2], ego[3], 3))
    if groups:
        _capsules_into(out, groups, window_m)
    return out


@lru_cache(maxsize=16)
def _trace_times(t_pred_s: float, segments: int) -> np.ndarray:
    """(segments + 1,) float32 s: ``linspace(0, t_pred_s, segments + 1)``, cached read-only."""
    t = np.linspace(0.0, t_pred_s, segments + 1, dtype=F32)
    t.setflags(write=False)
    return t


def ego_trace_points(cmd: np.ndarray, t_pred_s: float, front_m: float, segments: int) -> np.ndarray:
    """(segments + 1, 2) float32 robot-frame points of the robot's front point over t_pred_s at ``cmd`` =
    (v, omega), the exact arc (numpy twin of ``maps.ego_trace_points`` and ``robot.unicycle_step``)."""
    v, w = F32(cmd[0]), F32(cmd[1])
    t = _trace_times(t_pred_s, segments)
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
    out = np.zeros((1, resolution, resolution), bool)
    _capsules_into(out, [_ego_capsules(cmd, t_pred_s, front_m, mark_m, segments, 0)], window_m)
    return out[0]


def _ego_capsules(cmd: np.ndarray, t_pred_s: float, front_m: float, mark_m: float, segments: int, channel: int
                  ) -> Capsules:
    """The ego-motion trace as capsules: one per chord of the arc, radius ``mark_m``."""
    pts = ego_trace_points(np.asarray(cmd, F32), t_pred_s, front_m, segments)
    return pts[:-1], (pts[1:] - pts[:-1]) / F32(t_pred_s), t_pred_s, mark_m, channel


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
    c, h, w = maps.shape
    d2, sel = _edt_stack(maps)
    tab = _ldm_table((h - 1) ** 2 + (w - 1) ** 2, w)
    if len(sel) == c:
        return np.take(tab, d2)
    out = np.full(maps.shape, _SQRT2, F32)
    if sel:
        out[sel] = np.take(tab, d2)
    return out
