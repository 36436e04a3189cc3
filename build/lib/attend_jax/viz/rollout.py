"""Single-env rollouts for pictures and demos (host loop over a jitted step)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from attend_jax.config import Config
from attend_jax.env.env import AttendEnv, EnvParams, make_env


def make_policy(policy: str, env: AttendEnv, params: EnvParams) -> Any:
    """``geometric``, ``dwa`` or a directory with an exported policy -> fn(obs, state) -> action (2,)."""
    if policy in ("geometric", "dwa"):
        # both attend the target's true user state (see AttendEnv.expert_action)
        return jax.jit(lambda obs, state: env.expert_action(state, params, policy))
    from attend_jax.policy_io.format import load_policy, run_policy

    p = Path(policy)
    if not (p / "policy.json").is_file():
        raise FileNotFoundError(f"{p}: no policy.json here (export one with scripts/train.py)")
    meta, arrays = load_policy(p)
    shape = tuple(meta["input"]["shape"])
    if shape != tuple(env.observation_shape):
        raise ValueError(f"{p}: policy input shape {shape} does not match the env's observation "
                         f"{tuple(env.observation_shape)} (obs.kind / obs.resolution)")
    return lambda obs, state: jnp.asarray(run_policy(meta, arrays, np.asarray(obs)))


def run_episode(cfg: Config, world: str | None = None, steps: int = 300, seed: int = 0,
                policy: str = "geometric") -> tuple[AttendEnv, list[Any], dict[str, Any]]:
    """Run one episode (stopping at its end or after ``steps``); returns the env, the states and a summary."""
    env, params = make_env(cfg, world=world)
    act = make_policy(policy, env, params)
    step = jax.jit(env.step)
    key = jax.random.key(seed)
    key, k0 = jax.random.split(key)
    obs, state = jax.jit(env.reset)(k0, params)
    states = [jax.device_get(state)]
    ret, end = 0.0, "running"
    for _ in range(steps):
        key, k = jax.random.split(key)
        a = act(obs, state)
        obs, nxt, r, term, trunc, info = step(k, state, a, params)
        ret += float(r)
        if bool(term) or bool(trunc):
            end = ("goal" if bool(info["success"]) else "collision" if bool(info["collision"])
                   else "lost" if bool(info["lost"]) else "time_limit")
            break
        state = nxt
        states.append(jax.device_get(state))
    summary = {"steps": len(states), "return": round(ret, 3), "end": end, "world": env.world.name,
               "scenario": env.static.scenario, "policy": policy}
    return env, states, summary


def render_episode(cfg: Config, world: str | None, png: str | None, gif: str | None, steps: int, seed: int,
                   policy: str) -> dict[str, Any]:
    from attend_jax.viz.render import render_gif, render_png

    env, states, summary = run_episode(cfg, world=world, steps=steps, seed=seed, policy=policy)
    n_walls = cfg.env.max_walls
    n_discs = cfg.env.max_discs
    if png:
        Path(png).parent.mkdir(parents=True, exist_ok=True)
        render_png(env.world, states[0], png, n_walls, n_discs)
        summary["png"] = png
    if gif:
        Path(gif).parent.mkdir(parents=True, exist_ok=True)
        render_gif(env.world, states, gif, n_walls, n_discs, dt=cfg.env.dt)
        summary["gif"] = gif
    return summary
