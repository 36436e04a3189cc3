"""The superseded sector-culled raycaster (experiments/raycasters.py) against the float64 oracle, beside the
product's fused one, with its exact-fallback path forced."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from raycast_scenes import MAX_RANGE, MIN_RANGE, N_BEAMS
from raycast_scenes import check as _check
from raycast_scenes import pad as _pad
from raycast_scenes import scene as _scene

from attend_jax.sensing import lidar
from experiments import raycasters


@pytest.mark.parametrize("fn", [lidar.raycast, raycasters._raycast_sectors], ids=["fused", "sectors"])
def test_vmap_matches_oracle_and_fallback_paths(monkeypatch, fn):
    """A vmapped batch, once with the default slots and once with 1 slot (forces the sector scan's exact
    fallback; the fused scan has no slots and must be unaffected)."""
    rng = np.random.default_rng(1)
    scenes = [_scene(rng) for _ in range(6)]
    padded = [_pad(w, d, rng) for _, w, d in scenes]
    poses = jnp.asarray(np.stack([s[0] for s in scenes]), jnp.float32)
    wp, wm, dp, dm = (jnp.asarray(np.stack([p[k] for p in padded])) for k in range(4))
    wp, dp = wp.astype(jnp.float32), dp.astype(jnp.float32)
    for slots in (None, 1):
        if slots is not None:
            monkeypatch.setattr(raycasters, "MAX_WALLS_PER_SECTOR", slots)
            monkeypatch.setattr(raycasters, "MAX_DISCS_PER_SECTOR", slots)
        f = jax.jit(jax.vmap(lambda p, w, d, a, b: fn(p, w, d, N_BEAMS, MAX_RANGE, a, b, MIN_RANGE)))
        r, h = f(poses, wp, dp, wm, dm)
        for i, (pose, walls, discs) in enumerate(scenes):
            _check(r[i], h[i], pose, walls, discs, padded[i][4], padded[i][5])
