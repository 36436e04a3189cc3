"""Where the DDPG training state lives on several devices (:mod:`attend_jax.parallel`).

The env batch is split over the devices: the env states, observations, OU noise and running returns
(``(E, ...)``), and the replay ring with it (``(T, E, ...)`` split along ``E``; its ``(E,)`` pointers
too), so each device steps and stores its own ``E / D`` envs.  Networks, targets, optimiser states,
hyperparameters, env params, the RNG key and the counters are replicated: every device runs the same
gradient update on the same sampled batch (XLA gathers the batch's rows from the devices that hold them).
A sweep with a leading run axis splits the runs instead when their number divides by the device count,
else the envs inside each run.

With one device (or ``ATTEND_JAX_SHARD=0``) every function returns its input: same programs, same numbers.
"""

from __future__ import annotations

from typing import Any

import jax

from attend_jax import parallel
from attend_jax.agents.ddpg.learner import TrainError, TrainState

_ENV_FIELDS = ("env_state", "obs", "noise", "ep_return")  # TrainState fields with the env axis first


def check_envs(n_envs: int, what: str = "train.n_envs") -> None:
    """TrainError naming ``what`` unless ``n_envs`` divides over the devices."""
    d = parallel.device_count()
    if n_envs % d:
        raise TrainError(f"{what}={n_envs} does not divide over {d} devices: use a multiple of {d} "
                         f"(or {parallel.SWITCH}=0 for one device)")


def state_shardings(ts: Any, lead: int = 0) -> Any:
    """A TrainState-shaped tree of NamedShardings (``ts`` may be abstract, from ``jax.eval_shape``): the env
    axis (after ``lead`` leading batch axes, e.g. 1 for a sweep's run axis) split, the rest replicated."""
    rep, env0 = parallel.replicated(), parallel.batch_sharding(lead)
    env1 = parallel.batch_sharding(lead + 1)
    out = jax.tree.map(lambda _: rep, ts)
    env = {f: jax.tree.map(lambda _: env0, getattr(ts, f)) for f in _ENV_FIELDS}
    # replay leaves are (T, E, ...) except the per-env (E,) write pointers and counts
    buffer = jax.tree.map(lambda x: env0 if x.ndim == lead + 1 else env1, ts.buffer)
    return out.replace(**env, buffer=buffer)


def shard_train_state(ts: TrainState, n_envs: int, lead: int = 0) -> TrainState:
    """``ts`` placed with :func:`state_shardings`; TrainError naming ``train.n_envs`` when the envs do not
    divide over the devices.  No-op with one device."""
    if not parallel.enabled():
        return ts
    check_envs(n_envs)
    return jax.tree.map(parallel.place, ts, state_shardings(ts, lead))


def abstract_with_shardings(abstract: Any, n_envs: int) -> Any:
    """The ``jax.eval_shape`` TrainState with :func:`state_shardings` attached, so a checkpoint restores
    straight into the split layout (every process reads only its own shards).  No-op with one device."""
    if not parallel.enabled():
        return abstract
    check_envs(n_envs)
    return jax.tree.map(lambda a, s: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=s), abstract,
                        state_shardings(abstract))


def shard_sweep_state(ts: TrainState, n_runs: int, n_envs: int) -> TrainState:
    """A sweep's TrainState (leading run axis): the runs split over the devices when ``n_runs`` divides by
    their count, else each run's envs; TrainError when neither divides.  No-op with one device."""
    if not parallel.enabled():
        return ts
    d = parallel.device_count()
    if n_runs % d == 0:
        return parallel.shard_batch(ts)
    if n_envs % d:
        raise TrainError(f"sweep: neither its {n_runs} runs (seeds x grid points) nor train.n_envs={n_envs} "
                         f"divide over {d} devices: make one a multiple of {d} (or {parallel.SWITCH}=0)")
    return shard_train_state(ts, n_envs, lead=1)
