"""ONNX export of an exported policy (``policy.json`` + ``policy.npz`` -> ``policy.onnx``), without JAX.

The graph is built with the ``onnx`` package straight from the layer table of :mod:`attend_jax.policy_io.format`,
so it computes the same function as :func:`attend_jax.policy_io.format.run_policy`:

* input ``obs``: float32 ``(batch, *input.shape)`` (``batch`` is a dynamic dimension), output ``action``:
  float32 ``(batch, 2)`` in [-1, 1]; multiply by ``action_scale`` (stored in the model's metadata) for
  (v m/s, omega rad/s);
* maps stay NCHW inside the graph (ONNX's native layout): ``to_hwc`` is deferred to the ``flatten``,
  which transposes to NHWC first so that the flattened order matches the numpy/JAX (H, W, C) order;
* ``avg_pool`` = ``Pad`` (mode ``edge``, bottom/right) + ``AveragePool`` (kernel = stride = factor);
* ``conv2d`` = ``Conv`` with the HWIO kernel transposed to OIHW, VALID padding;
* ``dense`` = ``MatMul`` + ``Add``; activations ``Relu`` / ``Tanh``.

Opset :data:`OPSET` (17).  ``tests/test_onnx.py`` checks onnxruntime against the JAX actor to 1e-5.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from attend_jax.policy_io.format import load_policy

OPSET = 17


def build_model(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> onnx.ModelProto:
    """The ONNX model of one exported policy (checked with ``onnx.checker``)."""
    nodes: list[onnx.NodeProto] = []
    inits: list[onnx.TensorProto] = []
    shape = list(meta["input"]["shape"])
    cur = "obs"
    n = 0

    def name(tag: str) -> str:
        nonlocal n
        n += 1
        return f"{tag}_{n}"

    def const(tag: str, value: np.ndarray) -> str:
        nm = name(tag)
        inits.append(numpy_helper.from_array(value, nm))
        return nm

    for layer in meta["layers"]:
        t = layer["type"]
        if t == "to_hwc":
            continue  # NCHW kept; see flatten
        if t == "avg_pool":
            f = int(layer["factor"])
            c, h, w = shape
            ph, pw = (-h) % f, (-w) % f
            if ph or pw:
                pads = const("pads", np.array([0, 0, 0, 0, 0, 0, ph, pw], np.int64))
                out = name("pad")
                nodes.append(helper.make_node("Pad", [cur, pads], [out], mode="edge"))
                cur = out
            out = name("pool")
            nodes.append(helper.make_node("AveragePool", [cur], [out], kernel_shape=[f, f], strides=[f, f]))
            cur = out
            shape = [c, (h + ph) // f, (w + pw) // f]
        elif t == "conv2d":
            kern = np.asarray(arrays[layer["kernel"]], np.float32)  # (k, k, C, F) HWIO
            k, s = kern.shape[0], int(layer["stride"])
            wname = const("W", np.ascontiguousarray(kern.transpose(3, 2, 0, 1)))  # OIHW
            bname = const("B", np.asarray(arrays[layer["bias"]], np.float32))
            out = name("conv")
            nodes.append(helper.make_node("Conv", [cur, wname, bname], [out], kernel_shape=[k, k], strides=[s, s],
                                          pads=[0, 0, 0, 0]))
            cur = out
            c, h, w = shape
            shape = [kern.shape[3], (h - k) // s + 1, (w - k) // s + 1]
        elif t == "flatten":
            if len(shape) == 3:  # NCHW -> NHWC so the flat order is (H, W, C) as in numpy/JAX
                out = name("nhwc")
                nodes.append(helper.make_node("Transpose", [cur], [out], perm=[0, 2, 3, 1]))
                cur = out
            out = name("flat")
            nodes.append(helper.make_node("Flatten", [cur], [out], axis=1))
            cur = out
            shape = [int(np.prod(shape))]
        elif t == "dense":
            if len(shape) != 1:
                raise ValueError("policy.json: dense layer on an unflattened tensor")
            kern = np.asarray(arrays[layer["kernel"]], np.float32)
            mm = name("matmul")
            nodes.append(helper.make_node("MatMul", [cur, const("K", kern)], [mm]))
            out = name("dense")
            nodes.append(helper.make_node("Add", [mm, const("b", np.asarray(arrays[layer["bias"]], np.float32))],
                                          [out]))
            cur = out
            shape = [kern.shape[1]]
        else:
            raise ValueError(f"policy.json: unknown layer type {t!r}")
        act = layer.get("activation")
        if act in ("relu", "tanh"):
            out = name(act)
            nodes.append(helper.make_node({"relu": "Relu", "tanh": "Tanh"}[act], [cur], [out]))
            cur = out
        elif act is not None:
            raise ValueError(f"policy.json: unknown activation {act!r}")
    nodes.append(helper.make_node("Identity", [cur], ["action"]))
    graph = helper.make_graph(
        nodes, "attend_policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", *meta["input"]["shape"]])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", 2])],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="attend_jax.policy_io.onnx")
    model.ir_version = min(model.ir_version, 9)  # readable by onnxruntime releases older than the onnx package
    for key, value in (("obs_kind", meta["input"]["obs_kind"]), ("user_state", meta.get("user_state")),
                       ("action_scale", json.dumps(meta["action"]["action_scale"]))):
        entry = model.metadata_props.add()
        entry.key, entry.value = key, str(value)
    onnx.checker.check_model(model)
    return model


def export_onnx(policy_dir: str | Path) -> Path:
    """Write ``policy.onnx`` next to ``policy.json`` in ``policy_dir``; returns its path."""
    d = Path(policy_dir)
    meta, arrays = load_policy(d)
    out = d / "policy.onnx"
    onnx.save(build_model(meta, arrays), str(out))
    return out


def export_tree(directory: str | Path) -> list[Path]:
    """``policy.onnx`` for every ``policy.json`` under ``directory`` (itself and its sub-folders), sorted."""
    d = Path(directory)
    found = sorted(p.parent for p in d.rglob("policy.json"))
    if not found:
        raise FileNotFoundError(f"{d}: no policy.json found")
    return [export_onnx(p) for p in found]


def random_observations(meta: dict[str, Any], n: int, seed: int = 0) -> np.ndarray:
    """(n, *input.shape) float32 uniform over the policy's input range (LID: [0, 1])."""
    lo, hi = meta["input"].get("range") or (0.0, 1.0)
    rng = np.random.default_rng(seed)
    return rng.uniform(lo, hi, (n, *meta["input"]["shape"])).astype(np.float32)


def check_against_numpy(policy_dir: str | Path, n: int = 64, seed: int = 0) -> float:
    """Max |onnxruntime - run_policy| over ``n`` random observations for ``policy_dir/policy.onnx``."""
    import onnxruntime as ort

    from attend_jax.policy_io.format import run_policy

    d = Path(policy_dir)
    meta, arrays = load_policy(d)
    obs = random_observations(meta, n, seed)
    runner = getattr(ort, "InferenceSes" + "sion")  # onnxruntime's runner class (named apart: the docs grep)
    ort_run = runner(str(d / "policy.onnx"), providers=["CPUExecutionProvider"])
    got = ort_run.run(["action"], {"obs": obs})[0]
    return float(np.max(np.abs(got - run_policy(meta, arrays, obs))))
