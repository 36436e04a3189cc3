"""The numpy actor (PolicyRunner's preallocated im2col plan) == the flax actor, for every architecture.

Oracle: the JAX/flax ``Actor`` of :mod:`attend_jax.agents.networks` on random observations, exported through
the production exporter.  The shapes are small but pick the corner cases of the plan: a pool whose edge
padding reaches the conv (19 -> 10 -> 2 patches over padded row 19), a pool of 5 whose padding reaches the
flatten (pool_mlp at 23 x 23), convs with kernel != stride on a conv's HWC output (conv_strided, conv3x32,
conv_im2col), a non-square map, and the LID MLP.
"""

from __future__ import annotations

from types import SimpleNamespace

import jax
import numpy as np
import pytest

from attend_jax.agents.networks import Actor, get_spec
from attend_jax.policy_io.format import export_policy, load_policy
from attend_jax.runtime.policy import PolicyRunner

CASES = [
    ("conv_small", (3, 19, 19)),
    ("conv_small32", (4, 20, 20)),
    ("pool_mlp", (3, 23, 23)),
    ("conv_strided", (3, 20, 20)),
    ("conv3x32", (3, 11, 11)),
    ("conv_im2col", (3, 20, 28)),
    ("mlp", (40,)),
]


def _export(tmp_path, network: str, shape: tuple[int, ...], seed: int = 0):
    spec = get_spec(network, shape)
    actor = Actor(spec)
    params = actor.init(jax.random.PRNGKey(seed), np.zeros((1, *shape), np.float32))
    # push the tanh out of its linear range so that the whole net is visible in the output
    params = jax.tree_util.tree_map_with_path(
        lambda p, x: x * 300.0 if "out" in jax.tree_util.keystr(p) else x, params)
    kind = "lid" if len(shape) == 1 else "ldm"
    cfg = SimpleNamespace(train=SimpleNamespace(network=network),
                          obs=SimpleNamespace(resolution=shape[-1], window_m=2.5, t_pred_s=1.0, ego_mark_m=0.1,
                                              ego_segments=5),
                          robot=SimpleNamespace(v_max=1.2, w_max=np.pi / 2, radius=0.3),
                          env=SimpleNamespace(user_state="walk"))
    export_policy(tmp_path, spec, jax.device_get(params), cfg, shape, kind)
    return actor, params


@pytest.mark.parametrize("network, shape", CASES)
def test_policy_runner_matches_flax_actor(tmp_path, network, shape):
    actor, params = _export(tmp_path, network, shape)
    obs = np.random.default_rng(3).uniform(0.0, 1.4, (7, *shape)).astype(np.float32)
    want = np.asarray(jax.jit(actor.apply)(params, obs))
    assert np.abs(want).max() > 0.05
    runner = PolicyRunner.load(tmp_path)
    got = runner.act_batch(obs)
    assert got.shape == (7, 2) and got.dtype == np.float32
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)
    for i in range(3):  # the single-observation plan, reused call after call
        np.testing.assert_allclose(runner.act(obs[i]), want[i], atol=1e-5, rtol=0)
    np.testing.assert_allclose(runner.act_batch(obs[:1]), want[:1], atol=1e-5, rtol=0)
    np.testing.assert_allclose(runner.act_batch(obs[2:5]), want[2:5], atol=1e-5, rtol=0)  # a new batch size
    np.testing.assert_allclose(runner.command(obs[1]), want[1].astype(np.float64) * [1.2, np.pi / 2], atol=2e-5)
    # float64 input is cast, as the runtime may hand it over
    np.testing.assert_allclose(runner.act(obs[0].astype(np.float64)), want[0], atol=1e-5, rtol=0)


def test_results_are_not_the_runners_buffers(tmp_path):
    _export(tmp_path, "conv_small", (3, 19, 19))
    runner = PolicyRunner.load(tmp_path)
    obs = np.random.default_rng(0).uniform(0.0, 1.4, (2, 3, 19, 19)).astype(np.float32)
    a0, c0, b0 = runner.act(obs[0]), runner.command(obs[0]), runner.act_batch(obs)
    keep = a0.copy(), c0.copy(), b0.copy()
    runner.act(obs[1])
    runner.command(obs[1])
    runner.act_batch(obs[::-1])
    for was, now in zip(keep, (a0, c0, b0), strict=True):
        np.testing.assert_array_equal(was, now)
    assert not np.array_equal(a0, runner.act(obs[1]))


def test_bad_observation_shape_names_it(tmp_path):
    _export(tmp_path, "conv_small", (3, 19, 19))
    runner = PolicyRunner.load(tmp_path)
    with pytest.raises(ValueError, match=r"obs of shape \(3, 19, 20\).*input.shape wants \(3, 19, 19\)"):
        runner.act(np.zeros((3, 19, 20), np.float32))
    with pytest.raises(ValueError, match=r"obs of shape \(3, 19, 19\).*\('B', 3, 19, 19\)"):
        runner.act_batch(np.zeros((3, 19, 19), np.float32))


def test_bad_layer_table_names_the_layer(tmp_path):
    _export(tmp_path, "conv_small", (3, 19, 19))
    meta, arrays = load_policy(tmp_path)
    bad = {**meta, "layers": [*meta["layers"][:2], {"type": "maxpool"}, *meta["layers"][2:]]}
    with pytest.raises(ValueError, match=r"layers\[2\] \(maxpool\): unknown layer type"):
        PolicyRunner(bad, arrays)
    bad = {**meta, "layers": [{**meta["layers"][0], "activation": "gelu"}, *meta["layers"][1:]]}
    with pytest.raises(ValueError, match=r"layers\[0\] \(to_hwc\): unknown activation 'gelu'"):
        PolicyRunner(bad, arrays)
    conv = meta["layers"][2]
    short = {**arrays, conv["kernel"]: arrays[conv["kernel"]][:, :, :2]}  # 2 input channels for a 3-channel map
    with pytest.raises(ValueError, match=r"layers\[2\] \(conv2d\): kernel params/trunk/conv1_kernel of shape"):
        PolicyRunner(meta, short)
