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
``distance_transform`` is the exact Euclidean distance transform (equal to
``scipy.ndimage.distance_transform_edt(~mask)``), computed separably in integer arithmetic:

1. column pass: ``g(i, j) = min_i' |i - i'|`` over occupied ``(i', j)`` (the exact 1-D distance);
2. row pass: ``D^2(i, j) = min_j' (j - j')^2 + g(i, j')^2`` -- the exact squared distance, because the
   squared Euclidean norm separates over the two axes.

Both passes are an unrolled chain of minima over the ``N`` candidates (``N^2`` cells x ``N`` terms), which
XLA:CPU fuses into one elementwise loop per pass without materialising ``N^3``; at N = 50 the two loops
run at ~20-25 G terms/s, near the int16 SIMD peak of one core, so the cost is the term count.  The column
pass only holds 1-D distances ``<= cap + N - 1 <= 241`` (for ``N <= 100``), so it runs in **uint8** (twice
the lanes of int16); the row pass holds squared distances up to ``(N-1)^2 + cap^2 <= 29965`` and runs in
int16 (larger maps widen, ``_pass_dtypes``).  The per-term offsets ``|i - i'|`` and ``(j - j')^2`` are
numpy literals folded into the kernels rather than iota arithmetic (row pass: only for ``W <= 64``).

Measured (process CPU time of jit(vmap) over B = 4096 maps at N = 50 unless stated, on the shared 2-core
AMD EPYC at load 4-8, old and new interleaved in one process; ``scripts/bench_edt.py``):

* this module vs the previous all-int16/iota chain (``_edt_separable_full``, kept for the benchmark):
  1.5-1.6x at N = 38 / 50 (N = 50: 41 vs 64 ms per 4096 maps), ~1.1x at N = 25, ~1.05x at N = 75 / 100;
  inside ``ldm`` (3 channels, 12 288 maps, working set past the caches) 1.28x (188 vs 241 ms).
  Contributions at N = 50: uint8 column chain 16.5 ms vs 28 ms int16; row chain 19-21 ms with literal
  offsets vs 42 ms with iota, alone (at W = 100 the row literals lose ~20 %, hence
  ``_ROW_LITERAL_MAX_W``); the final ``sqrt`` in its own kernel (``_finish_split``) instead of fused
  into the row loop, where it forced float32 vector width on the whole int16 chain: 55 -> 41 ms.
* O(N^2) column passes, all slower than the fused uint8 chain (16.5 ms): ``lax.scan`` two-sweep 31 ms,
  log-step doubling ``min(g, shift(g, +-2^k) + 2^k)`` 70 ms (uint8) / 111 ms, ``lax.cummax``/``cummin``
  of the last/next occupied index 132 ms -- each step is a separate kernel over the whole batch, and pads
  / slices / scans are slow on XLA:CPU.
* (these two measured before the allocation fix below) batch-innermost layout ((H, W, B)): 0.05-0.2x;
  per-map transposes to run both passes in "row form":
  0.6-0.8x at N = 50/100; chunking the batch with ``lax.map`` so a chunk stays in cache: no gain.
* banded passes (|i - i'|, |j - j'| <= 8, exactness certificate ``D^2 < 9^2``) without any fallback:
  ~1.9x (before the allocation fix), but the certificate fails on the workload that matters: on the LDM bench scenes 73 % of the
  target-capsule cells and 22 % of the other-persons cells are farther than 8 cells, no target-channel
  map and < 1 % of others-channel maps are fully certified even at W = 12 (0 % / 47 % with the
  "cross" certificate ``min(row band, column band) <= 2 (W+1)^2``).  A fallback therefore runs the full
  pass for most maps (under ``vmap`` a per-map ``cond`` is a ``select`` computing both branches), and
  compacting the nonempty columns of a capsule map only shortens its row pass to ~26-30 of 50 terms
  (p99 of the bench scenes), so neither was kept.

O(N^2) exact algorithms (Felzenszwalb's lower envelope, Meijster) need a data-dependent stack that does
not vectorise under XLA.

Allocation note: glibc serves blocks above its mmap threshold (<= 32 MiB by default) with fresh pages, so
a call whose output or temporaries exceed it page-faults them every time: at B = 4096, N = 50 writing the
40 MB float32 result cost ~20 ms of the ~75 ms; with ``MALLOC_MMAP_THRESHOLD_=4294967296`` (or another
allocator) it costs ~3 ms.  That is a process setting, not something this module can choose.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

#: value returned by :func:`distance_transform` where the mask has no occupied cell at all
EMPTY_DISTANCE: float = float("inf")


def _int_dtype_and_cap(h: int, w: int) -> tuple[jnp.dtype, int]:
    """Integer dtype and the "no feature" sentinel ``cap`` for the all-int16 reference transform.

    ``cap`` must exceed every real distance (``cap^2 > (h-1)^2 + (w-1)^2``) and the row-pass sum
    ``(w-1)^2 + cap^2`` must not overflow the dtype.  For ``max(h, w) <= 100``:
    ``cap = ceil(sqrt((h-1)^2 + (w-1)^2)) + 1 <= 142`` and ``99^2 + 142^2 = 29965 < 32767`` fits int16.
    """
    cap = int(math.ceil(math.sqrt((h - 1) ** 2 + (w - 1) ** 2))) + 1
    if (w - 1) ** 2 + cap * cap <= 32767 and cap + h <= 32767:
        return jnp.int16, cap
    return jnp.int32, cap


def _pass_dtypes(h: int, w: int) -> tuple[jnp.dtype, jnp.dtype, int]:
    """(column-pass dtype, row-pass dtype, cap) for an ``h x w`` transform.

    The column pass holds ``base + |i - i'| <= cap + h - 1``: uint8 while that is ``<= 255`` (every
    ``N <= 100`` square map: ``142 + 99 = 241``), else the row-pass dtype.  The row pass holds
    ``(j - j')^2 + g^2 <= (w-1)^2 + cap^2``: int16 while ``<= 32767``, else int32 (``_int_dtype_and_cap``).
    """
    row_dt, cap = _int_dtype_and_cap(h, w)
    col_dt = jnp.uint8 if cap + h - 1 <= 255 else row_dt
    return col_dt, row_dt, cap


def _column_pass(mask: jax.Array, dt: jnp.dtype, cap: int, literal_offsets: bool = True) -> jax.Array:
    """(H, W) bool -> (H, W) ``dt``: ``min(cap, min_i' |i - i'|)`` over occupied ``(i', j)``.

    An unrolled chain of minima (one term per candidate row ``i'``), which XLA fuses into one elementwise
    loop; a ``jnp.min`` over a broadcast (H, H, W) array measured ~8x slower.  ``literal_offsets``: the
    offsets ``|i - i'|`` are numpy literals folded into the kernel (measured faster at every N) instead
    of being recomputed from an iota per term (the previous form, kept for ``_edt_separable_full``).
    """
    h = mask.shape[0]
    base = jnp.where(mask, 0, cap).astype(dt)  # (H, W)
    ii = jnp.arange(h)
    g = base
    for ip in range(h):
        if literal_offsets:
            dist_rows = jnp.asarray(np.abs(np.arange(h) - ip)[:, None].astype(dt))  # (H, 1): |i - i'|
        else:
            dist_rows = jnp.abs(ii - ip).astype(dt)[:, None]
        g = jnp.minimum(g, base[ip][None, :] + dist_rows)
    return jnp.minimum(g, jnp.asarray(cap, dt))


def _row_pass(g: jax.Array, dt: jnp.dtype, literal_offsets: bool) -> jax.Array:
    """(H, W) 1-D column distances -> (H, W) ``dt``: ``min_j' (j - j')^2 + g(i, j')^2`` (exact D^2).

    ``literal_offsets``: the ``(j - j')^2`` rows are numpy literals (faster for ``W <= 64``, slower at
    ``W = 100``, ``scripts/bench_edt.py``) instead of iota arithmetic per term.
    """
    w = g.shape[1]
    g2 = g.astype(dt) * g.astype(dt)  # (H, W), <= cap^2
    jj = jnp.arange(w)
    d2 = g2
    for jp in range(w):
        if literal_offsets:
            sq_cols = jnp.asarray(((np.arange(w) - jp) ** 2)[None, :].astype(dt))  # (1, W): (j - j')^2
        else:
            sq_cols = ((jj - jp) ** 2).astype(dt)[None, :]
        d2 = jnp.minimum(d2, g2[:, jp : jp + 1] + sq_cols)
    return d2


#: widest map for which the row pass uses literal offsets (measured: faster at W = 25 / 50, slower at 100)
_ROW_LITERAL_MAX_W: int = 64
#: (exclusive, inclusive) range of W where the final sqrt runs in its own kernel (``_finish_split``):
#: measured 1.3x on the whole transform at W = 50, neutral at 75 / 100, a loss at 25 (there the extra
#: kernel's pass over the batch costs more than the narrow row loop saves)
_SPLIT_FINISH_W: tuple[int, int] = (32, 64)


def _finish(mask: jax.Array, d2: jax.Array) -> jax.Array:
    """Exact squared distances -> float32 distances, ``EMPTY_DISTANCE`` everywhere for an empty mask."""
    dist = jnp.sqrt(d2.astype(jnp.float32))
    return jnp.where(jnp.any(mask), dist, jnp.float32(EMPTY_DISTANCE))


def _finish_split(d2: jax.Array, cap: int) -> jax.Array:
    """:func:`_finish` computed from ``d2`` alone, in its own kernel.

    Empty test: with no occupied cell every ``d2`` is ``cap^2``, and with one every ``d2`` is
    ``<= (H-1)^2 + (W-1)^2 < cap^2``, so ``min(d2) >= cap^2`` iff the mask is empty.  The reduction gives
    ``d2`` a second consumer, so XLA keeps the int16 row-pass loop and the float32 ``sqrt`` in separate
    kernels; fused, the whole row chain ran at float32 vector width (N = 50: 55 -> 42 ms per 4096 maps).
    """
    empty = jnp.min(d2) >= cap * cap
    return jnp.where(empty, jnp.float32(EMPTY_DISTANCE), jnp.sqrt(d2.astype(jnp.float32)))


def _edt_separable_full(mask: jax.Array) -> jax.Array:
    """The previous implementation (both passes int16), kept as the benchmark baseline; same contract."""
    h, w = mask.shape
    dt, cap = _int_dtype_and_cap(h, w)
    return _finish(mask, _row_pass(_column_pass(mask, dt, cap, literal_offsets=False), dt, literal_offsets=False))


def distance_transform(mask: jax.Array) -> jax.Array:
    """Exact Euclidean distance transform of a binary map.

    Args:
      mask: (H, W) bool, True = occupied cell.

    Returns:
      (H, W) float32: the Euclidean distance, in cells, from each cell centre to the centre of the nearest
      occupied cell (0 on occupied cells); equals ``scipy.ndimage.distance_transform_edt(~mask)``.  Where
      the mask has no occupied cell every entry is ``EMPTY_DISTANCE`` (+inf); :func:`ldm` replaces such a
      channel by sqrt(2).
    """
    h, w = mask.shape
    col_dt, row_dt, cap = _pass_dtypes(h, w)
    d2 = _row_pass(_column_pass(mask, col_dt, cap), row_dt, literal_offsets=w <= _ROW_LITERAL_MAX_W)
    if _SPLIT_FINISH_W[0] < w <= _SPLIT_FINISH_W[1]:
        return _finish_split(d2, cap)
    return _finish(mask, d2)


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


def rasterise_points(xy: jax.Array, valid: jax.Array, resolution: int, window_m: float) -> jax.Array:
    """Binary map of the cells containing at least one valid point.

    Args:
      xy: (M, 2) float, robot frame, m.  valid: (M,) bool.

    Returns:
      (N, N) bool.
    """
    row, col, inside = points_to_cells(xy, resolution, window_m)
    n2 = resolution * resolution
    # Points that are invalid or outside get an out-of-range index, which mode="drop" discards.
    flat = jnp.where(valid & inside, row * resolution + col, n2)
    grid = jnp.zeros((n2,), dtype=bool).at[flat].set(True, mode="drop")
    return grid.reshape(resolution, resolution)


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
) -> jax.Array:
    """The three binary local maps (LM) of one env.

    Args (robot frame: x forward, y left; metres, m/s):
      hit_xy: (n_beams, 2) LIDAR hit points.  hit_valid: (n_beams,) bool (False = no return).
      target_pos, target_vel: (2,) the detected target.  target_valid: () bool.
      others_pos, others_vel: (K, 2) the detected other persons.  others_valid: (K,) bool.
      resolution: static N.  window_m: m, window side.  t_pred_s: s, horizon of the swept capsule.
      person_radius: m, disc radius of a person.

    Returns:
      (3, N, N) bool: obstacles, target capsule, union of the others' capsules (module docstring).
    """
    obstacles = rasterise_points(hit_xy, hit_valid, resolution, window_m)
    target = rasterise_capsules(target_pos[None], target_vel[None], jnp.reshape(target_valid, (1,)), resolution,
                                window_m, t_pred_s, person_radius)[0]
    others = capsule_union(others_pos, others_vel, others_valid, resolution, window_m, t_pred_s, person_radius)
    return jnp.stack([obstacles, target, others])


def capsule_union(
    pos: jax.Array, vel: jax.Array, valid: jax.Array, resolution: int, window_m: float, t_pred_s: float, radius: float
) -> jax.Array:
    """``jnp.any(rasterise_capsules(...), axis=0)``: the union of K capsules, (N, N) bool.

    Same test per cell and capsule, but as one running minimum of squared distances over the K capsules
    (a Python loop over the static K): XLA fuses it into a single pass over the cells instead of
    materialising K maps and reducing them, which measured ~2x cheaper for K = 11 at N = 50."""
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


def ldm(maps: jax.Array) -> jax.Array:
    """Local distance maps (LDM) from the binary maps.

    Args:
      maps: (C, N, N) bool.

    Returns:
      (C, N, N) float32 in [0, sqrt(2)]: per channel the exact EDT in cells divided by N; a channel with no
      occupied cell is filled with sqrt(2) (the largest normalised distance across the window).
    """
    n = maps.shape[-1]
    dist = jax.vmap(distance_transform)(maps) / jnp.float32(n)
    empty = ~jnp.any(maps, axis=(1, 2))
    return jnp.where(empty[:, None, None], jnp.float32(math.sqrt(2.0)), dist)
