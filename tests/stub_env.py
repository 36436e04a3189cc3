"""A trivially learnable task with the real env's API, for learner tests.

Task: every step a target action ``a* ~ U[-1, 1]^2`` is drawn and encoded in the observation; the reward
is ``-reward_scale * |a - a*|^2`` (a contextual bandit, so the optimal return per step is 0 and a random
policy earns about ``-reward_scale * 4/3`` per step).  Episodes last ``episode_len`` steps and end by
truncation; with probability ``terminal_prob`` per step an episode ends earlier in a terminal state
(reported as ``collision``).  Surviving to the time limit is reported as ``success``.

Observation encoding:

* map variant, shape ``(C, H, W)``, obs_kind ``"ldm"``: channel 0 is filled with ``(a*_0 + 1)/2 * sqrt 2``,
  channel 1 with ``(a*_1 + 1)/2 * sqrt 2``, other channels with the episode progress ``t / episode_len``
  times sqrt 2 - all in the LDM range [0, sqrt 2];
* flat variant, shape ``(n,)``, obs_kind ``"lid"``: ``[a*_0, a*_1, t / episode_len, 0, ...]``.

API (same as ``attend_jax.env.env``): ``reset(key, params) -> (obs, state)``, ``step(key, state, action,
params) -> (obs, state, reward, terminated, truncated, info)`` for ONE env, auto-reset inside ``step`` with
a fresh key, ``info["final_observation"]`` is the pre-reset observation.

Example::

    factory = make_stub_factory(obs_shape=(3, 8, 8))
    env, params = factory(None)
    obs, state = env.reset(jax.random.PRNGKey(0), params)
    obs, state, r, term, trunc, info = env.step(jax.random.PRNGKey(1), state, jnp.zeros(2), params)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp

REWARD_TERMS = ("relative_position", "trans_acc", "rot_acc", "heading", "episode_end")


@flax.struct.dataclass
class StubParams:
    reward_scale: jax.Array  # () float32, multiplies the squared action error
    terminal_prob: jax.Array  # () float32, per-step probability of a terminal end


@flax.struct.dataclass
class StubState:
    target: jax.Array  # (2,) float32 in [-1, 1], the action that earns reward 0 this step
    t: jax.Array  # () int32, steps taken in the episode


@dataclass(frozen=True)
class StubEnv:
    observation_shape: tuple[int, ...]
    episode_len: int = 10  # steps before truncation
    action_size: int = 2
    # When given, step() appends 1 per trace (retrace guard in tests); not part of the env's identity.
    trace_count: list[int] | None = field(default=None, compare=False, hash=False)

    @property
    def obs_kind(self) -> str:
        return "ldm" if len(self.observation_shape) == 3 else "lid"

    @property
    def max_episode_steps(self) -> int:
        return self.episode_len

    def _obs(self, state: StubState) -> jax.Array:
        prog = state.t.astype(jnp.float32) / self.episode_len
        if len(self.observation_shape) == 3:
            c, h, w = self.observation_shape
            vals = jnp.concatenate([(state.target + 1.0) / 2.0, jnp.full((c - 2,), prog)]) * math.sqrt(2.0)
            return jnp.broadcast_to(vals[:, None, None], (c, h, w)).astype(jnp.float32)
        (n,) = self.observation_shape
        return jnp.zeros((n,), jnp.float32).at[:2].set(state.target).at[2].set(prog)

    def reset(self, key: jax.Array, params: StubParams) -> tuple[jax.Array, StubState]:
        state = StubState(target=jax.random.uniform(key, (2,), minval=-1.0, maxval=1.0), t=jnp.int32(0))
        return self._obs(state), state

    def step(
        self, key: jax.Array, state: StubState, action: jax.Array, params: StubParams
    ) -> tuple[jax.Array, StubState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
        if self.trace_count is not None:
            self.trace_count.append(1)
        k_next, k_term, k_reset = jax.random.split(key, 3)
        reward = -params.reward_scale * jnp.sum((action - state.target) ** 2)
        t = state.t + 1
        terminated = jax.random.uniform(k_term) < params.terminal_prob
        truncated = (t >= self.episode_len) & ~terminated
        nxt = StubState(target=jax.random.uniform(k_next, (2,), minval=-1.0, maxval=1.0), t=t)
        final_obs = self._obs(nxt)
        done = terminated | truncated
        reset_obs, reset_state = self.reset(k_reset, params)
        state_out = jax.tree.map(lambda r, n: jnp.where(done, r, n), reset_state, nxt)
        obs = jnp.where(done, reset_obs, final_obs)
        zero = jnp.zeros((), jnp.float32)
        info = {
            "final_observation": final_obs,
            "reward_terms": {k: (reward if k == "relative_position" else zero) for k in REWARD_TERMS},
            "success": truncated,
            "collision": terminated,
            "lost": jnp.zeros((), bool),
            "time_limit": truncated,
        }
        return obs, state_out, reward.astype(jnp.float32), terminated, truncated, info


def make_stub_factory(
    obs_shape: tuple[int, ...] = (3, 8, 8),
    episode_len: int = 10,
    reward_scale: float = 1.0,
    terminal_prob: float = 0.0,
    trace_count: list[int] | None = None,
) -> Callable[..., tuple[StubEnv, StubParams]]:
    """A ``make_env``-like factory ``(cfg, world=None) -> (env, params)``; cfg and world are ignored."""

    def factory(cfg: Any, world: str | None = None) -> tuple[StubEnv, StubParams]:
        env = StubEnv(tuple(obs_shape), episode_len, trace_count=trace_count)
        params = StubParams(jnp.float32(reward_scale), jnp.float32(terminal_prob))
        return env, params

    return factory
