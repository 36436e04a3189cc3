"""Local maps and the exact EDT, against scipy and hand-made scenes."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import ndimage

from attend_jax.obs import maps
from attend_jax.obs.maps import (
    _edt_separable_full,
    _pass_dtypes,
    distance_transform,
    ldm,
    local_maps,
    rasterise_capsules,
)

RES = [25, 38, 50, 75, 100]
_edt = jax.jit(jax.vmap(distance_transform))


@pytest.mark.parametrize("n", RES)
def test_edt_matches_scipy_random(n):
    rng = np.random.default_rng(n)
    masks = np.stack([rng.random((n, n)) < p for p in (0.002, 0.02, 0.2, 0.7)])
    masks[0, rng.integers(n), rng.integers(n)] = True  # never empty
    full = np.ones((1, n, n), bool)
    single = np.zeros((1, n, n), bool)
    single[0, n - 1, 0] = True  # one point in a corner: distances up to the far corner
    m = np.concatenate([masks, full, single])
    out = np.asarray(_edt(jnp.asarray(m)))
    for k in range(m.shape[0]):
        np.testing.assert_allclose(out[k], ndimage.distance_transform_edt(~m[k]), atol=1e-5, rtol=0)


def test_edt_empty_is_inf_and_jit_single():
    out = jax.jit(distance_transform)(jnp.zeros((25, 25), bool))
    assert np.isinf(np.asarray(out)).all()
    m = np.zeros((25, 38), bool)
    m[3, 30] = True  # non-square also works
    np.testing.assert_allclose(np.asarray(distance_transform(jnp.asarray(m))), ndimage.distance_transform_edt(~m), atol=1e-5)


def _scipy_or_inf(m):
    """Oracle: scipy's EDT, +inf everywhere for an empty mask (the module's contract)."""
    return ndimage.distance_transform_edt(~m) if m.any() else np.full(m.shape, np.inf)


def _check_batch(m, fn=_edt):
    out = np.asarray(fn(jnp.asarray(m)))
    assert out.dtype == np.float32 and out.shape == m.shape
    for k in range(m.shape[0]):
        np.testing.assert_allclose(out[k], _scipy_or_inf(m[k]), atol=1e-5, rtol=0, err_msg=f"map {k}")


@pytest.mark.parametrize("n", RES)
def test_edt_sparse_dense_and_degenerate_masks(n):
    """Every density 0.01..0.5, single points (corners and random), a small disc, empty and full, under vmap."""
    rng = np.random.default_rng(1000 + n)
    maps = [rng.random((n, n)) < p for p in (0.01, 0.05, 0.1, 0.3, 0.5)]
    for r, c in [(0, 0), (0, n - 1), (n - 1, n - 1), tuple(rng.integers(n, size=2))]:
        m = np.zeros((n, n), bool)
        m[r, c] = True  # a single point: distances up to the far corner, the worst case for any band
        maps.append(m)
    yy, xx = np.mgrid[:n, :n]
    cy, cx = rng.integers(n, size=2)
    maps.append((yy - cy) ** 2 + (xx - cx) ** 2 <= 9)  # a small disc (radius 3 cells), clipped at the border
    maps += [np.zeros((n, n), bool), np.ones((n, n), bool)]
    _check_batch(np.stack(maps))


@pytest.mark.parametrize("n", [25, 50, 100])
def test_edt_single_capsule_channel(n):
    """The person-channel shape (one swept capsule, most cells far from it) as local_maps rasterises it."""
    pos = jnp.asarray([[0.9, -1.0], [-0.3, 0.2], [2.0, 2.0]], jnp.float32)  # the last is outside the window
    vel = jnp.asarray([[0.5, 0.9], [-0.8, 0.0], [0.0, 0.0]], jnp.float32)
    caps = np.asarray(rasterise_capsules(pos, vel, jnp.ones(3, bool), n, 2.5, 1.0, 0.25))
    assert caps[0].any() and caps[1].any() and not caps[2].any()
    _check_batch(caps)


def test_edt_nested_vmap_and_old_path_agree():
    """vmap over envs of vmap over channels (as ldm is used), and the kept baseline, both equal scipy."""
    rng = np.random.default_rng(7)
    m = rng.random((3, 2, 38, 38)) < np.array([0.01, 0.2, 0.5])[:, None, None, None]
    m[0, 1] = False  # an empty channel inside the nested batch
    out = np.asarray(jax.jit(jax.vmap(jax.vmap(distance_transform)))(jnp.asarray(m)))
    old = np.asarray(jax.jit(jax.vmap(jax.vmap(_edt_separable_full)))(jnp.asarray(m)))
    for e in range(3):
        for c in range(2):
            np.testing.assert_allclose(out[e, c], _scipy_or_inf(m[e, c]), atol=1e-5, rtol=0)
            np.testing.assert_allclose(old[e, c], _scipy_or_inf(m[e, c]), atol=1e-5, rtol=0)


@pytest.mark.parametrize("shape", [(3, 140), (140, 3)])
def test_edt_wide_dtype_paths(shape):
    """Shapes past the uint8 column / int16 row limits take the wider dtypes and stay exact."""
    col_dt, row_dt, _ = _pass_dtypes(*shape)
    # (3, 140): cap 141, column sums <= 143 fit uint8, row sums 139^2 + 141^2 need int32;
    # (140, 3): column sums 141 + 139 > 255 need int16, row sums fit int16.
    assert (col_dt, row_dt) == ((jnp.uint8, jnp.int32) if shape[0] == 3 else (jnp.int16, jnp.int16))
    m = np.zeros((2,) + shape, bool)
    m[0, 0, 0] = True
    m[1, -1, -1] = True
    m[1, shape[0] // 2, shape[1] // 2] = True
    _check_batch(m)


def _maps(n, hits=None, target=None, others=None):
    hits = np.zeros((0, 2)) if hits is None else np.asarray(hits, float)
    tp, tv, tvalid = (np.zeros(2), np.zeros(2), False) if target is None else (*map(np.asarray, target), True)
    others = [] if others is None else others
    op = np.array([o[0] for o in others] + [[0.0, 0.0]], float)
    ov = np.array([o[1] for o in others] + [[0.0, 0.0]], float)
    oval = np.array([True] * len(others) + [False])
    return np.asarray(
        local_maps(
            jnp.asarray(hits.reshape(-1, 2)), jnp.ones(len(hits), bool), jnp.asarray(tp, float), jnp.asarray(tv, float),
            jnp.asarray(tvalid), jnp.asarray(op), jnp.asarray(ov), jnp.asarray(oval), n, 2.5, 1.0, 0.25,
        )
    )


def test_obstacle_ahead_and_left():
    m = _maps(50, hits=[[1.0, 0.01], [0.01, 1.18], [-2.0, 0.0]])
    # (1.25 - 1.0) / 0.05 = 5 ; column of y = 0.01: floor((1.25 - 0.01) / 0.05) = 24
    assert m[0, 5, 24]
    # y = 1.18 (left) -> column floor(0.07 / 0.05) = 1, row floor(1.24 / 0.05) = 24
    assert m[0, 24, 1]
    assert m[0].sum() == 2  # the point 2 m behind is outside the window
    assert not m[1].any() and not m[2].any()


def test_far_left_is_column_zero():
    m = _maps(50, hits=[[0.0, 1.24]])
    assert m[0, 25, 0] and m[0].sum() == 1


@pytest.mark.parametrize("n", RES)
def test_capsule_matches_bruteforce(n):
    p, v = np.array([0.3, -0.2]), np.array([0.6, 0.4])
    m = _maps(n, target=(p, v))
    cell = 2.5 / n
    for r in range(n):
        for c in range(n):
            q = np.array([1.25 - (r + 0.5) * cell, 1.25 - (c + 0.5) * cell])
            s = v * 1.0
            t = np.clip(np.dot(q - p, s) / np.dot(s, s), 0.0, 1.0)
            inside = np.linalg.norm(q - (p + t * s)) <= 0.25
            assert m[1, r, c] == inside, (r, c)
    assert not m[2].any()


def test_capsule_extends_along_velocity():
    m = _maps(50, target=([0.0, 0.0], [0.8, 0.0]))  # moving forward: swept to x = 0.8 m
    rows = np.nonzero(m[1].any(axis=1))[0]
    # front edge at x = 0.8 + 0.25 = 1.05 -> row ~ (1.25 - 1.05) / 0.05 = 4; back edge x = -0.25 -> row ~ 29
    assert rows.min() in (4, 5) and rows.max() in (29, 30)
    still = _maps(50, target=([0.0, 0.0], [0.0, 0.0]))[1]
    assert still.sum() < m[1].sum()
    assert abs(still.sum() - math.pi * 5**2) < 8  # a disc of radius 5 cells


def test_others_union_and_invalid():
    m = _maps(50, others=[([0.8, 0.8], [0.0, 0.0]), ([-0.8, -0.8], [0.0, 0.0])])
    assert m[2, :25, :25].any() and m[2, 25:, 25:].any() and not m[1].any()


def test_ldm_values():
    maps = np.zeros((3, 50, 50), bool)
    maps[0, 10, 10] = True
    out = np.asarray(ldm(jnp.asarray(maps)))
    np.testing.assert_allclose(out[0], ndimage.distance_transform_edt(~maps[0]) / 50, atol=1e-6)
    np.testing.assert_allclose(out[1:], math.sqrt(2.0), atol=1e-6)
    assert out.min() >= 0 and out.max() <= math.sqrt(2) + 1e-6


def test_capsule_union_matches_per_capsule_maps() -> None:
    """The fused union equals the union of the per-capsule maps (up to float rounding on a rim cell)."""
    key = jax.random.key(42)
    kp, kv, km = jax.random.split(key, 3)
    pos = jax.random.uniform(kp, (64, 11, 2), minval=-2.0, maxval=2.0)
    vel = jax.random.normal(kv, (64, 11, 2))
    valid = jax.random.bernoulli(km, 0.7, (64, 11))
    ref = jax.vmap(lambda p, v, m: jnp.any(maps.rasterise_capsules(p, v, m, 50, 2.5, 1.0, 0.25), axis=0))(
        pos, vel, valid)
    got = jax.vmap(lambda p, v, m: maps.capsule_union(p, v, m, 50, 2.5, 1.0, 0.25))(pos, vel, valid)
    assert int(jnp.sum(ref != got)) <= 2  # of 160,000 cells
    assert int(jnp.sum(ref)) > 1000
