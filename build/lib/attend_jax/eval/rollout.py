"""Deterministic (noise-free) evaluation rollouts, reusable by the evaluation script.

Case ``i`` resets with ``jax.random.key(i)`` (the protocol's "case i = seed i") and its step
``t`` uses ``fold_in(that key, t + 1)``, so a case is the same episode whatever the batch it runs in.
Each case runs one episode: its return and reward terms are summed up to and including the step that
ended it; the env's auto-reset after that is ignored.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

OUTCOMES = ("success", "collision", "lost", "time_limit")


def case_step_keys(keys: jax.Array, t: jax.Array) -> jax.Array:
    """(K,) keys of step ``t`` for cases with reset keys ``keys`` (K,): ``fold_in(key, t + 1)``, the one rule
    every protocol replay (this module, :mod:`attend_jax.eval.protocol`, :mod:`attend_jax.eval.trajectories`,
    :mod:`experiments.diagnostics`) steps a case with, so a case is the same episode in all of them."""
    return jax.vmap(jax.random.fold_in, in_axes=(0, None))(keys, t + 1)


#: lowest seed an in-training evaluation case may have: the protocol's cases 0-499 are for reporting only
FIRST_TUNING_CASE = 10_000


def eval_config(cfg: Any) -> Any:
    """The config that in-training evaluation builds its test-world env from: ``cfg`` with the target on the
    world's designated route, as in the protocol.  Every trainer (DDPG, sweeps, DAgger) evaluates through this
    and on the cases of :func:`training_case_ids`."""
    import dataclasses

    return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, designated_route=True))


def training_case_ids(cfg: Any, n: int | None = None) -> jax.Array:
    """(n,) int32 seeds of the in-training evaluation cases (n defaults to ``eval.train_trials``):
    ``eval.first_case`` on, never below :data:`FIRST_TUNING_CASE` (raises ConfigError naming the key)."""
    from attend_jax.config import ConfigError

    first = int(cfg.eval.first_case)
    if first < FIRST_TUNING_CASE:
        raise ConfigError(f"eval.first_case: in-training evaluation must use cases >= {FIRST_TUNING_CASE} (cases "
                          f"0-499 are the protocol's, for reporting only), got {first}")
    return jnp.arange(first, first + int(cfg.eval.train_trials if n is None else n), dtype=jnp.int32)


def episode_step_limit(env: Any, cfg: Any) -> int:
    """Steps after which an episode has surely ended: ``env.max_episode_steps`` if the env has it, else the
    config's time limit (``env.time_limit_s``, or the default of :data:`attend_jax.sim.params.DEFAULT_TIME_LIMIT_S`
    when it is 0) / dt."""
    from attend_jax.sim.params import DEFAULT_TIME_LIMIT_S

    limit = getattr(env, "max_episode_steps", None)
    if limit is not None:
        return int(limit)
    t = cfg.env.time_limit_s or DEFAULT_TIME_LIMIT_S[cfg.env.user_state]
    return int(math.ceil(t / cfg.env.dt - 1e-9)) + 1


def rollout_cases(
    env: Any,
    env_params: Any,
    policy: Callable[[Any, jax.Array], jax.Array],
    policy_params: Any,
    case_ids: jax.Array,
    max_steps: int,
) -> dict[str, Any]:
    """Run one deterministic episode per case id.

    policy(policy_params, obs (K, *obs_shape)) -> actions (K, 2) in [-1, 1]; case_ids (K,) int32.
    Returns per-case arrays: ``return`` (K,) float32, ``length`` (K,) int32 steps, ``success`` /
    ``collision`` / ``lost`` / ``time_limit`` (K,) bool, ``ended`` (K,) bool (False: still running at
    ``max_steps``), ``reward_terms`` dict of (K,) float32 sums.  Pure; jit or vmap it as needed.
    """
    keys = jax.vmap(jax.random.key)(case_ids)  # typed keys; same bits as PRNGKey(i)
    obs, state = jax.vmap(env.reset, in_axes=(0, None))(keys, env_params)
    k = case_ids.shape[0]
    zeros = jnp.zeros((k,), jnp.float32)
    falses = jnp.zeros((k,), bool)
    _, _, _, _, _, info0 = jax.eval_shape(
        lambda: jax.vmap(env.step, in_axes=(0, 0, 0, None))(keys, state, jnp.zeros((k, 2)), env_params)
    )
    acc0 = {
        "return": zeros,
        "length": jnp.zeros((k,), jnp.int32),
        "ended": falses,
        "reward_terms": {name: zeros for name in info0["reward_terms"]},
        **{o: falses for o in OUTCOMES},
    }

    def body(carry: tuple, t: jax.Array) -> tuple[tuple, None]:
        obs, state, acc = carry
        action = policy(policy_params, obs)
        step_keys = case_step_keys(keys, t)
        obs, state, reward, term, trunc, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
            step_keys, state, action, env_params
        )
        live = ~acc["ended"]
        livef = live.astype(jnp.float32)
        new = {
            "return": acc["return"] + livef * reward,
            "length": acc["length"] + live.astype(jnp.int32),
            "ended": acc["ended"] | term | trunc,
            "reward_terms": {n: acc["reward_terms"][n] + livef * v for n, v in info["reward_terms"].items()},
            **{o: acc[o] | (live & info[o]) for o in OUTCOMES},
        }
        return (obs, state, new), None

    (_, _, acc), _ = jax.lax.scan(body, (obs, state, acc0), jnp.arange(max_steps))
    return acc


def summarise(per_case: dict[str, Any]) -> dict[str, float]:
    """Host-side means: ``return``, ``length``, ``<outcome>_rate`` and ``term/<name>``."""
    out = {"return": float(jnp.mean(per_case["return"])), "length": float(jnp.mean(per_case["length"]))}
    for o in OUTCOMES:
        out[f"{o}_rate"] = float(jnp.mean(per_case[o].astype(jnp.float32)))
    for n, v in per_case["reward_terms"].items():
        out[f"term/{n}"] = float(jnp.mean(v))
    return out
