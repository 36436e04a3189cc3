"""Observation shapes, ranges and a hand-made OI scan."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from attend_jax.obs.observations import KINDS, ObsInputs, build_observation, observation_shape

NB, K_ALL = 720, 6


def _inputs(seed=0):
    rng = np.random.default_rng(seed)
    ang = 2 * np.pi * np.arange(NB) / NB
    ranges = rng.uniform(0.3, 6.0, NB)
    kind = rng.integers(0, 4, NB)
    ranges = np.where(kind == 0, 20.0, ranges)
    xy = np.stack([ranges * np.cos(ang), ranges * np.sin(ang)], -1)
    return ObsInputs(
        ranges=jnp.asarray(ranges, jnp.float32), hit_kind=jnp.asarray(kind, jnp.int32),
        hit_height=jnp.asarray(np.where(kind == 0, 0.0, 1.7), jnp.float32), hit_xy=jnp.asarray(xy, jnp.float32),
        hit_valid=jnp.asarray(kind != 0), target_pos=jnp.array([0.9, 0.3]), target_vel=jnp.array([0.5, 0.0]),
        target_valid=jnp.array(True), others_pos=jnp.asarray(rng.uniform(-3, 3, (K_ALL, 2)), jnp.float32),
        others_vel=jnp.asarray(rng.uniform(-1, 1, (K_ALL, 2)), jnp.float32),
        others_valid=jnp.array([True, True, False, True, True, True]),
    )


@pytest.mark.parametrize("kind", KINDS)
def test_shapes_and_ranges_jit_vmap(kind):
    inp = jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), _inputs(0), _inputs(1))
    f = jax.jit(jax.vmap(lambda i: build_observation(kind, i, resolution=25, k_others=5, oi_height=32, oi_width=360)))
    out = np.asarray(f(inp))
    assert out.shape == (2,) + observation_shape(kind, 25, NB, 5, 32, 360)
    assert out.dtype == np.float32 and np.isfinite(out).all()
    if kind == "ldm":
        assert out.min() >= 0 and out.max() <= math.sqrt(2) + 1e-6
    if kind in ("lm", "oi"):
        assert set(np.unique(out)) <= {0.0, 1.0}
    if kind == "lid":
        assert (out[:, :NB] >= 0).all() and (out[:, :NB] <= 1).all()


def test_lid_layout():
    inp = _inputs(0)
    out = np.asarray(build_observation("lid", inp, k_others=5))
    np.testing.assert_allclose(out[:NB], np.asarray(inp.ranges) / 20.0, atol=1e-6)
    np.testing.assert_allclose(out[NB:NB + 4], [0.9 / 5, 0.3 / 5, 0.5 / 2, 0.0], atol=1e-6)
    pos = np.asarray(inp.others_pos)
    valid = np.asarray(inp.others_valid)
    d = np.where(valid, np.linalg.norm(pos, axis=1), np.inf)
    order = np.argsort(d)[:5]  # 5 valid others exactly
    got = out[NB + 4:].reshape(5, 4)
    np.testing.assert_allclose(got[:, :2], pos[order] / 5.0, atol=1e-6)
    # fewer valid than k: zero padded
    out7 = np.asarray(build_observation("lid", inp, k_others=7)).reshape(-1)[NB + 4:].reshape(7, 4)
    assert (out7[5:] == 0).all()
    none = inp.replace(target_valid=jnp.array(False))
    assert (np.asarray(build_observation("lid", none))[NB:NB + 4] == 0).all()


def test_oi_hand_made_scan():
    kind = np.zeros(NB, np.int32)
    ranges = np.full(NB, 20.0)
    height = np.zeros(NB)
    kind[0], ranges[0], height[0] = 2, 1.0, 1.7  # target straight ahead at 1 m, 1.7 m tall -> column 0
    kind[180], ranges[180], height[180] = 1, 2.0, 2.5  # wall to the left (90 deg) -> column 90
    kind[540], ranges[540], height[540] = 3, 3.0, 0.8  # seated other to the right (270 deg) -> column 270
    kind[1] = 3  # odd beams are not sampled by a 360-column image
    inp = _inputs(0).replace(ranges=jnp.asarray(ranges, jnp.float32), hit_kind=jnp.asarray(kind),
                             hit_height=jnp.asarray(height, jnp.float32))
    oi = np.asarray(build_observation("oi", inp, oi_height=32, oi_width=360))
    painted_cols = set(np.nonzero(oi.any(axis=(0, 1)))[0].tolist())
    assert painted_cols == {0, 90, 270}
    assert oi[1, :, 0].any() and not oi[[0, 2], :, 0].any()
    assert oi[0, :, 90].any() and oi[2, :, 270].any()
    # vertical extent: rows with elevation in [atan2(-1, rho), atan2(h - 1, rho)], vfov 60 deg, 32 rows
    elev = np.radians(30.0) - (np.arange(32) + 0.5) * np.radians(60.0) / 32
    for col, ch, rho, h in [(0, 1, 1.0, 1.7), (90, 0, 2.0, 2.5), (270, 2, 3.0, 0.8)]:
        want = (elev >= math.atan2(-1.0, rho)) & (elev <= math.atan2(h - 1.0, rho))
        np.testing.assert_array_equal(oi[ch, :, col] > 0, want)
    # the near target spans more rows than the far seated person
    assert oi[1, :, 0].sum() > oi[2, :, 270].sum()


def test_unknown_kind():
    with pytest.raises(ValueError, match="obs kind"):
        observation_shape("rgb", 50, NB, 5, 32, 360)
