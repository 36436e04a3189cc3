"""ONNX export (issue 7, item 4): onnxruntime == the JAX actor to 1e-5; the script writes one file per policy."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import onnx
import onnxruntime as ort
import pytest

from attend_jax.agents.networks import Actor, get_spec
from attend_jax.config import load_config
from attend_jax.policy_io.format import export_policy
from attend_jax.policy_io.onnx import build_model, export_onnx, export_tree

REPO = Path(__file__).resolve().parents[2]


def _export(out: Path, network: str, kind: str, shape: tuple[int, ...], state: str = "walk", seed: int = 0):
    cfg = load_config(None, [f"train.network={network}", f"env.user_state={state}"])
    spec = get_spec(network, shape)
    actor = Actor(spec)
    params = actor.init(jax.random.PRNGKey(seed), np.zeros((1, *shape), np.float32))
    # a large last layer drives the tanh out of its linear range, so every layer shows in the output
    params = jax.tree_util.tree_map_with_path(
        lambda p, x: x * 300.0 if "out" in jax.tree_util.keystr(p) else x, params)
    export_policy(out, spec, jax.device_get(params), cfg, shape, kind)
    return actor, params


@pytest.mark.parametrize(
    "network, kind, shape",
    [
        ("conv_small", "ldm", (3, 50, 50)),
        ("conv_small", "ldm", (3, 38, 38)),  # edge padding before the pool
        ("conv_small", "ldm", (4, 50, 50)),  # obs.ego_motion: the own-motion channel
        ("conv_small", "oi", (3, 32, 360)),
        ("conv_strided", "lm", (3, 25, 25)),  # overlapping strided convs
        ("pool_mlp", "ldm", (3, 75, 75)),
        ("mlp", "lid", (744,)),
    ],
)
def test_onnxruntime_matches_jax_actor(tmp_path, network, kind, shape):
    actor, params = _export(tmp_path, network, kind, shape)
    path = export_onnx(tmp_path)
    model = onnx.load(str(path))
    onnx.checker.check_model(model)
    meta = {p.key: p.value for p in model.metadata_props}
    assert meta["obs_kind"] == kind and json.loads(meta["action_scale"]) == pytest.approx([1.2, np.pi / 2])
    obs = np.random.default_rng(1).uniform(0.0, 1.4, (100, *shape)).astype(np.float32)
    want = np.asarray(actor.apply(params, obs))
    assert np.abs(want).max() > 0.05
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = sess.run(["action"], {"obs": obs})[0]
    assert got.shape == (100, 2) and got.dtype == np.float32
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)
    np.testing.assert_allclose(sess.run(["action"], {"obs": obs[:1]})[0], want[:1], atol=1e-5, rtol=0)


def test_unknown_layer_is_rejected():
    meta = {"input": {"shape": [4], "obs_kind": "lid"}, "layers": [{"type": "lstm"}],
            "action": {"action_scale": [1.2, 1.57]}}
    with pytest.raises(ValueError, match="lstm"):
        build_model(meta, {})


def test_script_writes_one_onnx_per_state(tmp_path):
    for state in ("walk", "sit"):
        _export(tmp_path / state, "mlp", "lid", (744,), state=state, seed=len(state))
    res = subprocess.run([sys.executable, str(REPO / "scripts/export_onnx.py"), str(tmp_path), "--check"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    lines = [json.loads(x) for x in res.stdout.splitlines()]
    assert [Path(x["onnx"]) for x in lines] == [tmp_path / "sit/policy.onnx", tmp_path / "walk/policy.onnx"]
    assert all(x["max_abs_diff"] < 1e-5 for x in lines)
    assert export_tree(tmp_path) == [tmp_path / "sit/policy.onnx", tmp_path / "walk/policy.onnx"]
    bad = subprocess.run([sys.executable, str(REPO / "scripts/export_onnx.py"), str(tmp_path / "nothing")],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.startswith("error:")
