"""A brax ``Env`` adapter, so brax's own trainers (PPO, SAC) can train on the attendant env.

``BraxAttendEnv(env, params)`` wraps one :class:`attend_jax.env.env.AttendEnv` with fixed params.  Its ``step``
is our env's step, auto-reset included: the returned state already holds a *fresh* episode when one ended,
``done`` is ``terminated`` only and ``info["truncation"]`` marks time limits: brax's ``EpisodeWrapper`` sets
``done = 1, truncation = 1 - done`` when its step count reaches ``episode_length``, so with
``episode_length`` equal to the env's time limit in steps (``BraxAttendEnv.episode_length``, the default of
:func:`wrap_for_brax_training`) brax sees exactly our terminated/truncated split and bootstraps time limits.
The PRNG key travels in ``info["rng"]``.

brax's :class:`~brax.envs.wrappers.training.AutoResetWrapper` would overwrite that fresh episode with the
first one it cached at ``reset`` (the same scenario forever), so :func:`wrap_for_brax_training` stacks
brax's ``VmapWrapper`` and ``EpisodeWrapper`` with :class:`FreshResetWrapper`, which only clears the step
counter.  Pass it to brax trainers as ``wrap_env_fn`` (with ``episode_length`` equal to the env's time
limit in steps).  brax's plain ``training.wrap`` also runs on this env (tested), with its caveat.

Observations are flattened (brax's networks are MLPs over a vector) unless ``flatten_obs=False``.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State, Wrapper
from brax.envs.wrappers import training as brax_training

from attend_jax.env.env import AttendEnv, EnvParams


class BraxAttendEnv(Env):
    def __init__(self, env: AttendEnv, params: EnvParams, flatten_obs: bool = True) -> None:
        self._env = env
        self._params = params
        self._flatten = flatten_obs

    def _obs(self, obs: jax.Array) -> jax.Array:
        return obs.reshape(-1) if self._flatten else obs

    @property
    def observation_size(self) -> Any:
        shape = self._env.observation_shape
        return int(jnp.prod(jnp.array(shape))) if self._flatten else shape

    @property
    def episode_length(self) -> int:
        """The env's time limit in steps (use it as brax's ``episode_length``)."""
        sp = self._params.physics.sim
        return int(round(float(sp.time_limit_s) / float(sp.dt)))

    @property
    def action_size(self) -> int:
        return self._env.action_size

    @property
    def backend(self) -> str:
        return "attend_jax"

    def reset(self, rng: jax.Array) -> State:
        # brax passes raw uint32 keys (shape (2,)); the env works with typed keys
        if not jnp.issubdtype(rng.dtype, jax.dtypes.prng_key):
            rng = jax.random.wrap_key_data(rng)
        k_reset, k_next = jax.random.split(rng)
        obs, st = self._env.reset(k_reset, self._params)
        zero = jnp.float32(0.0)
        metrics = {"success": zero, "collision": zero, "lost": zero}
        info = {"rng": k_next, "truncation": zero, "final_observation": self._obs(obs)}
        return State(pipeline_state=st, obs=self._obs(obs), reward=zero, done=zero, metrics=metrics, info=info)

    def step(self, state: State, action: jax.Array) -> State:
        k_step, k_next = jax.random.split(state.info["rng"])
        obs, st, reward, terminated, truncated, info = self._env.step(k_step, state.pipeline_state, action,
                                                                      self._params)
        f = jnp.float32
        # keep metric keys a wrapper added at reset (brax's EvalWrapper adds "reward"): a scan carry must
        # keep its structure
        metrics = {**state.metrics, "success": info["success"].astype(f), "collision": info["collision"].astype(f),
                   "lost": info["lost"].astype(f)}
        new_info = dict(state.info)
        new_info.update(rng=k_next, truncation=truncated.astype(f),
                        final_observation=self._obs(info["final_observation"]))
        return state.replace(pipeline_state=st, obs=self._obs(obs), reward=reward,
                             done=terminated.astype(f), metrics=metrics, info=new_info)


class FreshResetWrapper(Wrapper):
    """Replaces brax's AutoResetWrapper: the wrapped env resets itself with a fresh draw; this only resets
    the ``EpisodeWrapper``'s step counter when an episode ended."""

    def reset(self, rng: jax.Array) -> State:
        return self.env.reset(rng)

    def step(self, state: State, action: jax.Array) -> State:
        if "steps" in state.info:
            steps = jnp.where(state.done, jnp.zeros_like(state.info["steps"]), state.info["steps"])
            state.info.update(steps=steps)
        state = state.replace(done=jnp.zeros_like(state.done))
        return self.env.step(state, action)


def wrap_for_brax_training(env: Env, episode_length: int | None = None, action_repeat: int = 1,
                           randomization_fn: Any = None) -> Wrapper:
    """brax's training wrappers with our fresh auto-reset (same signature as brax's ``training.wrap``).
    ``episode_length`` defaults to the env's time limit in steps; it must not differ from it, or brax would
    end episodes that our env continues."""
    if randomization_fn is not None:
        raise ValueError("randomization_fn: not supported by the attendant env (randomise EnvParams instead)")
    own = getattr(env, "episode_length", None)
    if episode_length is None:
        episode_length = own
    elif own is not None and episode_length != own:
        raise ValueError(f"episode_length: {episode_length} steps differs from the env's time limit ({own} steps)")
    env = brax_training.EpisodeWrapper(env, episode_length, action_repeat)
    env = brax_training.VmapWrapper(env)
    return FreshResetWrapper(env)
