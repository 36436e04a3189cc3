"""The one loader of exported policies on the JAX side: ``policy.npz`` + ``policy.json`` back into a jittable
flax actor (for the protocol, DDPG's ``train.init_actor``, DAgger and the brax baselines), and the check that
it computes what the numpy runtime computes.  The numpy-only reader is :mod:`attend_jax.policy_io.format`."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from attend_jax.config import ConfigError


def unflatten(arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """``{"params/trunk/conv1_kernel": a}`` -> nested dicts (the inverse of the export's flattening)."""
    tree: dict[str, Any] = {}
    for name, a in arrays.items():
        node = tree
        *parents, leaf = name.split("/")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = jnp.asarray(a)
    return tree


def exported_actor(policy_dir: str | Path) -> tuple[dict[str, Any], Callable[[jax.Array], jax.Array]]:
    """``(meta, apply)`` for an exported policy: the flax Actor of ``meta["network"]`` rebuilt with the
    exported arrays; ``apply(obs (K, *shape)) -> actions (K, 2)``, jittable.  Raises FileNotFoundError for
    a missing directory, ConfigError without a network name, ValueError for an unknown one."""
    from attend_jax.agents.networks import Actor, get_spec
    from attend_jax.policy_io.format import load_policy

    p = Path(policy_dir)
    if not (p / "policy.json").is_file():
        raise FileNotFoundError(f"{p}: no policy.json here (export one with scripts/train.py)")
    meta, arrays = load_policy(p)
    name = meta.get("network")
    if not name:
        raise ConfigError(f"{p}/policy.json: no 'network' name, cannot rebuild the actor")
    spec = get_spec(name, tuple(meta["input"]["shape"]))
    actor = Actor(spec)
    variables = unflatten(arrays)
    return meta, lambda obs: actor.apply(variables, obs)


def check_against_numpy(policy_dir: str | Path, apply: Callable[[jax.Array], jax.Array], obs: np.ndarray,
                        atol: float = 1e-4) -> float:
    """Max |JAX - numpy| action difference of the exported policy on ``obs`` (K, *shape); raises
    ValueError above ``atol`` (the two forward passes must be the same function)."""
    from attend_jax.policy_io.format import load_policy, run_policy

    meta, arrays = load_policy(policy_dir)
    err = float(np.max(np.abs(np.asarray(apply(jnp.asarray(obs))) - run_policy(meta, arrays, obs))))
    if not err <= atol:
        raise ValueError(f"{policy_dir}: JAX and numpy forward passes differ by {err} > {atol}")
    return err
