"""Superseded raycasters, kept only so that ``experiments/bench_raycast.py`` can time them against the product's
:func:`attend_jax.sensing.lidar.raycast` in one run (and their oracle test can keep them honest).  Same contract
as :func:`attend_jax.sensing.lidar.raycast`; see that module's docstring for what each one measured."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from attend_jax.sensing.lidar import (
    _TINY,
    _beam_dirs,
    _cast_with,
    _finish,
    _prepare,
    _signed_offset,
    _wall_keys,
)

#: (the previous sector scan, ``_raycast_sectors``, only) beams per culling sector (static); 16 = 8 deg at 720
SECTOR_BEAMS = 16
#: candidate wall slots per sector (static); more candidates trigger the exact fallback
MAX_WALLS_PER_SECTOR = 8
#: candidate disc slots per sector (static)
MAX_DISCS_PER_SECTOR = 6
#: fraction of a vmapped batch that may overflow before the whole batch is brute-forced
FALLBACK_FRACTION = 1.0 / 32.0


def _raycast_dense(pose, walls, discs, wall_mask, disc_mask, max_range, min_range, *, n_beams):
    """Every beam against every primitive (the exact fallback, and the baseline of the benchmark)."""
    wp, dp, inside = _prepare(pose, walls, discs, wall_mask, disc_mask, n_beams, max_range)
    c, s = _beam_dirs(n_beams, n_beams)
    k = jnp.arange(n_beams, dtype=jnp.float32)[:, None]
    x = _signed_offset(k, wp["lo"][None, :], n_beams)
    cov = wp["valid"][None, :] & (x >= 0.0) & (x <= wp["span"][None, :])
    inv = wp["a"][None, :] * c[:, None] + wp["b"][None, :] * s[:, None]
    inv = jnp.where(cov, jnp.maximum(inv, _TINY), 0.0)
    best_inv = jnp.max(inv, axis=1)
    idx_w = jnp.argmax(inv, axis=1).astype(jnp.int32)
    r_w = jnp.where(best_inv > 0.0, 1.0 / jnp.maximum(best_inv, _TINY), jnp.inf)

    m = dp["x"][None, :] * c[:, None] + dp["y"][None, :] * s[:, None]
    q = c[:, None] * dp["y"][None, :] - s[:, None] * dp["x"][None, :]
    q2 = q * q
    ok = dp["valid"][None, :] & (m > 0.0) & (q2 <= dp["rt2"][None, :])
    t = jnp.where(ok, jnp.maximum(m - jnp.sqrt(jnp.maximum(dp["r2"][None, :] - q2, 0.0)), 0.0), jnp.inf)
    r_d = jnp.min(t, axis=1)
    idx_d = jnp.argmin(t, axis=1).astype(jnp.int32)
    return _finish(r_w, idx_w, r_d, idx_d, inside, walls.shape[0], max_range, min_range)


def _select_nearest(inv_lb: jax.Array, cand: jax.Array, k: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Per row, the k candidates with the largest inverse lower bound (the nearest first).

    Args:
        inv_lb: (G, P) float32 > 0, 1 / (lower bound on the primitive's range in the sector).
        cand: (G, P) bool.

    Returns:
        idx (G, k) int32 primitive indices, present (G, k) bool, and next_inv (G,) float32: an upper bound on
        the inverse lower bound of every candidate left out (0 when none is left).  The value and the index
        share one int32 key (index in the low mantissa bits), so each pick is a single max-reduction.
    """
    n = inv_lb.shape[1]
    bits = max(1, math.ceil(math.log2(n)))
    low = (1 << bits) - 1
    raw = jax.lax.bitcast_convert_type(jnp.maximum(inv_lb, _TINY), jnp.int32)
    key = jnp.where(cand, (raw & ~low) | jnp.arange(n, dtype=jnp.int32), 0)
    idx, pres = [], []
    for _ in range(k):
        best = jnp.max(key, axis=1, keepdims=True)
        idx.append(best & low)
        pres.append(best > 0)
        key = jnp.where(key == best, 0, key)
    nxt = jnp.max(key, axis=1)
    # the dropped mantissa bits make the stored value smaller by < 2**(bits-23) relative: round it up
    next_inv = jax.lax.bitcast_convert_type(nxt & ~low, jnp.float32) * (1.0 + 2.0 ** (bits - 22))
    return jnp.concatenate(idx, axis=1), jnp.concatenate(pres, axis=1), jnp.where(nxt > 0, next_inv, 0.0)


def _raycast_culled(pose, walls, discs, wall_mask, disc_mask, max_range, min_range, *, n_beams):
    """The previous sector-culled scan (see ``_raycast_sectors``): every sector's :data:`MAX_WALLS_PER_SECTOR`
    nearest walls and :data:`MAX_DISCS_PER_SECTOR` nearest discs (lower bounds from the angular intervals of
    ``_prepare``) are intersected with its :data:`SECTOR_BEAMS` beams.  Returns (ranges, hit, overflow): overflow means the result may be wrong."""
    m_sec = min(SECTOR_BEAMS, n_beams)
    n_sec = -(-n_beams // m_sec)
    kw = max(1, min(MAX_WALLS_PER_SECTOR, walls.shape[0]))
    kd = max(1, min(MAX_DISCS_PER_SECTOR, discs.shape[0]))
    bits_w, bits_d = max(1, math.ceil(math.log2(kw))), max(1, math.ceil(math.log2(kd)))
    wp, dp, inside = _prepare(pose, walls, discs, wall_mask, disc_mask, n_beams, max_range)
    c_all, s_all = _beam_dirs(n_beams, n_sec * m_sec)
    c = jnp.asarray(c_all.reshape(n_sec, m_sec))
    s = jnp.asarray(s_all.reshape(n_sec, m_sec))
    first = jnp.asarray((np.arange(n_sec) * m_sec).astype(np.float32))[:, None]  # (G, 1)
    i_loc = jnp.arange(m_sec, dtype=jnp.float32)
    c_f, s_f = c[:, :1], s[:, :1]
    c_l, s_l = c[:, -1:], s[:, -1:]

    # --- walls, per (sector, wall): overlap and the largest inverse range possible in the sector ---
    s0_w = _signed_offset(first, wp["lo"][None, :], n_beams)  # (G, S)
    overlap_w = wp["valid"][None, :] & (s0_w + (m_sec - 1) >= 0.0) & (s0_w <= wp["span"][None, :])
    inv_f = wp["a"][None, :] * c_f + wp["b"][None, :] * s_f
    inv_l = wp["a"][None, :] * c_l + wp["b"][None, :] * s_l
    foot_in = jnp.mod(wp["foot"][None, :] - first, n_beams) <= (m_sec - 1)
    lb_line = jnp.where(foot_in, wp["inv_line"][None, :], jnp.maximum(inv_f, inv_l))
    lb_w = jnp.minimum(lb_line, wp["inv_lb"][None, :])

    # --- discs, per (sector, disc) ---
    s0_d = _signed_offset(first, dp["lo"][None, :], n_beams)
    overlap_d = dp["valid"][None, :] & (s0_d + (m_sec - 1) >= 0.0) & (s0_d <= dp["span"][None, :])
    lb_d = jnp.broadcast_to(dp["inv_lb"][None, :], overlap_d.shape)

    idx_w, pres_w, next_w = _select_nearest(lb_w, overlap_w, kw)
    idx_d, pres_d, next_d = _select_nearest(lb_d, overlap_d, kd)

    # --- walls, per (sector, beam, slot) ---
    ga, gb = jnp.take(wp["a"], idx_w), jnp.take(wp["b"], idx_w)  # (G, Kw)
    gspan = jnp.take(wp["span"], idx_w)
    gs0 = jnp.take_along_axis(s0_w, idx_w, axis=1)
    x = gs0[:, None, :] + i_loc[None, :, None]  # (G, M, Kw)
    cov = pres_w[:, None, :] & (x >= 0.0) & (x <= gspan[:, None, :])
    inv = ga[:, None, :] * c[:, :, None] + gb[:, None, :] * s[:, :, None]
    slots_w = jnp.arange(kw, dtype=jnp.int32)
    key_w = jnp.where(cov, _wall_keys(jnp.maximum(inv, _TINY), slots_w, bits_w), 0)
    best_w = jnp.max(key_w, axis=2)  # (G, M)
    inv_best = jax.lax.bitcast_convert_type(best_w & ~((1 << bits_w) - 1), jnp.float32)
    r_w = jnp.where(best_w > 0, 1.0 / jnp.maximum(inv_best, _TINY), jnp.inf)
    hit_w = jnp.take_along_axis(idx_w, best_w & ((1 << bits_w) - 1), axis=1)

    # --- discs, per (sector, beam, slot) ---
    gx, gy = jnp.take(dp["x"], idx_d), jnp.take(dp["y"], idx_d)
    gr2, grt2 = jnp.take(dp["r2"], idx_d), jnp.take(dp["rt2"], idx_d)
    m = gx[:, None, :] * c[:, :, None] + gy[:, None, :] * s[:, :, None]
    q = c[:, :, None] * gy[:, None, :] - s[:, :, None] * gx[:, None, :]
    q2 = q * q
    ok = pres_d[:, None, :] & (m > 0.0) & (q2 <= grt2[:, None, :])
    t = jnp.maximum(m - jnp.sqrt(jnp.maximum(gr2[:, None, :] - q2, 0.0)), 0.0)
    slots_d = jnp.arange(kd, dtype=jnp.int32)
    raw = jax.lax.bitcast_convert_type(t, jnp.int32)
    key_d = jnp.where(ok, (raw & ~((1 << bits_d) - 1)) | slots_d, jnp.iinfo(jnp.int32).max)
    best_d = jnp.min(key_d, axis=2)
    miss_d = best_d == jnp.iinfo(jnp.int32).max
    t_best = jax.lax.bitcast_convert_type(best_d & ~((1 << bits_d) - 1), jnp.float32)
    r_d = jnp.where(miss_d, jnp.inf, t_best)
    hit_d = jnp.take_along_axis(idx_d, jnp.where(miss_d, 0, best_d & ((1 << bits_d) - 1)), axis=1)

    # --- exactness: every candidate left out must lie beyond the farthest range found in its sector ---
    r_sec = jnp.minimum(jnp.max(jnp.minimum(r_w, r_d), axis=1), max_range) * (1.0 + 1.0e-5)  # (G,)
    ok_w = (next_w == 0.0) | (next_w * r_sec <= 1.0)
    ok_d = (next_d == 0.0) | (next_d * r_sec <= 1.0)
    overflow = ~jnp.all(ok_w & ok_d)

    flat = lambda a: a.reshape(-1)[:n_beams]  # noqa: E731
    rng, hit = _finish(flat(r_w), flat(hit_w), flat(r_d), flat(hit_d), inside, walls.shape[0],
                       max_range, min_range)
    return rng, hit, overflow


@functools.cache
def _make_raycast_sectors(n_beams: int):
    dense = functools.partial(_raycast_dense, n_beams=n_beams)
    culled = functools.partial(_raycast_culled, n_beams=n_beams)

    @jax.custom_batching.custom_vmap
    def cast(pose, walls, discs, wall_mask, disc_mask, max_range, min_range):
        args = (pose, walls, discs, wall_mask, disc_mask, max_range, min_range)
        rng, hit, overflow = culled(*args)
        return jax.lax.cond(overflow, lambda: dense(*args), lambda: (rng, hit))

    @cast.def_vmap
    def cast_batched(axis_size, in_batched, *args):
        args = tuple(a if b else jnp.broadcast_to(a, (axis_size,) + jnp.shape(a))
                     for a, b in zip(args, in_batched, strict=True))
        rng, hit, overflow = jax.vmap(culled)(*args)
        n_fix = max(1, int(axis_size * FALLBACK_FRACTION))
        n_over = jnp.sum(overflow)

        def fix_some():
            (rows,) = jnp.nonzero(overflow, size=n_fix, fill_value=axis_size)
            sub = tuple(jnp.take(a, rows, axis=0, mode="clip") for a in args)
            r2, h2 = jax.vmap(dense)(*sub)
            return rng.at[rows].set(r2, mode="drop"), hit.at[rows].set(h2, mode="drop")

        def fix_all():
            return jax.vmap(dense)(*args)

        def fix():
            return jax.lax.cond(n_over <= n_fix, fix_some, fix_all)

        out = jax.lax.cond(n_over == 0, lambda: (rng, hit), fix)
        return out, (True, True)

    return cast


def _raycast_sectors(
    pose: jax.Array,
    walls: jax.Array,
    discs: jax.Array,
    n_beams: int,
    max_range: float | jax.Array,
    wall_mask: jax.Array | None = None,
    disc_mask: jax.Array | None = None,
    min_range: float | jax.Array = 0.0,
) -> tuple[jax.Array, jax.Array]:
    """The previous raycaster (sector culling + exact fallback), same contract as :func:`raycast`.

    Kept for ``experiments/bench_raycast.py`` (old vs new in one run) and its own oracle test.
    """
    return _cast_with(_make_raycast_sectors, pose, walls, discs, n_beams, max_range, wall_mask, disc_mask,
                      min_range)


def raycast_dense(
    pose: jax.Array,
    walls: jax.Array,
    discs: jax.Array,
    n_beams: int,
    max_range: float | jax.Array,
    wall_mask: jax.Array | None = None,
    disc_mask: jax.Array | None = None,
    min_range: float | jax.Array = 0.0,
) -> tuple[jax.Array, jax.Array]:
    """Same contract as :func:`raycast`, without culling (every beam x every primitive).  For benchmarks."""
    walls = jnp.asarray(walls, jnp.float32).reshape(-1, 4)
    discs = jnp.asarray(discs, jnp.float32).reshape(-1, 3)
    wall_mask = jnp.ones(walls.shape[0], bool) if wall_mask is None else jnp.asarray(wall_mask, bool)
    disc_mask = jnp.ones(discs.shape[0], bool) if disc_mask is None else jnp.asarray(disc_mask, bool)
    return _raycast_dense(
        jnp.asarray(pose, jnp.float32), walls, discs, wall_mask, disc_mask,
        jnp.asarray(max_range, jnp.float32), jnp.asarray(min_range, jnp.float32), n_beams=int(n_beams),
    )
