"""Corner cases of the numpy maps (issue 22): the boxed, batched capsule test and the stacked EDT.

Oracles: the JAX production rasteriser (``attend_jax.obs.maps.rasterise_capsules``, cell for cell), scipy's
EDT per channel, and hand-placed points.
"""

from __future__ import annotations

import warnings

import jax
import numpy as np
import pytest
from scipy import ndimage

from attend_jax.obs import maps as maps_jax
from attend_jax.runtime import maps_np

F32 = np.float32

# pos (m), vel (m/s): at rest, float32 s.s underflow (0 < |v| t, s.s == 0), denormal, huge (s.s = inf), NaN
# and inf, on the window's edge and just outside it, long diagonal, crossing the whole window
DEGENERATE = [
    ((0.1, 0.2), (0.0, 0.0)), ((0.3, -0.4), (1e-25, -1e-30)), ((0.0, 0.0), (1e-20, 0.0)),
    ((0.6, 0.6), (-1e-40, 0.0)), ((1.0, 1.0), (1e30, 1e30)), ((np.nan, 0.0), (0.0, 0.0)),
    ((0.2, 0.2), (np.inf, 0.0)), ((-0.5, 0.5), (0.5, np.nan)), ((1.25, 0.0), (0.0, 0.0)),
    ((-1.25, -1.25), (0.0, 0.0)), ((1.52, 0.0), (0.0, 0.0)), ((1.49, 1.49), (0.0, 0.0)),
    ((-2.0, -2.0), (3.0, 3.5)), ((-3.0, 0.1), (6.0, 0.0)), ((0.0, -1.3), (0.0, 2.6)), ((5.0, 5.0), (-1.0, -1.0)),
]


@pytest.mark.parametrize("resolution", [25, 50])
def test_capsules_match_jax_cell_for_cell(resolution):
    pos = np.array([p for p, _ in DEGENERATE], F32)
    vel = np.array([v for _, v in DEGENERATE], F32)
    valid = np.ones(len(DEGENERATE), bool)
    want = np.asarray(jax.jit(maps_jax.rasterise_capsules, static_argnums=(3, 4, 5, 6))(
        pos, vel, valid, resolution, 2.5, 1.0, 0.25))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the huge / NaN / inf capsules overflow in float32, as in JAX
        got = maps_np.rasterise_capsules(pos, vel, valid, resolution, 2.5, 1.0, 0.25)
        union = maps_np.local_maps(np.zeros((1, 2), F32), np.zeros(1, bool), pos[0], vel[0], True, pos[1:],
                                   vel[1:], valid[1:], resolution)
    for k in range(len(DEGENERATE)):
        np.testing.assert_array_equal(got[k], want[k], err_msg=f"capsule {DEGENERATE[k]}")
    np.testing.assert_array_equal(union[1], want[0])
    np.testing.assert_array_equal(union[2], want[1:].any(axis=0))
    assert want.any(axis=(1, 2)).sum() >= 8  # most of them do cover cells


def test_points_hand_placed_and_non_finite():
    xy = np.array([[1.0, 0.0], [1.0, 0.01], [-0.98, 1.17], [np.inf, -np.inf], [np.nan, 0.0], [-np.inf, np.inf],
                   [1e30, 0.0], [1.25, 0.0], [-1.25, 0.0], [0.0, 0.0]], F32)
    valid = np.ones(len(xy), bool)
    valid[-1] = False
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        grid = maps_np.rasterise_points(xy, valid, 50, 2.5)
    # floor((1.25 - x) / 0.05): (1, 0) and (1, 0.01) -> (5, 25) and (5, 24); (-0.98, 1.17) -> (44, 1);
    # x = +window/2 is row 0; x = -window/2 is outside; the invalid (0, 0) is not drawn
    assert sorted(zip(*np.nonzero(grid), strict=True)) == [(0, 25), (5, 24), (5, 25), (44, 1)]


def _oracle_ldm(maps: np.ndarray) -> np.ndarray:
    out = np.empty(maps.shape, F32)
    for c, m in enumerate(maps):
        out[c] = (ndimage.distance_transform_edt(~m).astype(F32) * F32(1.0 / maps.shape[-1]) if m.any()
                  else F32(np.sqrt(2.0)))
    return out


@pytest.mark.parametrize("shape", [(5, 30, 30), (3, 17, 23), (4, 100, 100), (2, 129, 129)])
def test_ldm_stack_matches_scipy_per_channel(shape):
    rng = np.random.default_rng(shape[1])
    c, h, w = shape
    for trial in range(6):
        maps = rng.random(shape) < rng.choice([0.002, 0.02, 0.3])
        maps[trial % c] = False  # an empty channel, first, in the middle or last
        maps[(trial + 1) % c] = False
        maps[(trial + 1) % c, rng.integers(h), :] = True  # a row: more occupied columns than rows (transposed)
        maps[(trial + 2) % c, :, rng.integers(w)] = True  # a column
        got = maps_np.ldm(maps)
        assert got.dtype == F32 and got.shape == shape
        # scipy's float64 sqrt cast to float32 may round the other way than the float32 sqrt: within an ulp
        np.testing.assert_allclose(got, _oracle_ldm(maps), rtol=2e-7, atol=0)
    np.testing.assert_array_equal(maps_np.ldm(np.zeros(shape, bool)), F32(np.sqrt(2.0)))
