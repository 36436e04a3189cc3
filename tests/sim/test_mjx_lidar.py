"""mjx.ray LIDAR against the analytic raycast (attend_jax.sensing.lidar, itself checked against a float64 brute force).

1. Sites at the robot centre, 541 rays per 270 deg site (every ray is exactly a 0.5 deg centre beam): the
   merged scan equals the analytic centre scan wherever both hit the same primitive, to 1e-3 m.  The only
   modelled difference is the wall boxes' half thickness t = 0.2 mm, read as t / cos(a) at incidence a; beams
   with cos(a) < 0.25 (error bound 0.8 mm + float32) are left out of the range check, not of the hit check.
2. Corner sites (the real layout, 1081 rays each) in a convex box room: the merged range of centre beam k
   is a real wall point whose bearing from the centre is within half a beam of beam k, so it must lie between
   the min and max of the analytic centre range over bearings [phi_k - pi/720, phi_k + pi/720] (sampled 16
   times per beam), widened by the largest change between neighbouring samples and 1e-3 m (wall thickness).
   In a convex room no beam may be empty.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from mjx_worlds import box, room  # noqa: E402

from attend_jax.sensing import lidar  # noqa: E402
from attend_jax.sim.mjx import MJXBackend  # noqa: E402
from attend_jax.sim.mjx.lidar import mjx_raycast, site_off_axis  # noqa: E402
from attend_jax.sim.world import WorldSizes  # noqa: E402

N_BEAMS = 720


_JITS: dict = {}


def _scan(be: MJXBackend, pose, ppl, active, n_site_beams: int):
    """One scan; the jitted reset + raycast are cached per backend so parametrised cases compile once."""
    key = (id(be), n_site_beams)
    if key not in _JITS:
        _JITS[key] = (jax.jit(be.reset), jax.jit(lambda d: mjx_raycast(be, d, N_BEAMS, 20.0, 0.05, n_site_beams)))
    reset, cast = _JITS[key]
    d = reset(jnp.asarray(pose, jnp.float32), jnp.asarray(ppl, jnp.float32), jnp.asarray(active))
    return [np.asarray(x) for x in cast(d)]


@pytest.fixture(scope="module")
def centre_backend():
    w = room()
    sizes = WorldSizes(max_walls=len(w.walls), max_discs=len(w.all_discs()))  # unpadded = analytic layout
    return w, MJXBackend(w, max_people=2, sizes=sizes, lrf_at_centre=True)


@pytest.mark.parametrize("case", ["static", "people"])
def test_centre_sites_match_analytic(centre_backend, case: str) -> None:
    w, be = centre_backend
    pose = np.array([2.0, 3.0, 0.3])
    ppl = np.array([[4.0, 4.0], [3.0, 1.5]])
    active = np.array([case == "people"] * 2)
    rng, kind, hit = _scan(be, pose, ppl, active, 541)
    discs = w.all_discs()[:, :3]
    if case == "people":
        discs = np.concatenate([discs, np.c_[ppl, np.full(2, 0.25)]])
    ra, ha = (np.asarray(x) for x in lidar.raycast(jnp.asarray(pose, jnp.float32), jnp.asarray(w.walls, jnp.float32),
                                                    jnp.asarray(discs, jnp.float32), N_BEAMS, 20.0, min_range=0.05))
    same = hit == ha
    assert same.mean() > 0.99  # only beams through a primitive's exact edge may differ
    # wall incidence: cos(a) = |n . u| for the hit wall's normal n and the beam direction u
    phi = pose[2] + 2 * np.pi * np.arange(N_BEAMS) / N_BEAMS
    u = np.stack([np.cos(phi), np.sin(phi)], 1)
    n_walls = len(w.walls)
    seg = w.walls[np.clip(ha, 0, n_walls - 1)]
    t = seg[:, 2:] - seg[:, :2]
    normal = np.stack([-t[:, 1], t[:, 0]], 1) / np.linalg.norm(t, axis=1, keepdims=True)
    cos_inc = np.abs(np.sum(normal * u, 1))
    check = same & ((ha >= n_walls) | (cos_inc > 0.25))
    assert check.sum() > 600
    assert np.abs(rng - ra)[check].max() < 1e-3
    expect_kind = np.where(ha < 0, 0, np.where(ha < n_walls + len(w.all_discs()), 1,
                                               np.where(ha == n_walls + len(w.all_discs()), 2, 3)))
    np.testing.assert_array_equal(kind[same], expect_kind[same])
    if case == "people":
        assert (kind == 2).any() and (kind == 3).any()


def test_corner_sites_merge_in_box_room() -> None:
    w = box()
    be = MJXBackend(w, max_people=1)
    pose = np.array([4.0, 3.0, 0.7])
    rng, kind, hit = _scan(be, pose, np.zeros((1, 2)), np.zeros(1, bool), 1081)
    assert (kind == 1).all()  # convex room: every beam has a return, all on walls
    sub = 16
    fine, _ = lidar.raycast(jnp.asarray(pose, jnp.float32), jnp.asarray(w.walls, jnp.float32),
                            jnp.zeros((0, 3), jnp.float32), N_BEAMS * sub, 20.0)
    fine = np.asarray(fine, np.float64)
    # window of beam k: fine beams sub*k - sub/2 .. sub*k + sub/2 (wrapping)
    idx = (sub * np.arange(N_BEAMS)[:, None] + np.arange(-sub // 2, sub // 2 + 1)[None, :]) % (N_BEAMS * sub)
    win = fine[idx]
    slack = np.abs(np.diff(win, axis=1)).max(axis=1) + 1e-3
    assert (rng >= win.min(axis=1) - slack).all()
    assert (rng <= win.max(axis=1) + slack).all()


def test_site_preference_is_nearest_axis() -> None:
    """Hand values: the front-left LRF faces +45 deg, the rear-right one -135 deg (robot frame)."""
    be = MJXBackend(box(), max_people=1)
    off = site_off_axis(be, 8)  # beams at 0, 45, ..., 315 deg
    np.testing.assert_allclose(np.degrees(off[0]), [45, 0, 45, 90, 135, 180, 135, 90], atol=1e-9)
    np.testing.assert_allclose(np.degrees(off[1]), [135, 180, 135, 90, 45, 0, 45, 90], atol=1e-9)
    assert math.isclose(be.spec.lrf_fov, 1.5 * math.pi)
