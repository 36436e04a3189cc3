"""``jax.random.normal``'s bits with the Threefry hash unrolled into plain XLA ops (for large draws on CPU).

JAX lowers its Threefry-2x32 hash on CPU as a 5-iteration loop (to keep compile times down), so a draw is a
chain of separate kernels, each a full pass over the batch's counters.  :func:`normal` computes the same
hash as straight-line ``uint32`` arithmetic (the 20 rounds of JAX's own unrolled lowering for other
platforms), which XLA fuses with the uniform-to-normal transform and whatever consumes the draw.  The
result equals ``jax.random.normal(key, shape, float32)`` bit for bit (``tests/test_rng.py``) for the default
``threefry2x32`` key implementation with ``jax_threefry_partitionable`` on (JAX's default); for any other
setting :func:`normal` is ``jax.random.normal`` itself.

Measured (shared 2-core AMD EPYC, interleaved): the LIDAR range noise of 4096 envs x 720 beams (draw, add,
clip) 35.4 ms with ``jax.random.normal`` against 15.6 ms; in the env step it was ~13 % of the time.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

#: the rotation constants of Threefry-2x32 (Salmon et al. 2011), as in JAX
_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))


def _rotl(x: jax.Array, d: int) -> jax.Array:
    return lax.shift_left(x, np.uint32(d)) | lax.shift_right_logical(x, np.uint32(32 - d))


def threefry2x32(k1: jax.Array, k2: jax.Array, x1: jax.Array, x2: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Threefry-2x32 (20 rounds) of the counter pairs ``(x1, x2)`` under the key ``(k1, k2)``, all uint32:
    the hash of ``jax._src.prng.threefry2x32_p``, as straight-line code."""
    ks = (k1, k2, k1 ^ k2 ^ np.uint32(0x1BD11BDA))
    x = [x1 + ks[0], x2 + ks[1]]
    for i in range(5):
        for r in _ROTATIONS[i % 2]:
            x[0] = x[0] + x[1]
            x[1] = x[0] ^ _rotl(x[1], r)
        x[0] = x[0] + ks[(i + 1) % 3]
        x[1] = x[1] + ks[(i + 2) % 3] + np.uint32(i + 1)
    return x[0], x[1]


def _is_default_threefry(key: jax.Array) -> bool:
    if not jax.config.jax_threefry_partitionable:
        return False
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return str(jax.random.key_impl(key)) == "threefry2x32"
    return jax.config.jax_default_prng_impl == "threefry2x32" and key.shape[-1:] == (2,)


def normal(key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    """``jax.random.normal(key, shape)`` (float32), the same bits, faster for large ``shape`` on CPU (module
    docstring).  ``key``: one key, typed (``jax.random.key``) or raw uint32 (2,)."""
    shape = tuple(int(d) for d in shape)
    size = math.prod(shape)
    if not _is_default_threefry(key) or size >= 2**32 or size == 0:
        return jax.random.normal(key, shape, jnp.float32)
    kd = jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key
    # the counters of jax.random's partitionable scheme: a uint64 iota over the shape, as (hi, lo) words
    lo_count = lax.iota(np.uint32, size).reshape(shape)
    b1, b2 = threefry2x32(kd[0], kd[1], jnp.zeros(shape, np.uint32), lo_count)
    bits = b1 ^ b2
    # jax.random.uniform on [nextafter(-1, 0), 1), then sqrt(2) erfinv (jax.random._normal_real)
    one = np.array(1.0, np.float32).view(np.uint32)
    floats = lax.bitcast_convert_type(lax.shift_right_logical(bits, np.uint32(32 - 23)) | one, jnp.float32)
    floats = floats - np.float32(1.0)
    lo = np.nextafter(np.float32(-1.0), np.float32(0.0), dtype=np.float32)
    hi = np.float32(1.0)
    u = lax.max(lo, floats * (hi - lo) + lo)
    return np.float32(np.sqrt(2)) * lax.erf_inv(u)
