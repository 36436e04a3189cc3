"""The superseded all-int16 EDT (experiments/edt_variants.py) against scipy, beside the product's pure-JAX
transform, under nested vmap."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import ndimage

from attend_jax.obs.edt import distance_transform_jax
from experiments.edt_variants import edt_separable_full


def _oracle(m):
    return ndimage.distance_transform_edt(~m).astype(np.float32) if m.any() else np.full(m.shape, np.inf, np.float32)


@pytest.mark.parametrize("fn", [distance_transform_jax, edt_separable_full], ids=["product", "int16_iota"])
def test_variant_matches_scipy(fn):
    rng = np.random.default_rng(7)
    m = rng.random((3, 2, 38, 38)) < np.array([0.01, 0.2, 0.5])[:, None, None, None]
    m[0, 1] = False  # an empty channel inside the nested batch
    m[2, 0] = np.zeros((38, 38), bool)
    m[2, 0, 37, 0] = True  # one corner point: distances up to the far corner
    out = np.asarray(jax.jit(jax.vmap(jax.vmap(fn)))(jnp.asarray(m)))
    for e in range(3):
        for c in range(2):
            np.testing.assert_array_equal(out[e, c], _oracle(m[e, c]), err_msg=f"env {e} channel {c}")
