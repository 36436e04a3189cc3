"""The culled JAX raycaster against the float64 brute-force oracle (reference.raycast_np)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from raycast_scenes import MAX_RANGE, MIN_RANGE, N_BEAMS
from raycast_scenes import ambiguous as _ambiguous
from raycast_scenes import check as _check
from raycast_scenes import pad as _pad
from raycast_scenes import scene as _scene
from reference import raycast_np

from attend_jax.sensing import lidar

_jcast = jax.jit(lidar.raycast, static_argnums=(3,))  # n_beams static; one compile per shape


@pytest.fixture(scope="module")
def cast():
    return jax.jit(lambda p, w, d, wm, dm: lidar.raycast(p, w, d, N_BEAMS, MAX_RANGE, wm, dm, MIN_RANGE))


def test_random_scenes_match_oracle(cast):
    rng = np.random.default_rng(0)
    for _ in range(12):
        pose, walls, discs = _scene(rng)
        wp, wm, dp, dm, ws, ds = _pad(walls, discs, rng)
        r, h = cast(jnp.asarray(pose, jnp.float32), jnp.asarray(wp, jnp.float32), jnp.asarray(dp, jnp.float32),
                    jnp.asarray(wm), jnp.asarray(dm))
        _check(r, h, pose, walls, discs, ws, ds)


def test_shared_world_unbatched_walls():
    """vmap with walls shared by all envs (in_axes None) gives the same as per-env calls."""
    rng = np.random.default_rng(2)
    _, walls, discs = _scene(rng)
    poses = jnp.asarray(np.stack([_scene(rng)[0] for _ in range(3)]), jnp.float32)
    w, d = jnp.asarray(walls, jnp.float32), jnp.asarray(discs, jnp.float32)
    rb, hb = jax.jit(jax.vmap(lambda p: lidar.raycast(p, w, d, 90, MAX_RANGE)))(poses)
    for i in range(3):
        r1, h1 = _jcast(poses[i], w, d, 90, MAX_RANGE)
        np.testing.assert_allclose(rb[i], r1, atol=1e-5)
        assert np.mean(np.asarray(hb[i]) == np.asarray(h1)) > 0.98


def test_hand_cases():
    walls = np.array([[2.0, -5.0, 2.0, 5.0]])  # wall x = 2
    discs = np.array([[0.0, 3.0, 0.5], [-4.0, 0.25, 0.25]])  # beam 180 deg grazes the second disc's rim at y=0
    r, h = _jcast(jnp.zeros(3), walls, discs, 4, 10.0)
    np.testing.assert_allclose(r, [2.0, 2.5, 4.0, 10.0], atol=1e-5)
    assert list(np.asarray(h)) == [0, 1, 2, -1]
    # a rotated, translated sensor: the wall now at 1 m straight behind (yaw pi)
    r, h = _jcast(jnp.array([1.0, 0.0, math.pi]), walls, discs, 4, 10.0)
    np.testing.assert_allclose(r[2], 1.0, atol=1e-5)
    assert int(h[2]) == 0


def test_empty_world_and_masks():
    r, h = _jcast(jnp.array([1.0, 2.0, 0.3]), np.zeros((0, 4)), np.zeros((0, 3)), 64, 15.0)
    assert np.all(np.asarray(r) == 15.0) and np.all(np.asarray(h) == -1)
    # every slot masked: nothing is hit even though the geometry surrounds the sensor
    walls = np.array([[1.0, -1.0, 1.0, 1.0], [-1.0, -1.0, -1.0, 1.0]])
    discs = np.array([[0.0, 1.0, 0.3]])
    r, h = _jcast(jnp.zeros(3), walls, discs, 64, 15.0, np.zeros(2, bool), np.zeros(1, bool))
    assert np.all(np.asarray(r) == 15.0) and np.all(np.asarray(h) == -1)
    # the masked first wall is ignored, the second still hit
    r, h = _jcast(jnp.zeros(3), walls, discs, 4, 15.0, np.array([False, True]), np.zeros(1, bool))
    assert int(h[2]) == 1 and abs(float(r[2]) - 1.0) < 1e-5 and int(h[0]) == -1


def test_inside_disc_and_beyond_range():
    discs = np.array([[5.0, 0.0, 1.0], [0.1, 0.0, 0.5]])
    r, h = _jcast(jnp.zeros(3), np.zeros((0, 4)), discs, 8, 20.0, min_range=0.05)
    assert np.all(np.asarray(r) == np.float32(0.05)) and np.all(np.asarray(h) == 1)
    r_ref, h_ref = raycast_np(np.zeros(3), np.zeros((0, 4)), discs, 8, 20.0, 0.05)
    np.testing.assert_allclose(r, r_ref) and np.testing.assert_array_equal(h, h_ref)
    # a wall farther than max_range is not reported
    r, h = _jcast(jnp.zeros(3), np.array([[25.0, -1.0, 25.0, 1.0]]), np.zeros((0, 3)), 4, 20.0)
    assert float(r[0]) == 20.0 and int(h[0]) == -1


def test_raycast_points():
    pts, valid = lidar.raycast_points(jnp.zeros(3), jnp.array([1.0, 2.0, 3.0, 4.0]),
                                      jnp.array([0, -1, 2, 3], jnp.int32), 4)
    np.testing.assert_allclose(pts, [[1, 0], [0, 2], [-3, 0], [0, -4]], atol=1e-6)
    assert list(np.asarray(valid)) == [True, False, True, True]


def _env_like(rng: np.random.Generator, n_people: int):
    """A 30 m x 20 m hall with a partition and corridor walls, pillars, and people 0.3-3 m around the robot
    (touching it, overlapping each other, some beyond a wall); returns pose, walls, discs (float32-exact)."""
    walls = np.array([[0, 0, 30, 0], [30, 0, 30, 20], [30, 20, 0, 20], [0, 20, 0, 0], [14, 0, 14, 9],
                      [14, 11, 14, 20], [14, 8.5, 27.5, 8.5], [27.5, 8.5, 27.5, 20], [14, 11.5, 24.5, 11.5],
                      [24.5, 11.5, 24.5, 20]], float)
    pillars = np.array([[4, 5, 0.3], [9, 5, 0.3], [4, 15, 0.3], [9, 15, 0.3], [20, 11.1, 0.2],
                        [8, 1.4, 0.25], [13.2, 16, 0.25]])
    pose = np.array([rng.uniform(1.5, 12.5), rng.uniform(1.5, 18.5), rng.uniform(-np.pi, np.pi)])
    d = rng.uniform(0.3 + 0.25, 3.0, n_people)
    a = rng.uniform(-np.pi, np.pi, n_people)
    people = np.stack([pose[0] + d * np.cos(a), pose[1] + d * np.sin(a), np.full(n_people, 0.25)], 1)
    f32 = lambda x: x.astype(np.float32).astype(np.float64)  # noqa: E731
    return f32(pose), f32(walls), f32(np.concatenate([pillars, people]))


def test_env_like_scenes_with_padding_match_oracle():
    """The env's layout: 16 wall slots (10 real, zero padding), 12 static slots (7 real) + 12 person slots
    (some inactive, their rows left at live-looking positions), people near the robot, vmapped with the walls
    shared by the batch (in_axes None) as ``sim.sense`` does."""
    rng = np.random.default_rng(5)
    s_pad, n_static, n_people = 16, 12, 12
    poses, dpad, dmask, scenes = [], [], [], []
    for _ in range(8):
        pose, walls, discs = _env_like(rng, n_people)
        active = rng.random(n_people) < 0.7
        static = np.zeros((n_static, 3))
        static[:7] = discs[:7]
        d_all = np.concatenate([static, discs[7:]])
        m_all = np.concatenate([np.arange(n_static) < 7, active])
        poses.append(pose), dpad.append(d_all), dmask.append(m_all)
        scenes.append((pose, walls, d_all[m_all], np.flatnonzero(m_all)))
    wp = np.zeros((s_pad, 4))
    wp[:10] = scenes[0][1]
    wm = np.arange(s_pad) < 10
    f = jax.jit(jax.vmap(lambda p, d, dm: lidar.raycast(p, jnp.asarray(wp, jnp.float32), d, N_BEAMS, MAX_RANGE,
                                                        jnp.asarray(wm), dm, MIN_RANGE)))
    r, h = f(jnp.asarray(np.stack(poses), jnp.float32), jnp.asarray(np.stack(dpad), jnp.float32),
             jnp.asarray(np.stack(dmask)))
    for i, (pose, walls, discs, ds) in enumerate(scenes):
        r_ref, h_ref = raycast_np(pose, walls, discs, N_BEAMS, MAX_RANGE, MIN_RANGE)
        slot = np.concatenate([np.arange(10), s_pad + ds])
        h_ref = np.where(h_ref >= 0, slot[np.maximum(h_ref, 0)], -1)
        amb = _ambiguous(pose, walls, discs)
        ri, hi = np.asarray(r[i]), np.asarray(h[i])
        assert np.all(np.abs(ri - r_ref)[~amb] <= 1e-4), np.abs(ri - r_ref)[~amb].max()
        assert np.mean(hi[~amb] == h_ref[~amb]) > 0.995
        assert np.any((hi >= s_pad + n_static) & ~amb)  # the near people are actually seen


@pytest.mark.parametrize("n_beams", [359, 362])
def test_odd_beam_counts_and_many_slots(n_beams):
    """Odd beam counts (no reversed-beam pairing) and > 32 slots of each kind (several packed-key groups),
    against the oracle."""
    rng = np.random.default_rng(n_beams)
    a = rng.uniform(-8, 8, (40, 2))
    ang = rng.uniform(0, 2 * np.pi, 40)
    walls = np.concatenate([a, a + rng.uniform(0.3, 6, (40, 1)) * np.stack([np.cos(ang), np.sin(ang)], 1)], 1)
    discs = np.concatenate([rng.uniform(-8, 8, (45, 2)), rng.uniform(0.1, 0.6, (45, 1))], 1)
    pose = np.array([0.3, -0.2, 0.7])
    walls, discs = walls.astype(np.float32).astype(np.float64), discs.astype(np.float32).astype(np.float64)
    r, h = _jcast(jnp.asarray(pose, jnp.float32), jnp.asarray(walls, jnp.float32),
                  jnp.asarray(discs, jnp.float32), n_beams, MAX_RANGE, min_range=MIN_RANGE)
    r_ref, h_ref = raycast_np(pose, walls, discs, n_beams, MAX_RANGE, MIN_RANGE)
    ang_b = pose[2] + 2 * np.pi * np.arange(n_beams) / n_beams
    marks = np.concatenate([np.arctan2(walls[:, 1] - pose[1], walls[:, 0] - pose[0]),
                            np.arctan2(walls[:, 3] - pose[1], walls[:, 2] - pose[0])])
    dd = np.hypot(discs[:, 0] - pose[0], discs[:, 1] - pose[1])
    bear = np.arctan2(discs[:, 1] - pose[1], discs[:, 0] - pose[0])
    half = np.arcsin(np.clip(discs[:, 2] / dd, 0, 1))
    marks = np.concatenate([marks, bear - half, bear + half])
    amb = (np.abs((ang_b[:, None] - marks[None, :] + np.pi) % (2 * np.pi) - np.pi) < 1e-4).any(1)
    r, h = np.asarray(r), np.asarray(h)
    if np.any(dd < discs[:, 2]):  # sensor inside a disc: the whole scan is min_range
        np.testing.assert_array_equal(h, h_ref)
    assert np.all(np.abs(r - r_ref)[~amb] <= 1e-4), np.abs(r - r_ref)[~amb].max()
    assert np.mean(h[~amb] == h_ref[~amb]) > 0.99
    assert np.any(h[~amb] >= 32) and np.any(h[~amb] >= 40 + 32)  # second groups actually win beams


def test_reversed_beam_pairs_hand_case():
    """4 beams, one wall and one disc behind the sensor and in front: each beam of a reversed pair gets its own
    primitive (the pairing must not leak a hit into the opposite beam)."""
    walls = np.array([[3.0, -1.0, 3.0, 1.0]])  # ahead (beam 0) only
    discs = np.array([[-2.0, 0.0, 0.5], [0.0, -4.0, 0.5]])  # behind (beam 2), right (beam 3)
    r, h = _jcast(jnp.zeros(3), walls, discs, 4, 10.0)
    np.testing.assert_allclose(r, [3.0, 10.0, 1.5, 3.5], atol=1e-5)
    assert list(np.asarray(h)) == [0, -1, 1, 2]
