"""One exported policy as numpy ops: the robot runtime's actor (no JAX import).

:class:`PolicyRunner` reads ``policy.json`` + ``policy.npz`` (written by :func:`attend_jax.policy_io.format.export_policy`),
resolves the layer table once into numpy callables and maps an observation to a normalised action in [-1, 1]
and a command (v m/s, omega rad/s).  It also carries what the manifest says about the observation the policy was
trained on (kind, shape, map geometry, the ego-motion and route channels), which
:class:`attend_jax.runtime.runtime.AttendantRuntime` uses to build that observation.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from attend_jax.policy_io.format import load_policy
from attend_jax.runtime.observations_np import ObsParams

F32 = np.float32


def _relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, F32(0.0))


class PolicyRunner:
    """One exported policy: ``policy.json`` + ``policy.npz`` compiled into a list of numpy ops.

    Same function as :func:`attend_jax.policy_io.format.run_policy`, but the layer table is resolved once, and a
    convolution with ``kernel == stride`` (the ``patch`` convs of ``conv_small``) is an exact reshape +
    matmul instead of a sliding-window einsum.
    """

    def __init__(self, meta: dict[str, Any], arrays: dict[str, np.ndarray], path: Path | None = None) -> None:
        self.meta = meta
        self.path = path
        self.input_shape: tuple[int, ...] = tuple(meta["input"]["shape"])
        self.obs_kind: str = meta["input"]["obs_kind"]
        self.action_scale = np.asarray(meta["action"]["action_scale"], np.float64)  # (2,) m/s, rad/s
        self.user_state: str | None = meta.get("user_state")
        self.ego: dict[str, Any] | None = meta["input"].get("ego_motion")  # the 4th map channel's geometry
        self.route: dict[str, Any] | None = meta["input"].get("route_hint")  # the route channel's length
        acc = meta["action"].get("acc_limits")  # (m/s^2, rad/s^2) of the controller it was trained behind
        self.acc_limits: tuple[float, float] | None = None if acc is None else (float(acc[0]), float(acc[1]))
        self._ops = [self._compile(layer, arrays) for layer in meta["layers"]]

    def obs_params(self, base: ObsParams) -> ObsParams:
        """``base`` (the runtime config's observation parameters) with the map geometry this policy was trained
        on, where its ``policy.json`` records it: ``input.window_m``, ``input.t_pred_s`` (else the ego
        channel's ``t_pred_s``), the ego channel's front / mark / segments and the route channel's length
        (``input.route_hint``; none = no route channel, whatever ``base`` says).  Manifests written before a
        field existed keep ``base``'s value for it."""
        inp, ego, kw = self.meta["input"], self.ego, {}
        if inp.get("window_m") is not None:
            kw["window_m"] = float(inp["window_m"])
        t_pred = inp.get("t_pred_s", ego.get("t_pred_s") if ego else None)
        if t_pred is not None:
            kw["t_pred_s"] = float(t_pred)
        if ego is not None:
            kw.update(ego_front_m=float(ego["front_m"]), ego_mark_m=float(ego["mark_m"]),
                      ego_segments=int(ego["segments"]))
        kw["route_hint_m"] = float(self.route["length_m"]) if self.route else 0.0
        return replace(base, **kw)

    @classmethod
    def load(cls, path: str | Path) -> PolicyRunner:
        meta, arrays = load_policy(path)
        return cls(meta, arrays, Path(path))

    @staticmethod
    def _compile(layer: dict[str, Any], arrays: dict[str, np.ndarray]):
        t = layer["type"]
        act = {"relu": _relu, "tanh": np.tanh, None: None}[layer.get("activation")]
        if t == "to_hwc":
            op = lambda x: x.transpose(0, 2, 3, 1)  # noqa: E731
        elif t == "avg_pool":
            f = int(layer["factor"])

            def op(x: np.ndarray, f: int = f) -> np.ndarray:
                b, h, w, c = x.shape
                ph, pw = (-h) % f, (-w) % f
                if ph or pw:
                    x = np.pad(x, ((0, 0), (0, ph), (0, pw), (0, 0)), mode="edge")
                # sum then scale: the same mean to float32 rounding (<< the 1e-5 parity), several times faster
                y = x.reshape(b, (h + ph) // f, f, (w + pw) // f, f, c).sum(axis=4).sum(axis=2)
                return y * F32(1.0 / (f * f))
        elif t == "conv2d":
            kern = np.asarray(arrays[layer["kernel"]], F32)  # (k, k, C, F) HWIO
            bias = np.asarray(arrays[layer["bias"]], F32)
            k, s = kern.shape[0], int(layer["stride"])
            if k == s:
                flat = kern.reshape(-1, kern.shape[-1])  # rows in (kh, kw, c) order

                def op(x: np.ndarray) -> np.ndarray:
                    b, h, w, c = x.shape
                    ho, wo = (h - k) // k + 1, (w - k) // k + 1
                    p = x[:, : ho * k, : wo * k].reshape(b, ho, k, wo, k, c).transpose(0, 1, 3, 2, 4, 5)
                    return p.reshape(b, ho, wo, k * k * c) @ flat + bias
            else:

                def op(x: np.ndarray) -> np.ndarray:
                    win = np.lib.stride_tricks.sliding_window_view(x, (k, k), axis=(1, 2))[:, ::s, ::s]
                    return np.einsum("bhwcij,ijcf->bhwf", win, kern, optimize=True) + bias
        elif t == "flatten":
            op = lambda x: x.reshape(x.shape[0], -1)  # noqa: E731
        elif t == "dense":
            kern = np.asarray(arrays[layer["kernel"]], F32)
            bias = np.asarray(arrays[layer["bias"]], F32)
            op = lambda x, kern=kern, bias=bias: x @ kern + bias  # noqa: E731
        else:
            raise ValueError(f"policy.json: unknown layer type {t!r}")
        if act is None:
            return op
        return lambda x, op=op, act=act: act(op(x))

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """obs (B, *input_shape) float32 -> normalised actions (B, 2) float32 in [-1, 1]."""
        x = np.asarray(obs, F32)
        for op in self._ops:
            x = op(x)
        return x.astype(F32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """obs (*input_shape,) -> normalised action (2,) float32 in [-1, 1]."""
        return self.act_batch(np.asarray(obs, F32)[None])[0]

    def command(self, obs: np.ndarray) -> np.ndarray:
        """obs -> (v m/s, omega rad/s) float64 (2,) = action * action_scale."""
        return self.act(obs).astype(np.float64) * self.action_scale
