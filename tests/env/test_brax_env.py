"""The brax adapter runs under brax's training wrappers; our wrapper keeps the fresh auto-reset."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.wrappers import training as brax_training

from attend_jax.config import load_config
from attend_jax.env.brax_env import BraxAttendEnv, wrap_for_brax_training
from attend_jax.env.env import make_env


@functools.cache
def _adapter() -> BraxAttendEnv:
    cfg = load_config("configs/base.yaml", ["env.user_state=walk", "obs.kind=lid", "env.time_limit_s=0.3",
                                           "env.lost_after_s=5.0", "env.crowd_min=0",
                                           "env.crowd_max=0"])  # no early collisions
    env, params = make_env(cfg)
    return BraxAttendEnv(env, params)


def test_brax_wrappers_run_and_ours_draws_new_scenarios() -> None:
    """Both wrapper stacks run our adapter batched; after an episode ends, ours continues with a new draw,
    brax's AutoResetWrapper replays the first.  (One test: each stack's reset + step is a ~25 s compile.)"""
    ours = wrap_for_brax_training(_adapter())  # episode_length = the 0.3 s time limit = 3 steps
    theirs = brax_training.wrap(_adapter(), episode_length=3)
    keys = jax.random.split(jax.random.PRNGKey(1), 2)  # brax uses raw keys
    for env, expect_same in ((ours, False), (theirs, True)):
        state = jax.jit(env.reset)(keys)
        first = np.asarray(state.pipeline_state.people.pos[:, 0])
        step = jax.jit(env.step)
        for _ in range(3):  # the 0.3 s time limit ends the episode on the 3rd step
            state = step(state, jnp.zeros((2, 2)))
        assert state.obs.shape == (2, _adapter().observation_size)
        assert np.isfinite(np.asarray(state.obs)).all()
        assert np.asarray(state.done).all()
        after = np.asarray(state.pipeline_state.people.pos[:, 0])
        assert np.allclose(first, after) == expect_same
        assert np.asarray(state.info["truncation"]).all()
        state = step(state, jnp.zeros((2, 2)))  # and the step after the reset runs on
        assert not np.asarray(state.done).any() and np.isfinite(np.asarray(state.obs)).all()
