"""Export of the trained actor as ``policy.npz`` + ``policy.json``, and a numpy-only forward pass.

``policy.npz`` holds flat float32 arrays named by their path in the actor's parameter tree
(``params/trunk/conv1_kernel``, ``params/hidden/kernel``, ...).  ``policy.json`` describes the network
so that a robot runtime can run it without JAX:

* ``input``: observation kind (``ldm`` | ``lm`` | ``lid`` | ``oi``), shape, layout (``CHW`` for maps, ``N``
  for LID vectors), dtype float32, value range, map resolution N and window side in metres;
* ``layers``: in execution order; ``to_hwc`` (maps only: transpose CHW -> HWC), ``avg_pool`` (factor f,
  bottom/right edge padding to a multiple of f), ``conv2d`` (HWIO kernel, stride, VALID padding),
  ``flatten`` (row-major H, W, C), ``dense`` (kernel (in, out), bias), each with its ``activation``
  (``relu`` | ``tanh``) and the output shape;
* ``action``: the network outputs ``a in [-1, 1]^2``; the command is ``a * action_scale`` =
  ``(v [m/s], omega [rad/s])``;
* ``user_state``: the scenario the policy was trained for.

This module imports only numpy and json; :func:`run_policy` is what a runtime calls.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

FORMAT_VERSION = 1


def _flatten(tree: Any, prefix: str = "") -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for k, v in tree.items():
        name = f"{prefix}/{k}" if prefix else str(k)
        if isinstance(v, dict) or hasattr(v, "items"):
            out.update(_flatten(v, name))
        else:
            out[name] = np.asarray(v, np.float32)
    return out


def layer_table(spec: Any, obs_shape: tuple[int, ...]) -> list[dict[str, Any]]:
    """The ``layers`` list of policy.json for a ``networks.NetSpec`` (duck-typed: ``trunk``, ``head_hidden``)."""
    layers: list[dict[str, Any]] = []
    if spec.map_input:
        c, h, w = obs_shape
        shape: list[int] = [h, w, c]
        layers.append({"type": "to_hwc", "output_shape": list(shape)})
    else:
        shape = list(obs_shape)
    for i, layer in enumerate(spec.trunk):
        kind = layer["kind"]
        if kind == "pool":
            f = layer["factor"]
            shape = [math.ceil(shape[0] / f), math.ceil(shape[1] / f), shape[2]]
            layers.append(
                {"type": "avg_pool", "factor": f, "padding": "edge_bottom_right", "output_shape": shape}
            )
        elif kind == "conv":
            k, s = layer["kernel"], layer["stride"]
            shape = [(shape[0] - k) // s + 1, (shape[1] - k) // s + 1, layer["features"]]
            layers.append(
                {
                    "type": "conv2d",
                    "kernel": f"params/trunk/conv{i}_kernel",
                    "bias": f"params/trunk/conv{i}_bias",
                    "layout": "HWIO",
                    "stride": s,
                    "padding": "VALID",
                    "activation": "relu",
                    "output_shape": shape,
                }
            )
        elif kind == "flatten":
            shape = [math.prod(shape)]
            layers.append({"type": "flatten", "order": "HWC", "output_shape": shape})
        elif kind == "dense":
            shape = [layer["features"]]
            layers.append(
                {
                    "type": "dense",
                    "kernel": f"params/trunk/dense{i}/kernel",
                    "bias": f"params/trunk/dense{i}/bias",
                    "activation": "relu",
                    "output_shape": shape,
                }
            )
    if len(shape) != 1:
        shape = [math.prod(shape)]
        layers.append({"type": "flatten", "order": "HWC", "output_shape": shape})
    layers.append(
        {
            "type": "dense",
            "kernel": "params/hidden/kernel",
            "bias": "params/hidden/bias",
            "activation": "relu",
            "output_shape": [spec.head_hidden],
        }
    )
    layers.append(
        {
            "type": "dense",
            "kernel": "params/out/kernel",
            "bias": "params/out/bias",
            "activation": "tanh",
            "output_shape": [2],
        }
    )
    return layers


_RANGES = {"ldm": [0.0, math.sqrt(2.0)], "lm": [0.0, 1.0], "oi": [0.0, 1.0], "lid": None}


def export_policy(
    out_dir: str | Path, spec: Any, actor_params: Any, cfg: Any, obs_shape: tuple[int, ...], obs_kind: str
) -> tuple[Path, Path]:
    """Write ``policy.npz`` and ``policy.json`` into ``out_dir``; returns their paths.

    actor_params: the actor's flax variables (``{"params": {...}}``), jax or numpy arrays.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    arrays = _flatten(actor_params)
    npz = out / "policy.npz"
    np.savez(npz, **arrays)
    route = bool(getattr(cfg.obs, "route_hint", False)) and obs_kind == "ldm"
    meta = {
        "format_version": FORMAT_VERSION,
        "network": getattr(cfg.train, "network", None),
        "input": {
            "obs_kind": obs_kind,
            "shape": list(obs_shape),
            "layout": "CHW" if len(obs_shape) == 3 else "N",
            "dtype": "float32",
            "range": _RANGES.get(obs_kind),
            "resolution": cfg.obs.resolution if len(obs_shape) == 3 else None,
            "window_m": cfg.obs.window_m if len(obs_shape) == 3 else None,
            # s, the horizon of the persons' swept capsules in the map channels (obs.t_pred_s; None for a
            # duck-typed cfg without it: the runtime then keeps its own)
            "t_pred_s": getattr(cfg.obs, "t_pred_s", None) if obs_kind in ("ldm", "lm") else None,
            # obs.ego_motion: channel 3 is the robot's own motion at the command it executes
            "ego_motion": ({"front_m": cfg.robot.radius, "mark_m": cfg.obs.ego_mark_m,
                            "segments": cfg.obs.ego_segments, "t_pred_s": cfg.obs.t_pred_s}
                           if len(obs_shape) == 3 and obs_shape[0] - int(route) == 4 else None),
            # obs.route_hint: the last channel is the distance to the user's route ahead, cut at length_m
            # along the path (the runtime needs the route's waypoints, robot frame)
            "route_hint": {"length_m": cfg.obs.route_hint_m} if route else None,
        },
        "layers": layer_table(spec, tuple(obs_shape)),
        "action": {
            "size": 2,
            "names": ["v", "omega"],
            "units": ["m/s", "rad/s"],
            "action_scale": [cfg.robot.v_max, cfg.robot.w_max],
            # robot.acc_v_max / acc_w_max when set: the policy's output is a goal velocity that the robot's
            # controller approaches at these limits [m/s^2, rad/s^2] (the runtime's safety layer applies them)
            "acc_limits": ([cfg.robot.acc_v_max, cfg.robot.acc_w_max]
                           if getattr(cfg.robot, "acc_v_max", 0.0) > 0.0 or getattr(cfg.robot, "acc_w_max", 0.0) > 0.0
                           else None),
        },
        "user_state": cfg.env.user_state,
        "arrays": {k: list(v.shape) for k, v in arrays.items()},
    }
    js = out / "policy.json"
    js.write_text(json.dumps(meta, indent=2))
    return npz, js


def load_policy(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Load ``(meta, arrays)`` from a directory holding policy.json + policy.npz (or either file's path)."""
    p = Path(path)
    d = p if p.is_dir() else p.parent
    meta = json.loads((d / "policy.json").read_text())
    with np.load(d / "policy.npz") as z:
        arrays = {k: z[k] for k in z.files}
    return meta, arrays


def _conv2d_valid(x: np.ndarray, kernel: np.ndarray, stride: int) -> np.ndarray:
    """x (B, H, W, C), kernel (k, k, C, F): sliding windows + einsum."""
    k = kernel.shape[0]
    win = np.lib.stride_tricks.sliding_window_view(x, (k, k), axis=(1, 2))[:, ::stride, ::stride]
    return np.einsum("bhwcij,ijcf->bhwf", win, kernel, optimize=True)


def run_policy(meta: dict[str, Any], arrays: dict[str, np.ndarray], obs: np.ndarray) -> np.ndarray:
    """Numpy forward pass: obs (B, *input.shape) or (*input.shape,) float32 -> normalised actions (B, 2)
    or (2,) in [-1, 1].  Multiply by ``meta["action"]["action_scale"]`` for (v m/s, omega rad/s)."""
    x = np.asarray(obs, np.float32)
    single = x.shape == tuple(meta["input"]["shape"])
    if single:
        x = x[None]
    for layer in meta["layers"]:
        t = layer["type"]
        if t == "to_hwc":
            x = x.transpose(0, 2, 3, 1)
        elif t == "avg_pool":
            f = layer["factor"]
            b, h, w, c = x.shape
            ph, pw = (-h) % f, (-w) % f
            x = np.pad(x, ((0, 0), (0, ph), (0, pw), (0, 0)), mode="edge")
            x = x.reshape(b, (h + ph) // f, f, (w + pw) // f, f, c).mean(axis=(2, 4))
        elif t == "conv2d":
            x = _conv2d_valid(x, arrays[layer["kernel"]], layer["stride"]) + arrays[layer["bias"]]
        elif t == "flatten":
            x = x.reshape(x.shape[0], -1)
        elif t == "dense":
            x = x @ arrays[layer["kernel"]] + arrays[layer["bias"]]
        else:
            raise ValueError(f"policy.json: unknown layer type {t!r}")
        act = layer.get("activation")
        if act == "relu":
            x = np.maximum(x, 0.0)
        elif act == "tanh":
            x = np.tanh(x)
    x = x.astype(np.float32)
    return x[0] if single else x
