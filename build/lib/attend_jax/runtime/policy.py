"""One exported policy as numpy ops: the robot runtime's actor (no JAX import).

:class:`PolicyRunner` reads ``policy.json`` + ``policy.npz`` (written by :func:`attend_jax.policy_io.format.export_policy`),
resolves the layer table once into numpy callables and maps an observation to a normalised action in [-1, 1]
and a command (v m/s, omega rad/s).  It also carries what the manifest says about the observation the policy was
trained on (kind, shape, map geometry, the ego-motion and route channels), which
:class:`attend_jax.runtime.runtime.AttendantRuntime` uses to build that observation.

How the layer table is run (the same function as :func:`attend_jax.policy_io.format.run_policy`; the two
differ only in float32 summation order, ~1e-7 here, far inside the 1e-5 of ``tests/runtime``):

* every tensor lives in a preallocated float32 buffer ``(B, n + 1)`` whose last element is a constant 1, so each
  linear layer is ONE matmul against its weights with the bias appended as a last row (no separate bias add);
* ``to_hwc`` moves no data: the tensor stays in its CHW storage and the layers that read it index it as HWC;
* ``avg_pool`` is f - 1 contiguous row additions and f - 1 strided column additions; its 1 / f^2 is folded
  into the next linear layer's weights (exact for f = 2: a power of two);
* ``conv2d`` (any kernel and stride) is one im2col gather (``np.take`` with an index table built at load
  time, which also does the CHW -> HWC reordering) into a ``(B, P, k k C + 1)`` buffer and one matmul;
* ``flatten`` moves no data either: a flatten of a CHW tensor permutes the next dense layer's weight rows.

At one observation this is ~10 numpy calls; ``scripts/bench_runtime.py`` measures it against onnxruntime.
The buffers make a runner not re-entrant: one runner per thread.  numpy's matmul goes to the BLAS, which
threads a large enough product: the runtime sets no thread count (that is process-wide state; the bench sets
``OPENBLAS_NUM_THREADS=1`` before numpy loads, and a process pinned to one core runs one BLAS thread anyway).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from attend_jax.policy_io.format import load_policy
from attend_jax.runtime.observations_np import ObsParams

F32 = np.float32
_ACTIVATIONS = ("relu", "tanh", None)


@dataclass(frozen=True)
class _Pool:
    """Sum over non-overlapping f x f cells (the mean's 1 / f^2 sits in the next linear layer)."""

    f: int
    lead: int  # storage axes before the rows, merged: C for a CHW tensor, 1 for HWC
    rows: int  # H after edge padding (a multiple of f)
    row_len: int  # storage elements per row: W (CHW) or W * C (HWC), after edge padding
    inner: int  # storage elements per cell of a row: 1 (CHW) or C (HWC)
    pad_idx: np.ndarray | None  # (lead * rows * row_len,) intp: the edge-padded tensor gathered from the input
    n_out: int  # elements of the pooled tensor


@dataclass(frozen=True)
class _Linear:
    """``act(x @ kernel + bias)`` as one matmul against ``weight`` = [kernel; bias] on the 1-extended input."""

    weight: np.ndarray  # (K + 1, F) float32: kernel rows in the order the gather / storage yields, bias last
    cols: np.ndarray | None  # (P, K + 1) intp im2col gather into the input's storage (+ its constant); None: dense
    act: str | None  # "relu" | "tanh" | None

    @property
    def n_out(self) -> int:
        return (1 if self.cols is None else self.cols.shape[0]) * self.weight.shape[1]


@dataclass(frozen=True)
class _Map:
    """A (H, W, C) tensor held in CHW (``chw``) or HWC storage."""

    h: int
    w: int
    c: int
    chw: bool

    @property
    def size(self) -> int:
        return self.h * self.w * self.c

    def index(self, y: np.ndarray, x: np.ndarray, ch: np.ndarray) -> np.ndarray:
        """Storage offset of the element (row y, column x, channel ch) (broadcasting int arrays)."""
        if self.chw:
            return (ch * self.h + y) * self.w + x
        return (y * self.w + x) * self.c + ch


@dataclass(frozen=True)
class _Vec:
    """An (n,) tensor; ``perm[s]`` is the HWC-flatten position of storage element s (None: the identity)."""

    n: int
    perm: np.ndarray | None = None


def compile_layers(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> list[_Pool | _Linear]:
    """The layer table of ``policy.json`` as pools and linear layers (weights reordered, pool scales folded).

    Raises ``ValueError`` naming the layer for an unknown type or activation, or a shape that does not fit."""
    shape = tuple(int(s) for s in meta["input"]["shape"])
    cur: _Map | _Vec | tuple[int, ...] = _Vec(shape[0]) if len(shape) == 1 else shape  # raw CHW until to_hwc
    stages: list[_Pool | _Linear] = []
    scale = 1.0  # pending 1 / f^2 of the pools since the last linear layer
    for i, layer in enumerate(meta["layers"]):
        t, act = layer["type"], layer.get("activation")
        where = f"policy.json: layers[{i}] ({t})"
        if act not in _ACTIVATIONS:
            raise ValueError(f"{where}: unknown activation {act!r}")
        if t == "to_hwc":
            if not isinstance(cur, tuple):
                raise ValueError(f"{where}: needs the (C, H, W) map input, got {cur}")
            cur = _Map(cur[1], cur[2], cur[0], chw=True)
        elif t == "avg_pool":
            if not isinstance(cur, _Map):
                raise ValueError(f"{where}: needs an (H, W, C) tensor, got {cur}")
            f = int(layer["factor"])
            hp, wp = math.ceil(cur.h / f), math.ceil(cur.w / f)
            pad_idx = None
            if (hp * f, wp * f) != (cur.h, cur.w):  # edge padding at the bottom / right: clamp the indices
                padded = _Map(hp * f, wp * f, cur.c, cur.chw)
                y, x, ch = np.meshgrid(np.arange(padded.h), np.arange(padded.w), np.arange(cur.c), indexing="ij")
                order = np.empty(padded.size, np.intp)
                order[padded.index(y, x, ch).ravel()] = cur.index(np.minimum(y, cur.h - 1),
                                                                  np.minimum(x, cur.w - 1), ch).ravel()
                pad_idx = order
            out = _Map(hp, wp, cur.c, cur.chw)
            stages.append(_Pool(f, cur.c if cur.chw else 1, hp * f, wp * f * (1 if cur.chw else cur.c),
                                1 if cur.chw else cur.c, pad_idx, out.size))
            scale /= f * f
            cur = out
        elif t == "conv2d":
            kern = np.asarray(arrays[layer["kernel"]], F32)  # (k, k, C, F) HWIO
            bias = np.asarray(arrays[layer["bias"]], F32)
            s = int(layer["stride"])
            if not isinstance(cur, _Map) or kern.ndim != 4 or kern.shape[2] != cur.c or kern.shape[0] > min(cur.h, cur.w):
                raise ValueError(f"{where}: kernel {layer['kernel']} of shape {kern.shape} does not fit {cur}")
            k = kern.shape[0]
            ho, wo = (cur.h - k) // s + 1, (cur.w - k) // s + 1
            oy, ox = np.divmod(np.arange(ho * wo), wo)  # (P,) output cell, row-major
            i, j, ch = (a.ravel() for a in np.meshgrid(np.arange(k), np.arange(k), np.arange(cur.c), indexing="ij"))
            cols = np.empty((ho * wo, k * k * cur.c + 1), np.intp)
            cols[:, :-1] = cur.index(oy[:, None] * s + i, ox[:, None] * s + j, ch)  # (i, j, c) = HWIO row order
            cols[:, -1] = cur.size  # the constant 1 after the tensor
            stages.append(_Linear(_with_bias(kern.reshape(-1, kern.shape[3]) * F32(scale), bias), cols, act))
            scale, cur = 1.0, _Map(ho, wo, kern.shape[3], chw=False)
        elif t == "flatten":
            if isinstance(cur, _Map):
                perm = None
                if cur.chw:
                    ch, y, x = np.meshgrid(np.arange(cur.c), np.arange(cur.h), np.arange(cur.w), indexing="ij")
                    perm = ((y * cur.w + x) * cur.c + ch).ravel()
                cur = _Vec(cur.size, perm)
            elif isinstance(cur, tuple):  # a raw CHW input flattened as stored
                cur = _Vec(math.prod(cur))
        elif t == "dense":
            kern = np.asarray(arrays[layer["kernel"]], F32)  # (in, out)
            bias = np.asarray(arrays[layer["bias"]], F32)
            if not isinstance(cur, _Vec) or kern.ndim != 2 or kern.shape[0] != cur.n:
                raise ValueError(f"{where}: kernel {layer['kernel']} of shape {kern.shape} does not fit {cur}")
            if cur.perm is not None:
                kern = kern[cur.perm]
            stages.append(_Linear(_with_bias(kern * F32(scale), bias), None, act))
            scale, cur = 1.0, _Vec(kern.shape[1])
        else:
            raise ValueError(f"{where}: unknown layer type {t!r}")
    if not stages or not isinstance(stages[-1], _Linear) or not isinstance(cur, _Vec):
        raise ValueError("policy.json: the layers must end in a dense layer")
    return stages


def _with_bias(kernel: np.ndarray, bias: np.ndarray) -> np.ndarray:
    if bias.shape != (kernel.shape[1],):
        raise ValueError(f"policy.json: bias of shape {bias.shape} for a kernel of shape {kernel.shape}")
    return np.ascontiguousarray(np.concatenate([kernel, bias[None]], axis=0), F32)


def _buffer(b: int, n: int) -> np.ndarray:
    """(b, n + 1) float32 with the constant 1 in the last column."""
    buf = np.zeros((b, n + 1), F32)
    buf[:, n] = 1.0
    return buf


def _sum_slices(ops: list, parts: list[np.ndarray], dst: np.ndarray) -> None:
    """Append the ops writing ``parts[0] + parts[1] + ...`` (left to right) into ``dst``."""
    if len(parts) == 1:
        ops.append(partial(np.copyto, dst, parts[0]))
        return
    ops.append(partial(np.add, parts[0], parts[1], out=dst))
    for part in parts[2:]:
        ops.append(partial(np.add, dst, part, out=dst))


class _Plan:
    """The stages bound to preallocated buffers for a batch of ``b``: ``run(obs) -> (b, n_out) view``."""

    def __init__(self, stages: list[_Pool | _Linear], input_shape: tuple[int, ...], b: int) -> None:
        n_in = math.prod(input_shape)
        self.b = b
        self.inbuf = _buffer(b, n_in)
        self.in_view = self.inbuf[:, :n_in].reshape(b, *input_shape, copy=False)
        ops: list[Callable[[], object]] = []
        src, n = self.inbuf, n_in
        for st in stages:
            out = _buffer(b, st.n_out)
            (self._pool if isinstance(st, _Pool) else self._linear)(st, src, n, out, ops)
            src, n = out, st.n_out
        self.ops = ops
        self.out = src[:, :n]

    @staticmethod
    def _pool(st: _Pool, src: np.ndarray, n: int, out: np.ndarray, ops: list) -> None:
        b, f = src.shape[0], st.f
        x = src[:, :n]
        if st.pad_idx is not None:
            padded = np.empty((b, st.pad_idx.shape[0]), F32)
            ops.append(partial(np.take, x, st.pad_idx, axis=1, out=padded, mode="clip"))
            x = padded
        # rows: (b, lead, H/f, f, row_len) -> (b, lead, H/f, row_len), contiguous slices
        x5 = x.reshape(b, st.lead, st.rows // f, f, st.row_len, copy=False)
        rows = np.empty((b, st.lead, st.rows // f, st.row_len), F32)
        _sum_slices(ops, [x5[:, :, :, k] for k in range(f)], rows)
        # columns: (b, lead H/f, W/f, f, inner) -> (b, lead H/f, W/f, inner)
        r5 = rows.reshape(b, st.lead * (st.rows // f), st.row_len // (f * st.inner), f, st.inner, copy=False)
        dst = out[:, : st.n_out].reshape(r5.shape[:3] + (st.inner,), copy=False)
        _sum_slices(ops, [r5[:, :, :, k] for k in range(f)], dst)

    @staticmethod
    def _linear(st: _Linear, src: np.ndarray, n: int, out: np.ndarray, ops: list) -> None:
        b, m = src.shape[0], st.n_out
        w = st.weight
        if st.cols is not None:  # im2col: (b, P, K + 1) @ (K + 1, F)
            cols = np.empty((b, *st.cols.shape), F32)
            if b == 1:  # 1-D gather into a 2-D buffer: no batch axis to step over
                ops.append(partial(np.take, src[0], st.cols, out=cols[0], mode="clip"))
            else:
                ops.append(partial(np.take, src, st.cols, axis=1, out=cols, mode="clip"))
            lhs, shape = cols, (b, st.cols.shape[0], w.shape[1])
        else:
            lhs, shape = src, (b, m)
        dst = out[:, :m].reshape(shape, copy=False)
        if b == 1:  # the 1-row views are contiguous: the BLAS writes straight into the buffer
            ops.append(partial(np.matmul, lhs, w, out=dst))
        else:  # a strided out= would leave the BLAS path: contiguous product, then copy
            tmp = np.empty(shape, F32)
            ops.append(partial(np.matmul, lhs, w, out=tmp))
            ops.append(partial(np.copyto, dst, tmp))
        view = out[:, :m]
        if st.act == "relu":
            ops.append(partial(np.maximum, view, F32(0.0), out=view))
        elif st.act == "tanh":
            ops.append(partial(np.tanh, view, out=view))

    def run(self, obs: np.ndarray) -> np.ndarray:
        np.copyto(self.in_view, obs)
        for op in self.ops:
            op()
        return self.out


class PolicyRunner:
    """One exported policy: ``policy.json`` + ``policy.npz`` compiled into preallocated numpy ops (module
    docstring).  Same function as :func:`attend_jax.policy_io.format.run_policy`."""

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
        self._stages = compile_layers(meta, arrays)
        self._one = _Plan(self._stages, self.input_shape, 1)  # the control loop's single observation
        self._batch: _Plan | None = None  # the last batch size act_batch saw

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

    def _check(self, x: np.ndarray, batched: bool) -> None:
        want = self.input_shape if not batched else ("B", *self.input_shape)
        if x.ndim != len(self.input_shape) + batched or x.shape[batched:] != self.input_shape:
            raise ValueError(f"policy input: obs of shape {x.shape}, policy.json input.shape wants {want}")

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """obs (B, *input_shape) float32 -> normalised actions (B, 2) float32 in [-1, 1] (a new array)."""
        x = np.asarray(obs)
        self._check(x, True)
        b = x.shape[0]
        if b == 1:
            return self._one.run(x).copy()
        if self._batch is None or self._batch.b != b:
            self._batch = _Plan(self._stages, self.input_shape, b)
        return self._batch.run(x).copy()

    def act(self, obs: np.ndarray) -> np.ndarray:
        """obs (*input_shape,) -> normalised action (2,) float32 in [-1, 1] (a new array)."""
        x = np.asarray(obs)
        self._check(x, False)
        return self._one.run(x)[0].copy()

    def command(self, obs: np.ndarray) -> np.ndarray:
        """obs -> (v m/s, omega rad/s) float64 (2,) = action * action_scale."""
        x = np.asarray(obs)
        self._check(x, False)
        return self._one.run(x)[0] * self.action_scale  # float32 * float64 -> a new float64 array
