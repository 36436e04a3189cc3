"""Analytic 2-D LIDAR: exact ray casting against wall segments and discs, as a few fused XLA loops.

Conventions
-----------
* ``pose`` (3,) x [m], y [m], yaw [rad]; beam k points at ``yaw + 2*pi*k/n_beams`` (``n_beams`` static).
* ``walls`` (S, 4) segments x1, y1, x2, y2 [m]; ``discs`` (C, 3) x, y, r [m]; optional bool masks (S,), (C,)
  mark real slots (False = padding, ignored).  The env passes static discs and person discs concatenated.
* Output ``ranges`` (n_beams,) float32 in [min_range, max_range]; ``hit`` (n_beams,) int32: ``0..S-1`` a wall,
  ``S + j`` disc j, ``-1`` nothing within ``max_range`` (then the range is ``max_range``).
* Segment hits include the endpoints; a ray parallel to a segment (sensor on its line) does not hit it.
* Grazing: a ray passing within :data:`GRAZE_TOL_M` (10 um) of a disc's rim hits it at the tangent point.
* Sensor inside a disc (distance to its centre < r): every beam reports ``min_range`` and that disc (the
  lowest such index).  The robot is in collision then anyway; a defined answer keeps the scan NaN-free.
* Ties: among primitives at the same range (to the key resolution below) the lowest slot wins, and a wall
  wins over a disc, as in :func:`reference.raycast_np`.
* Accuracy: float32 throughout.  The winner of each beam is found with its slot packed into the low
  ``ceil(log2 K)`` mantissa bits (K <= :data:`MAX_GROUP_SLOTS` slots per group) and the range is read back as
  the middle of that truncation bucket: relative error <= 2**-(24 - ceil(log2 K)), i.e. <= 2**-19
  (3.8e-5 m at 20 m) for up to 32 slots.  A beam passing within ~1e-6 rad of a segment endpoint or a disc
  tangent may round to either side; a sensor within ~1e-6 m of a disc's rim may miss that disc.

How it is fast
--------------
:func:`raycast` (``_raycast_fused``) tests every beam against every slot, but as a handful of fused loops:

1. **Robot frame, per-primitive constants.**  Primitives are moved into the sensor frame once per scan, so
   beam directions are compile-time cos/sin tables and the per-(beam, primitive) work is multiply-adds, one
   ``sqrt`` per disc pair and no division or transcendental.  A wall is oriented counter-clockwise as seen
   from the sensor; with ``t1 = cross(a, d)``, ``t2 = cross(d, b)`` it covers beam ``d`` iff both are >= 0, and
   its inverse range there is ``(t1 + t2) / cross(a, b)``.  Masked slots get constants that never hit.
2. **Packed keys, one reduction per kind.**  For each (beam, slot) a single int key is built: a wall's
   inverse range (positive float bits order as ints; max wins) or a disc's range as uint32 (misses and discs
   behind the sensor are -1.0, which as uint32 sorts above every hit; min wins), with the slot in the low
   bits.  Range and index then come out of one single-operand reduction, which XLA:CPU fuses with all the
   elementwise work into one loop that never materialises the (beam, slot) array.
3. **Reversed beams share everything.**  For even ``n_beams``, beam ``k + n/2`` is beam ``k`` reversed: the
   wall crossings and inverse range flip sign, a disc's ``m`` flips sign and ``q^2`` (hence the ``sqrt``)
   is the same.  One variadic reduction over half the beams yields both keys, halving the arithmetic.

Measured (``python experiments/bench_raycast.py --json``, 2 shared CPU cores, load ~7; the env scene is
``configs/walk.yaml``'s world at ``reset_physics`` states: 16 wall slots with 10 real, 12 + 12 disc slots with
~15 real, 720 beams; old = the sector scan below, timed in the same run, interleaved):

=====================  ============  ============  ========
scene, batch           new scans/s   old scans/s   new/old
=====================  ============  ============  ========
env, B = 1024          159k          35k           4.5x
env, B = 4096          46k / 90k     12k / 24k     3.8x / 3.8x (two runs, load 7 / 6)
hall (40 w, 32 d) 4096 22k / 42k     6.7k / 13k    3.3x / 3.1x
=====================  ============  ============  ========

Standalone interleaved timings of the same two functions on the env scene at B = 4096 (``/tmp`` scripts,
6 rounds) gave 4.5x - 6.6x; absolute numbers swing 2x with the machine's load, ratios less.

Alternatives measured on the env scene at B = 4096 (scans/s, same machine, ratios within one run):

* **Sector culling** (``_raycast_sectors``, the previous implementation, kept for the benchmark): beams in
  16-beam sectors, each sector's 8 nearest walls and 6 nearest discs picked by packed-key max-reductions,
  gathered and intersected, exact via a brute-force fallback under ``custom_vmap``.  10k - 17k: the picks,
  ``take``/``take_along_axis`` gathers under vmap and many small fusions over (B, sectors, slots) cost more
  than they save at S = 16, C = 24.
* **Dense with a (beam, slot) array and argmin/argmax** (``raycast_dense``): ~2-3k; variadic argmin
  reductions and materialised (B, 720, P) arrays.
* **Dense as an unrolled chain of elementwise running minima**: 8k - 12k.  XLA:CPU fuses each slot's work into
  both consumers (range and index), refuses to duplicate the ``sqrt`` and so materialises one (B, 720) array
  per disc.  ``lax.optimization_barrier`` does not help (XLA:CPU removes it before fusion).
* **Packed-key single reductions without the reversed-beam pairing**: 40k - 90k vs 10k - 17k old (~4.5x);
  the pairing added ~1.45x in the same runs.  Pairing with two separate reductions instead of one variadic
  one: 24k (the shared ``sqrt`` gets materialised).  Rotating the primitives through a reduction (to keep
  ``sin``/``cos`` of the yaw out of the per-pair loop): 2x slower; LLVM hoists them anyway.  Splitting the
  batch into chunks of 64-1024 envs with ``lax.map``: 10-20 % slower.
* **Painting discs onto beams** (a fixed window of beams per disc, scatter-min into the scan): the
  ``.at[].min`` scatter of 24 discs x 32 beams alone costs 19.5 ms per 4096 scans (16 beams: 11 ms), a third
  of the whole fused scan, and a 32-beam window covers a person (r = 0.25 m) only beyond 1.8 m, so the
  close people an attendant robot sees would need the fallback most of the time; not pursued.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

#: m, a ray passing at most this far outside a disc still hits it (tangent rays count as hits)
GRAZE_TOL_M = 1.0e-5

_TINY = 1.0e-12
#: most primitives reduced in one packed-key group (static): the slot takes ceil(log2 K) mantissa bits
MAX_GROUP_SLOTS = 32


def _to_local(pose: jax.Array, x: jax.Array, y: jax.Array) -> tuple[jax.Array, jax.Array]:
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    dx, dy = x - pose[0], y - pose[1]
    return c * dx + s * dy, -s * dx + c * dy


def _beam_dirs(n_beams: int, n_total: int) -> tuple[np.ndarray, np.ndarray]:
    k = np.arange(n_total, dtype=np.float64)
    ang = 2.0 * np.pi * k / n_beams
    return np.cos(ang).astype(np.float32), np.sin(ang).astype(np.float32)


def _prepare(pose, walls, discs, wall_mask, disc_mask, n_beams, max_range):
    """Per-primitive quantities in the sensor frame (see the module docstring, steps 1-2)."""
    kappa = n_beams / (2.0 * math.pi)  # beam units per radian
    ax, ay = _to_local(pose, walls[:, 0], walls[:, 1])
    bx, by = _to_local(pose, walls[:, 2], walls[:, 3])
    cr = ax * by - ay * bx
    swap = cr < 0.0  # orient counter-clockwise as seen from the sensor
    ax, bx = jnp.where(swap, bx, ax), jnp.where(swap, ax, bx)
    ay, by = jnp.where(swap, by, ay), jnp.where(swap, ay, by)
    cr = jnp.abs(cr)
    ex, ey = bx - ax, by - ay
    inv_cr = 1.0 / jnp.maximum(cr, _TINY)
    w_a, w_b = ey * inv_cr, -ex * inv_cr  # inverse range along (c, s) = w_a c + w_b s
    span_w = jnp.arctan2(cr, ax * bx + ay * by) * kappa  # CCW angle from a to b, in [0, n/2] beams
    lo_w = jnp.mod(jnp.arctan2(ay, ax) * kappa, n_beams)
    # distance from the sensor to the segment (a lower bound on every range it can give)
    ee = jnp.maximum(ex * ex + ey * ey, _TINY)
    u = jnp.clip(-(ax * ex + ay * ey) / ee, 0.0, 1.0)
    dseg = jnp.sqrt((ax + u * ex) ** 2 + (ay + u * ey) ** 2)
    inv_line_max = jnp.sqrt(ee) * inv_cr  # 1 / perpendicular distance of the line
    foot_w = jnp.mod(jnp.arctan2(-ex, ey) * kappa, n_beams)  # bearing of the line's nearest point
    valid_w = wall_mask & (cr > _TINY) & (dseg <= max_range)
    walls_p = dict(
        a=w_a, b=w_b, span=span_w, lo=lo_w, inv_lb=1.0 / jnp.maximum(dseg, _TINY),
        inv_line=inv_line_max, foot=foot_w, valid=valid_w,
    )

    cx, cy = _to_local(pose, discs[:, 0], discs[:, 1])
    r = discs[:, 2]
    d = jnp.sqrt(cx * cx + cy * cy)
    inside = disc_mask & (d < r)
    half = jnp.arcsin(jnp.minimum((r + GRAZE_TOL_M) / jnp.maximum(d, _TINY), 1.0))
    lo_d = jnp.mod((jnp.arctan2(cy, cx) - half) * kappa, n_beams)
    span_d = 2.0 * half * kappa
    valid_d = disc_mask & ~inside & (d - r <= max_range)
    discs_p = dict(
        x=cx, y=cy, r2=r * r, rt2=(r + GRAZE_TOL_M) ** 2, span=span_d, lo=lo_d,
        inv_lb=1.0 / jnp.maximum(d - r, _TINY), inv_ub=1.0 / jnp.maximum(d, _TINY), valid=valid_d,
    )
    return walls_p, discs_p, inside


def _signed_offset(first: jax.Array, lo: jax.Array, n_beams: int) -> jax.Array:
    """Position of beam ``first`` relative to interval start ``lo``, wrapped to [-n/2, n/2) beams."""
    half = 0.5 * n_beams
    return jnp.mod(first - lo + half, n_beams) - half


def _wall_keys(inv: jax.Array, slot: jax.Array, bits: int) -> jax.Array:
    """Pack a positive inverse range and a slot number into an int32 whose order is the range order."""
    raw = jax.lax.bitcast_convert_type(inv, jnp.int32)
    return (raw & ~((1 << bits) - 1)) | slot


def _finish(r_w, idx_w, r_d, idx_d, inside, n_walls, max_range, min_range):
    """Merge the wall and disc winners, apply the max-range miss, the clip and the inside-disc rule."""
    use_w = r_w <= r_d
    rng = jnp.where(use_w, r_w, r_d)
    hit = jnp.where(use_w, idx_w, n_walls + idx_d)
    miss = rng > max_range
    hit = jnp.where(miss, -1, hit).astype(jnp.int32)
    rng = jnp.clip(jnp.where(miss, max_range, rng), min_range, max_range)
    any_inside = jnp.any(inside)
    first_inside = jnp.argmax(inside).astype(jnp.int32)
    rng = jnp.where(any_inside, min_range, rng).astype(jnp.float32)
    hit = jnp.where(any_inside, n_walls + first_inside, hit)
    return rng, hit











def _bits(x: jax.Array, dtype) -> jax.Array:
    return jax.lax.bitcast_convert_type(x, dtype)


def _groups(n: int) -> tuple[int, int]:
    """(groups, slots per group) for n primitives: groups of at most :data:`MAX_GROUP_SLOTS` slots."""
    g = -(-n // MAX_GROUP_SLOTS)
    return g, -(-n // g)


def _pad_to(x: jax.Array, n: int, fill: float) -> jax.Array:
    return x if x.shape[0] == n else jnp.concatenate([x, jnp.full((n - x.shape[0],), fill, x.dtype)])


def _raycast_fused(pose, walls, discs, wall_mask, disc_mask, max_range, min_range, *, n_beams):
    """Dense scan as a few fused (beam x primitive) reductions with packed keys; see the module docstring."""
    ax, ay = _to_local(pose, walls[:, 0], walls[:, 1])
    bx, by = _to_local(pose, walls[:, 2], walls[:, 3])
    cr = ax * by - ay * bx
    swap = cr < 0.0  # orient counter-clockwise as seen from the sensor
    ax, bx = jnp.where(swap, bx, ax), jnp.where(swap, ax, bx)
    ay, by = jnp.where(swap, by, ay), jnp.where(swap, ay, by)
    cr = jnp.abs(cr)
    # a masked or degenerate wall (sensor on its line) gets inverse range 0 everywhere: never a hit
    icr = jnp.where(wall_mask & (cr > _TINY), 1.0 / jnp.maximum(cr, _TINY), 0.0)

    cx, cy = _to_local(pose, discs[:, 0], discs[:, 1])
    r = discs[:, 2]
    inside = disc_mask & (cx * cx + cy * cy < r * r)
    # a ray hits disc j iff r^2 - q^2 >= -lim_j (q: the centre's distance from the ray line; GRAZE_TOL_M rim);
    # lim = -inf marks a masked disc (never hit)
    lim = jnp.where(disc_mask & ~inside, -(2.0 * r * GRAZE_TOL_M + GRAZE_TOL_M ** 2), jnp.inf)
    r2 = r * r

    n_w, n_d = walls.shape[0], discs.shape[0]
    gw, kw = _groups(n_w)
    gd, kd = _groups(n_d)
    bw, bd = max(1, math.ceil(math.log2(kw))), max(1, math.ceil(math.log2(kd)))
    low_w, low_d = (1 << bw) - 1, (1 << bd) - 1
    ax, ay, bx, by = (_pad_to(v, gw * kw, 0.0) for v in (ax, ay, bx, by))
    icr = _pad_to(icr, gw * kw, 0.0)
    cx, cy, r2 = (_pad_to(v, gd * kd, 0.0) for v in (cx, cy, r2))
    lim = _pad_to(lim, gd * kd, jnp.inf)

    sym = n_beams % 2 == 0  # beam k + n/2 is beam k reversed: share every product (module docstring)
    n_half = n_beams // 2 if sym else n_beams
    c_np, s_np = _beam_dirs(n_beams, n_half)
    c, s = jnp.asarray(c_np)[:, None], jnp.asarray(s_np)[:, None]  # (H, 1)
    slot_w = jnp.asarray((low_w - np.arange(kw)).astype(np.int32))  # low bits: ties go to the lowest slot
    slot_d = jnp.asarray(np.arange(kd, dtype=np.uint32))
    u_max = np.uint32(0xFFFFFFFF)

    def wall_keys(g: int) -> jax.Array:
        """(n_beams,) int32 max key of wall group g: inverse range (t1 + t2) / cross(a, b), covered iff
        t1 = cross(a, d) >= 0 and t2 = cross(d, b) >= 0 (for the reversed beam: both <= 0, inverse range negated)."""
        sl = lambda v: v[None, g * kw:(g + 1) * kw]  # noqa: E731
        t1 = sl(ax) * s - sl(ay) * c  # (H, Kw)
        t2 = sl(by) * c - sl(bx) * s
        inv = (t1 + t2) * sl(icr)
        key_f = jnp.where((t1 >= 0.0) & (t2 >= 0.0), (_bits(inv, jnp.int32) & ~low_w) | slot_w, 0)
        if not sym:
            return jnp.max(key_f, axis=1)
        key_b = jnp.where((t1 <= 0.0) & (t2 <= 0.0), (_bits(-inv, jnp.int32) & ~low_w) | slot_w, 0)
        # one variadic reduction keeps the shared products in one fused loop (two reductions would not)
        kf, kb = jax.lax.reduce((key_f, key_b), (np.int32(0), np.int32(0)),
                                lambda x, y: (jnp.maximum(x[0], y[0]), jnp.maximum(x[1], y[1])), (1,))
        return jnp.concatenate([kf, kb])

    def disc_keys(g: int) -> jax.Array:
        """(n_beams,) uint32 min key of disc group g: range m - sqrt(r^2 - q^2), m the centre's distance along
        the beam, q its distance from the beam's line (reversed beam: m -> -m).  Behind or missed: the key of
        -1.0, which as uint32 orders above every non-negative float."""
        sl = lambda v: v[None, g * kd:(g + 1) * kd]  # noqa: E731
        m = sl(cx) * c + sl(cy) * s  # (H, Kd)
        q = sl(cy) * c - sl(cx) * s
        h = sl(r2) - q * q
        ok = h >= sl(lim)
        root = jnp.sqrt(jnp.maximum(h, 0.0))
        key = lambda t: (_bits(jnp.where(ok, t, -1.0), jnp.uint32)  # noqa: E731
                         & np.uint32(~low_d & 0xFFFFFFFF)) | slot_d
        if not sym:
            return jnp.min(key(m - root), axis=1)
        kf, kb = jax.lax.reduce((key(m - root), key(-m - root)), (u_max, u_max),
                                lambda x, y: (jnp.minimum(x[0], y[0]), jnp.minimum(x[1], y[1])), (1,))
        return jnp.concatenate([kf, kb])

    # --- decode: the key's high bits are the float truncated to 23 - bits mantissa bits; take the bucket middle
    r_w = jnp.full((n_beams,), jnp.inf, jnp.float32)
    idx_w = jnp.zeros((n_beams,), jnp.int32)
    for g in range(gw):
        k = wall_keys(g)
        inv_g = _bits(k & ~low_w, jnp.float32) * (1.0 + 2.0 ** (bw - 24))
        rg = jnp.where(inv_g > 0.0, 1.0 / jnp.maximum(inv_g, _TINY), jnp.inf)
        better = rg < r_w
        r_w, idx_w = jnp.where(better, rg, r_w), jnp.where(better, g * kw + low_w - (k & low_w), idx_w)
    r_d = jnp.full((n_beams,), jnp.inf, jnp.float32)
    idx_d = jnp.zeros((n_beams,), jnp.int32)
    for g in range(gd):
        k = disc_keys(g)
        hit_g = k < np.uint32(0x80000000)
        rg = jnp.where(hit_g, _bits(k & np.uint32(~low_d & 0xFFFFFFFF), jnp.float32) * (1.0 + 2.0 ** (bd - 24)),
                       jnp.inf)
        better = rg < r_d
        r_d = jnp.where(better, rg, r_d)
        idx_d = jnp.where(better, g * kd + (k & np.uint32(low_d)).astype(jnp.int32), idx_d)
    return _finish(r_w, idx_w, r_d, idx_d, inside, n_w, max_range, min_range)


@functools.cache
def _make_raycast(n_beams: int):
    return functools.partial(_raycast_fused, n_beams=n_beams)


def raycast(
    pose: jax.Array,
    walls: jax.Array,
    discs: jax.Array,
    n_beams: int,
    max_range: float | jax.Array,
    wall_mask: jax.Array | None = None,
    disc_mask: jax.Array | None = None,
    min_range: float | jax.Array = 0.0,
) -> tuple[jax.Array, jax.Array]:
    """Exact 360-degree LIDAR scan of one env (vmap it for a batch; see the module docstring).

    Args:
        pose: (3,) float32 sensor x [m], y [m], yaw [rad].
        walls: (S, 4) float32 segments x1, y1, x2, y2 [m] (S may be 0).
        discs: (C, 3) float32 discs x, y, r [m] (C may be 0).
        n_beams: static number of beams; beam k at ``yaw + 2*pi*k/n_beams``.
        max_range: [m] farthest range; nothing nearer gives ``max_range`` and hit -1.
        wall_mask: (S,) bool, True for real walls (default all).
        disc_mask: (C,) bool, True for real discs (default all).
        min_range: [m] ranges are clipped up to this.

    Returns:
        ranges (n_beams,) float32 in [min_range, max_range] [m]; hit (n_beams,) int32 in [-1, S + C).
    """
    return _cast_with(_make_raycast, pose, walls, discs, n_beams, max_range, wall_mask, disc_mask, min_range)


def _cast_with(maker, pose, walls, discs, n_beams, max_range, wall_mask, disc_mask, min_range):
    """Normalise :func:`raycast`'s arguments and run the scan ``maker(n_beams)``."""
    walls = jnp.asarray(walls, jnp.float32).reshape(-1, 4)
    discs = jnp.asarray(discs, jnp.float32).reshape(-1, 3)
    if walls.shape[0] == 0:  # keep shapes non-empty; a masked dummy wall is never hit
        walls, wall_mask = jnp.zeros((1, 4), jnp.float32), jnp.zeros((1,), bool)
        n_walls_real = 0
    else:
        n_walls_real = walls.shape[0]
    if discs.shape[0] == 0:
        discs, disc_mask = jnp.zeros((1, 3), jnp.float32), jnp.zeros((1,), bool)
    wall_mask = jnp.ones(walls.shape[0], bool) if wall_mask is None else jnp.asarray(wall_mask, bool)
    disc_mask = jnp.ones(discs.shape[0], bool) if disc_mask is None else jnp.asarray(disc_mask, bool)
    rng, hit = maker(int(n_beams))(
        jnp.asarray(pose, jnp.float32), walls, discs, wall_mask, disc_mask,
        jnp.asarray(max_range, jnp.float32), jnp.asarray(min_range, jnp.float32),
    )
    if n_walls_real != walls.shape[0]:  # the dummy wall shifted disc indices by one
        hit = jnp.where(hit >= 0, hit - 1, hit)
    return rng, hit






def raycast_points(
    pose: jax.Array, ranges: jax.Array, hit: jax.Array, n_beams: int
) -> tuple[jax.Array, jax.Array]:
    """Hit points in the robot frame (x forward, y left).

    Args:
        pose: (3,) the scan's pose (unused: the points are robot-frame; kept for a uniform call signature).
        ranges: (n_beams,) float32 [m]; hit: (n_beams,) int32 from :func:`raycast`; n_beams static.

    Returns:
        points (n_beams, 2) float32 [m]; valid (n_beams,) bool = ``hit >= 0``.
    """
    del pose
    c, s = _beam_dirs(n_beams, n_beams)
    pts = jnp.stack([ranges * c, ranges * s], axis=-1)
    return pts, hit >= 0
