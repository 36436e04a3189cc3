"""Exported policy (numpy forward pass) against the JAX actor."""

from __future__ import annotations

import subprocess
import sys

import jax
import numpy as np
import pytest

from attend_jax.agents.networks import Actor, get_spec
from attend_jax.config import load_config
from attend_jax.policy_io.format import export_policy, load_policy, run_policy


@pytest.mark.parametrize(
    "network, obs_shape",
    [
        ("conv_small", (3, 50, 50)),
        ("conv_small", (3, 38, 38)),  # 38 is not a multiple of the pool factor: edge padding
        ("conv_im2col", (3, 25, 25)),
        ("conv_strided", (3, 25, 25)),
        ("pool_mlp", (3, 50, 50)),
        ("mlp", (37,)),
    ],
)
def test_numpy_policy_matches_jax_actor(tmp_path, network, obs_shape):
    cfg = load_config(None, [f"train.network={network}", "env.user_state=sit"])
    spec = get_spec(network, obs_shape)
    actor = Actor(spec)
    rng = np.random.default_rng(0)
    obs = rng.uniform(0.0, np.sqrt(2.0), (7, *obs_shape)).astype(np.float32)
    params = actor.init(jax.random.PRNGKey(3), obs[:1])
    # Scale the last layer up so the tanh is not in its linear range and the test sees the whole net.
    params = jax.tree_util.tree_map_with_path(
        lambda p, x: x * 300.0 if "out" in jax.tree_util.keystr(p) else x, params
    )
    expected = np.asarray(actor.apply(params, obs))
    assert np.abs(expected).max() > 0.05
    kind = "lid" if len(obs_shape) == 1 else "ldm"
    export_policy(tmp_path, spec, jax.device_get(params), cfg, obs_shape, kind)
    meta, arrays = load_policy(tmp_path)
    np.testing.assert_allclose(run_policy(meta, arrays, obs), expected, atol=1e-5)
    np.testing.assert_allclose(run_policy(meta, arrays, obs[0]), expected[0], atol=1e-5)
    assert meta["input"]["obs_kind"] == kind and meta["input"]["shape"] == list(obs_shape)
    assert meta["user_state"] == "sit"
    assert meta["action"]["action_scale"] == pytest.approx([1.2, np.pi / 2])
    assert all("/" in k for k in arrays)
    assert {k: list(v.shape) for k, v in arrays.items()} == meta["arrays"]


def test_policy_runtime_does_not_import_jax(tmp_path):
    cfg = load_config(None, [])
    spec = get_spec("mlp", (4,))
    params = Actor(spec).init(jax.random.PRNGKey(0), np.zeros((1, 4), np.float32))
    export_policy(tmp_path, spec, jax.device_get(params), cfg, (4,), "lid")
    code = (
        "import sys, numpy as np\n"
        "from attend_jax.policy_io.format import load_policy, run_policy\n"
        f"m, a = load_policy({str(tmp_path)!r})\n"
        "print(run_policy(m, a, np.zeros(4, np.float32)).shape)\n"
        "assert 'jax' not in sys.modules and 'flax' not in sys.modules, 'jax imported'\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "(2,)" in res.stdout
