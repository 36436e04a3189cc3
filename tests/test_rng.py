"""attend_jax.rng.normal: jax.random.normal's bits, with the Threefry hash unrolled."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from attend_jax import rng


@pytest.mark.parametrize("shape", [(1,), (7,), (720,), (12, 2), (3, 5, 4)])
def test_normal_equals_jax_random_normal(shape):
    keys = jax.random.split(jax.random.key(11), 64)
    ref = jax.jit(jax.vmap(lambda k: jax.random.normal(k, shape)))(keys)
    got = jax.jit(jax.vmap(lambda k: rng.normal(k, shape)))(keys)
    np.testing.assert_array_equal(np.asarray(got), np.asarray(ref))
    # unbatched, raw uint32 keys too
    raw = jax.random.PRNGKey(5)
    np.testing.assert_array_equal(np.asarray(jax.jit(lambda k: rng.normal(k, shape))(raw)),
                                  np.asarray(jax.random.normal(raw, shape)))


def test_normal_inside_a_fused_consumer():
    # the env's use: noise added to ranges and clipped, in one jitted vmapped program
    keys = jax.random.split(jax.random.key(2), 256)
    ranges = jnp.asarray(np.random.default_rng(0).uniform(0.05, 20.0, (256, 720)), jnp.float32)

    def f(fn):
        return jax.jit(jax.vmap(lambda k, r: jnp.clip(r + 0.01 * fn(k, r.shape), 0.05, 20.0)))(keys, ranges)

    np.testing.assert_array_equal(np.asarray(f(rng.normal)), np.asarray(f(lambda k, s: jax.random.normal(k, s))))


def test_threefry_matches_jax():
    from jax._src import prng

    k = jax.random.key_data(jax.random.key(42))
    x1 = jnp.arange(100, dtype=jnp.uint32) * np.uint32(7)
    x2 = jnp.arange(100, dtype=jnp.uint32)
    ref = prng.threefry_2x32(k, jnp.concatenate([x1, x2]))
    got = rng.threefry2x32(k[0], k[1], x1, x2)
    np.testing.assert_array_equal(np.concatenate([np.asarray(got[0]), np.asarray(got[1])]), np.asarray(ref))
