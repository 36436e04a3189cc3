"""Temporal user-state classifier in JAX (jittable): the HMM forward filter of :mod:`attend_jax.classify.hmm_np`.

The model (naive-Bayes emission over the cascade's three test bits, sticky transitions, causal argmax)
is documented in :mod:`attend_jax.classify.hmm_np`, which holds the defaults and the fitting code; this
module is the traced twin for the env (one user per call; vmap over envs).

Example::

    from attend_jax.classify.hmm import HmmParams, hmm_init, hmm_step
    params = HmmParams.from_tables(HmmTables())
    belief = hmm_init()
    belief, state = hmm_step(belief, evidence_bits, params)   # evidence from classify.cascade_evidence
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from attend_jax.classify.hmm_np import DT_REF, HmmTables, emission_log, transition_log


@struct.dataclass
class HmmParams:
    """Traced filter parameters (log domain, float32)."""

    log_p_on: jax.Array  # (4, 3) log P(bit = 1 | state)
    log_p_off: jax.Array  # (4, 3) log P(bit = 0 | state)
    log_trans: jax.Array  # (4, 4) log P(s_t = j | s_t-1 = i)

    @classmethod
    def from_tables(cls, tables: HmmTables | None = None, dt: float = DT_REF) -> HmmParams:
        """Build from the numpy tables (default ``HmmTables()``) for frame period ``dt`` s."""
        tables = HmmTables() if tables is None else tables
        lp, lq = emission_log(tables.p_bits)
        return cls(
            log_p_on=jnp.asarray(lp, jnp.float32),
            log_p_off=jnp.asarray(lq, jnp.float32),
            log_trans=jnp.asarray(transition_log(tables.switch_prob, dt), jnp.float32),
        )


def hmm_init() -> jax.Array:
    """Uniform log belief (4,) float32."""
    return jnp.full((4,), -np.log(4.0), jnp.float32)


def hmm_step(log_belief: jax.Array, evidence: jax.Array, params: HmmParams) -> tuple[jax.Array, jax.Array]:
    """One causal update.  log_belief (4,), evidence (3,) bool -> (log_belief (4,), state int32 ())."""
    e = jnp.asarray(evidence, jnp.float32)
    pred = jax.nn.logsumexp(log_belief[:, None] + params.log_trans, axis=0)
    emit = jnp.sum(e * params.log_p_on + (1.0 - e) * params.log_p_off, axis=-1)
    post = pred + emit
    post = post - jax.nn.logsumexp(post)
    return post, jnp.argmax(post).astype(jnp.int32)


def filter_sequence(evidence: jax.Array, params: HmmParams) -> jax.Array:
    """evidence (T, 3) bool -> states (T,) int32, by ``lax.scan`` over :func:`hmm_step`."""
    _, states = jax.lax.scan(lambda b, e: hmm_step(b, e, params), hmm_init(), evidence)
    return states
