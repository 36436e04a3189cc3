"""Numpy runtime observations and actor == the JAX ones (issue 7, item 2).

Oracles: the JAX production builders (``attend_jax.obs.maps`` / ``attend_jax.obs.observations``), scipy's EDT and a
brute-force nearest-cell search, and the JAX/flax actor.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import ndimage

from attend_jax.agents.networks import Actor, get_spec
from attend_jax.config import load_config
from attend_jax.obs import maps as maps_jax
from attend_jax.obs import observations as obs_jax
from attend_jax.policy_io.format import export_policy
from attend_jax.runtime import maps_np
from attend_jax.runtime import observations_np as obs_np
from attend_jax.runtime.policy import PolicyRunner

N_BEAMS = 720
K_ALL = 11
RESOLUTIONS = (25, 38, 50, 75, 100)


def random_scenes(rng: np.random.Generator, b: int) -> dict[str, np.ndarray]:
    """A batch of random sensed scenes: most hits and persons near or inside the 2.5 m window."""
    near = rng.uniform(0.05, 2.2, (b, N_BEAMS))
    far = rng.uniform(0.05, 20.0, (b, N_BEAMS))
    ranges = np.where(rng.random((b, N_BEAMS)) < 0.7, near, far).astype(np.float32)
    hit_valid = rng.random((b, N_BEAMS)) < 0.8
    ranges = np.where(hit_valid, ranges, np.float32(20.0))
    c, s = obs_np.beam_dirs(N_BEAMS)
    kind = np.where(hit_valid, rng.integers(1, 4, (b, N_BEAMS)), 0).astype(np.int32)
    height = np.where(hit_valid, rng.uniform(0.3, 2.5, (b, N_BEAMS)), 0.0).astype(np.float32)
    return {
        "ranges": ranges, "hit_kind": kind, "hit_height": height,
        "hit_xy": np.stack([ranges * c, ranges * s], -1), "hit_valid": hit_valid,
        "target_pos": rng.uniform(-1.8, 1.8, (b, 2)).astype(np.float32),
        "target_vel": (rng.normal(0, 0.8, (b, 2)) * (rng.random((b, 1)) < 0.8)).astype(np.float32),
        "target_valid": rng.random(b) < 0.9,
        "others_pos": rng.uniform(-3.0, 3.0, (b, K_ALL, 2)).astype(np.float32),
        "others_vel": rng.normal(0, 0.8, (b, K_ALL, 2)).astype(np.float32),
        "others_valid": rng.random((b, K_ALL)) < 0.5,
    }


def np_inputs(sc: dict[str, np.ndarray], i: int) -> obs_np.ObsInputsNp:
    return obs_np.ObsInputsNp(**{k: v[i] for k, v in sc.items()})


def jax_inputs(sc: dict[str, np.ndarray]) -> obs_jax.ObsInputs:
    return obs_jax.ObsInputs(**{k: jnp.asarray(v) for k, v in sc.items()})


# --------------------------------------------------------------------------------------------------------
# EDT against independent oracles
# --------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("density", [0.0005, 0.01, 0.2, 0.9])
def test_edt_matches_scipy(density):
    rng = np.random.default_rng(1)
    for shape in [(25, 25), (50, 50), (38, 38), (7, 13), (100, 100)]:
        for _ in range(5):
            m = rng.random(shape) < density
            if not m.any():
                m[rng.integers(shape[0]), rng.integers(shape[1])] = True
            got = maps_np.distance_transform(m)
            assert got.dtype == np.float32
            np.testing.assert_array_equal(got, ndimage.distance_transform_edt(~m).astype(np.float32))


def test_edt_brute_force_and_empty():
    m = np.zeros((9, 9), bool)
    assert np.all(np.isinf(maps_np.distance_transform(m)))
    m[2, 3] = m[7, 8] = True
    rr, cc = np.mgrid[0:9, 0:9]
    brute = np.minimum(np.hypot(rr - 2, cc - 3), np.hypot(rr - 7, cc - 8)).astype(np.float32)
    np.testing.assert_array_equal(maps_np.distance_transform(m), brute)
    maps = np.zeros((3, 9, 9), bool)
    maps[0] = m
    out = maps_np.ldm(maps)
    np.testing.assert_allclose(out[0], brute / np.float32(9), rtol=2e-7, atol=0)  # * (1/N): within an ulp
    np.testing.assert_array_equal(out[1:], np.float32(np.sqrt(2.0)))


def test_hand_computed_cells():
    # A hit 1 m straight ahead lands in row floor((1.25 - 1.0) / 0.05) = 5, column 25 (y = 0 -> the centre).
    xy = np.array([[1.0, 0.0], [-0.98, 1.17], [1.25, 0.0], [-1.25, 0.0]], np.float32)
    row, col, inside = maps_np.points_to_cells(xy, 50, 2.5)
    assert (row[0], col[0]) == (5, 25) and inside[0]
    assert (row[1], col[1]) == (44, 1) and inside[1]  # floor(2.23 / 0.05), floor(0.08 / 0.05)
    assert inside[2] and row[2] == 0  # x = +window/2 is in row 0 (half-open window)
    assert not inside[3]  # x = -window/2 is outside


# --------------------------------------------------------------------------------------------------------
# Observations: numpy == JAX, every representation and resolution
# --------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("resolution", RESOLUTIONS)
def test_local_maps_and_ldm_match_jax(resolution):
    b = 150 if resolution <= 50 else 30  # the JAX EDT at N = 100 is O(N^3): keep the test short
    rng = np.random.default_rng(resolution)
    sc = random_scenes(rng, b)

    @jax.jit
    def both(inp):
        maps = jax.vmap(lambda x: maps_jax.local_maps(
            x.hit_xy, x.hit_valid, x.target_pos, x.target_vel, x.target_valid, x.others_pos, x.others_vel,
            x.others_valid, resolution))(inp)
        return maps, jax.vmap(maps_jax.ldm)(maps)

    maps_j, ldm_j = jax.device_get(both(jax_inputs(sc)))
    n_occ = 0
    for i in range(b):
        inp = np_inputs(sc, i)
        m = maps_np.local_maps(inp.hit_xy, inp.hit_valid, inp.target_pos, inp.target_vel, inp.target_valid,
                               inp.others_pos, inp.others_vel, inp.others_valid, resolution)
        np.testing.assert_array_equal(m, maps_j[i], err_msg=f"scene {i}")
        np.testing.assert_array_equal(maps_np.ldm(m), ldm_j[i], err_msg=f"scene {i}")
        np.testing.assert_array_equal(obs_np.lm_observation(inp, resolution), maps_j[i].astype(np.float32))
        n_occ += m.any(axis=(1, 2)).sum()
    assert n_occ > 2 * b  # the scenes do exercise occupied channels


@pytest.mark.parametrize("kind", ["lid", "oi"])
def test_lid_oi_match_jax(kind):
    b = 500
    sc = random_scenes(np.random.default_rng(7), b)
    fn = jax.jit(jax.vmap(lambda x: obs_jax.build_observation(kind, x)))
    want = np.asarray(fn(jax_inputs(sc)))
    got = np.stack([obs_np.build_observation(kind, np_inputs(sc, i), want.shape[1:]) for i in range(b)])
    assert got.shape == want.shape and got.dtype == np.float32
    if kind == "lid":
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    else:
        # float32 atan2 may differ by an ulp between XLA and numpy: allow a handful of boundary pixels.
        assert np.count_nonzero(got != want) <= 1e-6 * got.size + 2
        assert want.sum() > 0.05 * want.size


# --------------------------------------------------------------------------------------------------------
# Actor: numpy runtime == flax, 1,000 random observations per exported representation / resolution
# --------------------------------------------------------------------------------------------------------

ACTOR_CASES = [("ldm", n) for n in RESOLUTIONS] + [("lm", 50), ("oi", 0), ("lid", 0)]


def _export(tmp_path, kind: str, resolution: int, state: str = "walk", seed: int = 0, big_out: bool = True):
    network = {"lid": "mlp"}.get(kind, "conv_small")
    cfg = load_config(None, [f"train.network={network}", f"env.user_state={state}", f"obs.resolution={resolution or 50}",
                             f"obs.kind={kind}"])
    shape = obs_jax.observation_shape(kind, resolution or 50, N_BEAMS, 5, 32, 360)
    spec = get_spec(network, shape)
    actor = Actor(spec)
    params = actor.init(jax.random.PRNGKey(seed), np.zeros((1, *shape), np.float32))
    if big_out:  # push the tanh out of its linear range so the whole net is visible in the output
        params = jax.tree_util.tree_map_with_path(
            lambda p, x: x * 300.0 if "out" in jax.tree_util.keystr(p) else x, params)
    export_policy(tmp_path, spec, jax.device_get(params), cfg, shape, kind)
    return actor, params, shape


@pytest.mark.parametrize("kind, resolution", ACTOR_CASES)
def test_numpy_actor_matches_jax_actor(tmp_path, kind, resolution):
    actor, params, shape = _export(tmp_path, kind, resolution)
    hi = np.sqrt(2.0) if kind == "ldm" else 1.0
    obs = np.random.default_rng(3).uniform(0.0, hi, (1000, *shape)).astype(np.float32)
    if kind in ("lm", "oi"):
        obs = (obs > 0.7).astype(np.float32)
    want = np.asarray(jax.jit(actor.apply)(params, obs))
    assert np.abs(want).max() > 0.05
    runner = PolicyRunner.load(tmp_path)
    np.testing.assert_allclose(runner.act_batch(obs), want, atol=1e-5, rtol=0)
    np.testing.assert_allclose(runner.act(obs[0]), want[0], atol=1e-5, rtol=0)


# --------------------------------------------------------------------------------------------------------
# The ego-motion channel (obs.ego_motion): numpy == JAX, and both == a brute-force geometric oracle
# --------------------------------------------------------------------------------------------------------


def _brute_ego(cmd, n: int, front: float = 0.3, mark: float = 0.1, t_pred: float = 1.0, samples: int = 4001):
    """Cells whose centre lies within ``mark`` of the densely sampled exact arc of the front point."""
    v, w = float(cmd[0]), float(cmd[1])
    t = np.linspace(0.0, t_pred, samples)
    th = w * t
    if abs(w) < 1e-9:
        x, y = v * t, np.zeros_like(t)
    else:
        x, y = v / w * np.sin(th), v / w * (1.0 - np.cos(th))
    px, py = x + front * np.cos(th), y + front * np.sin(th)
    cell = 2.5 / n
    cx = 1.25 - (np.arange(n) + 0.5) * cell  # row centres (x)
    cy = 1.25 - (np.arange(n) + 0.5) * cell  # column centres (y)
    d2 = (cx[:, None, None] - px) ** 2 + (cy[None, :, None] - py) ** 2
    return d2.min(-1) <= mark**2


@pytest.mark.parametrize("resolution", [25, 50, 100])
def test_ego_motion_map_numpy_equals_jax_and_the_arc(resolution):
    rng = np.random.default_rng(resolution)
    cmds = np.concatenate([rng.uniform([-0.3, -1.6], [1.2, 1.6], (200, 2)),
                           [[0.0, 0.0], [1.2, 0.0], [0.0, 1.57], [0.0, -1.57], [0.5, 1e-8]]]).astype(np.float32)
    want = np.asarray(jax.jit(jax.vmap(lambda c: maps_jax.ego_motion_map(c, resolution, 2.5, 1.0, 0.3, 0.1, 5)))(
        jnp.asarray(cmds)))
    for i, c in enumerate(cmds):
        np.testing.assert_array_equal(maps_np.ego_motion_map(c, resolution, 2.5, 1.0, 0.3, 0.1, 5), want[i])
    # five chords of the arc: against the exact arc, only cells at the mark's edge (the chord's sagitta,
    # <= 1.6 cm here) may differ; straight commands are exact
    for i, c in enumerate(cmds[:40]):
        brute = _brute_ego(c, resolution)
        assert np.count_nonzero(brute != want[i]) <= max(2, 0.25 * brute.sum()), f"cmd {c}"
    # straight ahead: exact, except that at N = 25 two columns of cell centres lie exactly mark_m (0.1 m)
    # from the line, where float rounding decides
    ties = 2 * resolution if resolution == 25 else 0
    assert np.count_nonzero(want[-4] != _brute_ego([1.2, 0.0], resolution)) <= ties
    assert want[-3].any() and not np.array_equal(want[-3], want[-2])  # turning left differs from right
    assert not np.array_equal(want[-5], want[-4])  # at rest differs from driving


def test_ego_observation_numpy_equals_jax():
    sc = random_scenes(np.random.default_rng(11), 60)
    sc["robot_cmd"] = np.random.default_rng(12).uniform([-0.3, -1.6], [1.2, 1.6], (60, 2)).astype(np.float32)
    ego = (0.3, 0.1, 5)
    for kind in ("ldm", "lm"):
        want = np.asarray(jax.jit(jax.vmap(lambda x, k=kind: obs_jax.build_observation(k, x, resolution=50, ego=ego)))(
            jax_inputs(sc)))
        assert want.shape == (60, 4, 50, 50) == (60,) + obs_jax.observation_shape(kind, 50, N_BEAMS, 5, 32, 360, True)
        got = np.stack([obs_np.build_observation(kind, np_inputs(sc, i), (4, 50, 50)) for i in range(60)])
        np.testing.assert_array_equal(got[:, 3], want[:, 3])
        # channels 0-2 go through the whole jitted builder here, where XLA may round a hit point lying on a
        # cell edge the other way than numpy (test_local_maps_and_ldm_match_jax checks them cell for cell)
        assert np.count_nonzero(got[:, :3] != want[:, :3]) <= 1e-4 * got[:, :3].size
        # the first three channels are the plain maps
        plain = np.asarray(jax.jit(jax.vmap(lambda x, k=kind: obs_jax.build_observation(k, x, resolution=50)))(
            jax_inputs(sc)))
        np.testing.assert_array_equal(want[:, :3], plain)
