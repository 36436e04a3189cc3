"""Local maps against hand-made scenes and brute force, and the LDM values against scipy (the EDT itself:
test_edt.py, test_edt_ffi.py)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import ndimage

from attend_jax.obs import maps
from attend_jax.obs.maps import ldm, local_maps

RES = [25, 38, 50, 75, 100]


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


def test_capsule_union_slots_equal_every_capsule_when_they_fit() -> None:
    """max_slots: the near-window capsules first; the same bits as every capsule whenever at most max_slots
    are near, and a capsule that is not near marks no cell."""
    kp, kv, km = jax.random.split(jax.random.key(7), 3)
    pos = jax.random.uniform(kp, (256, 11, 2), minval=-4.0, maxval=4.0)
    vel = jax.random.normal(kv, (256, 11, 2))
    valid = jax.random.bernoulli(km, 0.6, (256, 11))
    near = jax.vmap(lambda p, v, m: maps.capsules_near_window(p, v, m, 2.5, 1.0, 0.25))(pos, vel, valid)
    each = jax.vmap(lambda p, v, m: maps.rasterise_capsules(p, v, m, 50, 2.5, 1.0, 0.25))(pos, vel, valid)
    assert not bool(jnp.any(each & ~near[:, :, None, None]))  # not near: empty
    full = jax.vmap(lambda p, v, m: maps.capsule_union(p, v, m, 50, 2.5, 1.0, 0.25))(pos, vel, valid)
    for k in (1, 2, 3):
        got = jax.vmap(lambda p, v, m, k=k: maps.capsule_union(p, v, m, 50, 2.5, 1.0, 0.25, max_slots=k))(
            pos, vel, valid)
        fits = np.asarray(jnp.sum(near, axis=1) <= k)
        assert fits.sum() > 20 and (~fits).sum() > 5  # both cases occur
        np.testing.assert_array_equal(np.asarray(got)[fits], np.asarray(full)[fits])
