"""Actor and critic networks (paper Fig. 8 in spirit), built from a declarative layer list.

An architecture is a named :class:`NetSpec`: a feature *trunk* (a tuple of layer dicts) followed by a
head.  The actor head is ``dense(h) -> relu -> dense(2) -> tanh``; its output ``a in [-1, 1]^2`` is the
normalised command (the env, and the exported policy's ``action_scale``, turn it into
``v = a0 * v_max`` m/s and ``omega = a1 * omega_max`` rad/s, SPEC "Robot").  The critic has its own trunk
(same layers, separate weights), concatenates the action after the trunk (as in Fig. 8) and ends in
``dense(h) -> relu -> dense(1)`` with a linear output, since Q-values are unbounded.

Observations arrive channel-first, ``(B, C, N, N)`` float32 for the map kinds (ldm / lm / oi) or
``(B, n)`` for LID.  Maps are transposed once to NHWC because XLA:CPU's convolutions and our reshape
based pooling/patching are laid out for it.

Layer kinds (all pure functions of the params, mirrored in numpy by :mod:`attend_jax.policy_io.format`):

* ``pool``   : ``{"kind": "pool", "factor": f}`` average pooling over non-overlapping f x f cells.  A map
  whose side is not a multiple of f is first padded at its bottom/right by edge replication (for LDM,
  edge replication continues the distance field smoothly; the pooled cell then averages real and
  replicated values).  No weights.
* ``conv``   : ``{"kind": "conv", "features": F, "kernel": k, "stride": s, "impl": "patch"|"im2col"|"xla"}``,
  VALID padding, ReLU.  Kernel stored HWIO ``(k, k, C_in, F)``, bias ``(F,)``.  ``patch`` requires
  ``k == s`` and is an exact reshape + matmul (no duplication); ``im2col`` extracts overlapping patches
  and multiplies; ``xla`` calls ``lax.conv_general_dilated``.  All three compute the same function.
* ``flatten``: NHWC -> ``(B, H*W*C)`` in row-major (H, W, C) order.
* ``dense``  : ``{"kind": "dense", "features": F}`` + ReLU.

Which architecture is the default was decided by ``scripts/bench_learner.py`` at N = 50 on this 2-core
CPU (jax 0.9.2; the cores were shared with other jobs, so absolute numbers moved by 2-3x between runs,
the ordering did not).  Actor forward, batch 1024, obs/s: conv3x32 (prototype-like, XLA convs) 2.4k,
conv_im2col 10.7k, conv_strided 28k, conv_small32 84k, pool_mlp 150k.  DDPG update at batch 256,
samples/s, one interleaved A/B run: conv_small32 7.0k, conv_small 12.2k, pool_mlp 15.4k (conv_small32
reached 25k in a quieter run, so conv_small is ~40k unloaded); conv_strided 3.9k host-driven and 1.1k
inside ``lax.scan``.  XLA:CPU convolutions over the full map are the bottleneck (and slow down a further
~4x inside lax.scan); a 2 x 2 average pool of the smooth LDM (5 cm -> 10 cm cells, half a robot-radius
is 15 cm) followed by a non-overlapping 5 x 5 patch convolution, which is an exact reshape + matmul,
keeps the map's layout at a cost the CPU affords.  ``conv_small`` (16 features per 50 cm patch) is the
default; pool_mlp is faster still but throws away the sub-25 cm geometry before any learned layer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

Layer = dict[str, Any]


@dataclass(frozen=True)
class NetSpec:
    """A named architecture: the trunk's layers and the head's hidden width."""

    trunk: tuple[Layer, ...]  # feature extractor, applied to the observation
    head_hidden: int  # units of the hidden dense layer of both heads
    map_input: bool  # True: expects (C, N, N) maps; False: flat (n,) vectors


NETWORKS: dict[str, NetSpec] = {
    # Prototype reference (3 x 3 convs, 32 filters, stride 1): the slow baseline the issue quotes.
    "conv3x32": NetSpec(
        trunk=(
            {"kind": "conv", "features": 32, "kernel": 3, "stride": 1, "impl": "xla"},
            {"kind": "conv", "features": 32, "kernel": 3, "stride": 2, "impl": "xla"},
            {"kind": "conv", "features": 32, "kernel": 3, "stride": 2, "impl": "xla"},
            {"kind": "flatten"},
        ),
        head_hidden=256,
        map_input=True,
    ),
    # Atari-like strided convs straight on the full map.
    "conv_strided": NetSpec(
        trunk=(
            {"kind": "conv", "features": 16, "kernel": 6, "stride": 4, "impl": "xla"},
            {"kind": "conv", "features": 32, "kernel": 3, "stride": 2, "impl": "xla"},
            {"kind": "flatten"},
        ),
        head_hidden=256,
        map_input=True,
    ),
    # Same receptive fields as conv_strided but the first conv is an overlapping im2col matmul.
    "conv_im2col": NetSpec(
        trunk=(
            {"kind": "conv", "features": 16, "kernel": 6, "stride": 4, "impl": "im2col"},
            {"kind": "conv", "features": 32, "kernel": 3, "stride": 2, "impl": "im2col"},
            {"kind": "flatten"},
        ),
        head_hidden=256,
        map_input=True,
    ),
    # Pool the smooth LDM 2x (5 cm -> 10 cm cells), then a 5 x 5 patch conv (50 cm patches, 16 features
    # each) as a matmul: 5 x 5 x 16 = 400 features.  The default (see DEFAULT_NETWORK).
    "conv_small": NetSpec(
        trunk=(
            {"kind": "pool", "factor": 2},
            {"kind": "conv", "features": 16, "kernel": 5, "stride": 5, "impl": "patch"},
            {"kind": "flatten"},
        ),
        head_hidden=256,
        map_input=True,
    ),
    # conv_small with 32 features per patch (800 trunk features): ~1.75x slower updates.
    "conv_small32": NetSpec(
        trunk=(
            {"kind": "pool", "factor": 2},
            {"kind": "conv", "features": 32, "kernel": 5, "stride": 5, "impl": "patch"},
            {"kind": "flatten"},
        ),
        head_hidden=256,
        map_input=True,
    ),
    # Pool 5x (25 cm cells) then an MLP: the cheapest map network.
    "pool_mlp": NetSpec(
        trunk=({"kind": "pool", "factor": 5}, {"kind": "flatten"}, {"kind": "dense", "features": 256}),
        head_hidden=256,
        map_input=True,
    ),
    # LID: flat vector -> MLP.
    "mlp": NetSpec(
        trunk=({"kind": "dense", "features": 256},),
        head_hidden=256,
        map_input=False,
    ),
}

DEFAULT_NETWORK = "conv_small"  # chosen by scripts/bench_learner.py (see its docstring for the numbers)

FINAL_INIT = 3.0e-3  # uniform(+-3e-3) init of the last layer of both heads (Lillicrap et al. 2016, Sec. 7)


def get_spec(name: str, obs_shape: tuple[int, ...]) -> NetSpec:
    """The named :class:`NetSpec`, checked against the observation rank (raises ``ValueError``)."""
    if name not in NETWORKS:
        raise ValueError(f"train.network: unknown network {name!r} (known: {', '.join(sorted(NETWORKS))})")
    spec = NETWORKS[name]
    is_map = len(obs_shape) == 3
    if spec.map_input != is_map:
        want = "a (C, N, N) map" if spec.map_input else "a flat (n,) vector"
        raise ValueError(f"train.network: {name!r} expects {want} observation, got shape {obs_shape}")
    if is_map:
        c, h, w = obs_shape
        shape = [h, w]
        for layer in spec.trunk:
            if layer["kind"] == "pool":
                shape = [math.ceil(s / layer["factor"]) for s in shape]
            elif layer["kind"] == "conv":
                shape = [(s - layer["kernel"]) // layer["stride"] + 1 for s in shape]
            if min(shape) < 1:
                raise ValueError(f"train.network: {name!r} reduces a {h} x {w} map to nothing (too small)")
    return spec


def pool_pad(n: int, factor: int) -> int:
    """Cells of edge padding that make side ``n`` a multiple of ``factor``."""
    return (-n) % factor


def _pool(x: jax.Array, f: int) -> jax.Array:
    """Average pool NHWC ``x`` (B, H, W, C) over f x f cells with bottom/right edge padding."""
    b, h, w, c = x.shape
    ph, pw = pool_pad(h, f), pool_pad(w, f)
    if ph or pw:
        x = jnp.pad(x, ((0, 0), (0, ph), (0, pw), (0, 0)), mode="edge")
        h, w = h + ph, w + pw
    return x.reshape(b, h // f, f, w // f, f, c).mean(axis=(2, 4))


def conv_apply(x: jax.Array, kernel: jax.Array, bias: jax.Array, stride: int, impl: str) -> jax.Array:
    """VALID conv of NHWC ``x`` with HWIO ``kernel`` (k, k, C_in, F) + ``bias``, no activation."""
    k = kernel.shape[0]
    b, h, w, c = x.shape
    ho, wo = (h - k) // stride + 1, (w - k) // stride + 1
    if impl == "patch":
        if k != stride:
            raise ValueError("conv impl 'patch' needs kernel == stride")
        x = x[:, : ho * k, : wo * k, :].reshape(b, ho, k, wo, k, c).transpose(0, 1, 3, 2, 4, 5)
        y = x.reshape(b, ho, wo, k * k * c) @ kernel.reshape(k * k * c, -1)
    elif impl == "im2col":
        # Patches come out feature-major as (C_in, kh, kw); reorder the kernel to match.
        p = jax.lax.conv_general_dilated_patches(
            x, (k, k), (stride, stride), "VALID", dimension_numbers=("NHWC", "HWIO", "NHWC")
        )
        y = p @ kernel.transpose(2, 0, 1, 3).reshape(c * k * k, -1)
    elif impl == "xla":
        y = jax.lax.conv_general_dilated(
            x, kernel, (stride, stride), "VALID", dimension_numbers=("NHWC", "HWIO", "NHWC")
        )
    else:
        raise ValueError(f"unknown conv impl {impl!r}")
    return y + bias


class Trunk(nn.Module):
    """Feature extractor: observation batch -> (B, features) float32."""

    layers: tuple[Layer, ...]
    map_input: bool

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        x = obs.astype(jnp.float32)
        if self.map_input:
            x = x.transpose(0, 2, 3, 1)  # (B, C, N, N) -> NHWC
        for i, layer in enumerate(self.layers):
            kind = layer["kind"]
            if kind == "pool":
                x = _pool(x, layer["factor"])
            elif kind == "conv":
                k, f, c = layer["kernel"], layer["features"], x.shape[-1]
                kernel = self.param(f"conv{i}_kernel", nn.initializers.lecun_normal(), (k, k, c, f))
                bias = self.param(f"conv{i}_bias", nn.initializers.zeros, (f,))
                x = nn.relu(conv_apply(x, kernel, bias, layer["stride"], layer["impl"]))
            elif kind == "flatten":
                x = x.reshape(x.shape[0], -1)
            elif kind == "dense":
                x = nn.relu(nn.Dense(layer["features"], name=f"dense{i}")(x))
            else:
                raise ValueError(f"unknown layer kind {kind!r}")
        return x.reshape(x.shape[0], -1)


def _final(n: int, name: str) -> nn.Dense:
    init = nn.initializers.uniform(2 * FINAL_INIT)
    return nn.Dense(n, kernel_init=lambda *a: init(*a) - FINAL_INIT, name=name)


class Actor(nn.Module):
    """obs (B, *obs_shape) -> normalised action (B, 2) float32 in [-1, 1] (tanh)."""

    spec: NetSpec
    action_size: int = 2

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        h = Trunk(self.spec.trunk, self.spec.map_input, name="trunk")(obs)
        h = nn.relu(nn.Dense(self.spec.head_hidden, name="hidden")(h))
        return jnp.tanh(_final(self.action_size, "out")(h))


class Critic(nn.Module):
    """(obs (B, *obs_shape), action (B, 2)) -> Q (B,) float32, linear output; action joins after the trunk."""

    spec: NetSpec

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        h = Trunk(self.spec.trunk, self.spec.map_input, name="trunk")(obs)
        h = jnp.concatenate([h, action.astype(jnp.float32)], axis=-1)
        h = nn.relu(nn.Dense(self.spec.head_hidden, name="hidden")(h))
        return _final(1, "out")(h)[:, 0]


def trunk_output_shape(spec: NetSpec, obs_shape: tuple[int, ...]) -> tuple[int, ...]:
    """Shape after each trunk layer for one observation (used by the export's layer table)."""
    if not spec.map_input:
        shape: tuple[int, ...] = obs_shape
        for layer in spec.trunk:
            shape = (layer["features"],)
        return shape
    c, h, w = obs_shape
    shape = (h, w, c)
    for layer in spec.trunk:
        if layer["kind"] == "pool":
            f = layer["factor"]
            shape = (math.ceil(shape[0] / f), math.ceil(shape[1] / f), shape[2])
        elif layer["kind"] == "conv":
            k, s = layer["kernel"], layer["stride"]
            shape = ((shape[0] - k) // s + 1, (shape[1] - k) // s + 1, layer["features"])
        elif layer["kind"] == "flatten":
            shape = (math.prod(shape),)
        elif layer["kind"] == "dense":
            shape = (layer["features"],)
    return shape
