"""Superseded EDT variants, kept only so that ``experiments/bench_edt.py`` can time them against the product's
pure-JAX transform (:func:`attend_jax.obs.edt.distance_transform_jax`) in one run, and their oracle test
(``experiments/tests/test_edt_variants.py``) can keep them honest.  Same contract as
:func:`attend_jax.obs.edt.distance_transform`; ``attend_jax/obs/edt.py`` says what each one measured."""

from __future__ import annotations

import jax

from attend_jax.obs.edt import _column_pass, _finish, _int_dtype_and_cap, _row_pass


def edt_separable_full(mask: jax.Array) -> jax.Array:
    """The all-int16 / iota chain that preceded the uint8 column pass and the literal offsets: both passes
    in int16 (int32 for large maps), the per-term offsets recomputed from an iota, the sqrt fused."""
    h, w = mask.shape
    dt, cap = _int_dtype_and_cap(h, w)
    return _finish(mask, _row_pass(_column_pass(mask, dt, cap, literal_offsets=False), dt, literal_offsets=False))
