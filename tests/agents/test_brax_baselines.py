"""brax SAC / PPO baselines: the exported policy computes brax's own deterministic action.

The oracle is brax's inference function (``make_inference_fn(...)(params, deterministic=True)``: its
normaliser, its MLP, its tanh-normal ``mode``), against our numpy ``run_policy`` on the exported arrays.
The fast tests build brax's networks directly (no env, no training); the slow ones train a few hundred steps
of each algorithm through ``train_brax`` (compiling brax's programs takes minutes on this CPU).
"""

from __future__ import annotations

import functools
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.training.acme import running_statistics, specs
from brax.training.agents.ppo import networks as ppo_networks
from brax.training.agents.sac import networks as sac_networks
from flax import linen

from attend_jax.agents.brax_baselines import (
    HIDDEN,
    brax_config,
    brax_deterministic_actions,
    brax_to_actor_params,
    parse_settings,
    train_brax,
)
from attend_jax.agents.networks import NETWORKS
from attend_jax.config import ConfigError, load_config
from attend_jax.policy_io.format import layer_table, load_policy, run_policy
from attend_jax.policy_io.load import exported_actor
from attend_jax.runtime.policy import PolicyRunner

N_OBS = 744  # LID: 720 beams + 4 + 4 x 5 others


def _normaliser(rng: np.random.Generator) -> tuple[running_statistics.RunningStatisticsState, np.ndarray]:
    """brax running statistics over LID-like data: per-feature means in [0, 1], stds 0.05 .. 0.5."""
    mean = rng.uniform(0.0, 1.0, N_OBS)
    std = rng.uniform(0.05, 0.5, N_OBS)
    data = (mean + std * rng.standard_normal((2048, N_OBS))).astype(np.float32)
    state = running_statistics.init_state(specs.Array((N_OBS,), jnp.dtype("float32")))
    return running_statistics.update(state, jnp.asarray(data)), data


def _numpy_actions(actor: dict, obs: np.ndarray) -> np.ndarray:
    p = actor["params"]
    arrays = {f"params/trunk/dense0/{k}": v for k, v in p["trunk"]["dense0"].items()}
    arrays.update({f"params/{name}/{k}": v for name in ("hidden", "out") for k, v in p[name].items()})
    meta = {"input": {"shape": [N_OBS]}, "layers": layer_table(NETWORKS["mlp"], (N_OBS,))}
    return run_policy(meta, arrays, obs)


@pytest.mark.parametrize("algo", ["sac", "ppo"])
@pytest.mark.parametrize("normalise", [False, True])
def test_conversion_matches_brax_inference(algo: str, normalise: bool) -> None:
    rng = np.random.default_rng(0)
    stats, data = _normaliser(rng)
    prep = running_statistics.normalize if normalise else (lambda x, _: x)
    if algo == "sac":
        nets = sac_networks.make_sac_networks(N_OBS, 2, preprocess_observations_fn=prep, hidden_layer_sizes=HIDDEN)
        make = sac_networks.make_inference_fn(nets)
    else:
        nets = ppo_networks.make_ppo_networks(N_OBS, 2, preprocess_observations_fn=prep,
                                              policy_hidden_layer_sizes=HIDDEN, activation=linen.relu)
        make = ppo_networks.make_inference_fn(nets)
    policy_params = nets.policy_network.init(jax.random.PRNGKey(1))
    # a bias on the loc outputs so the actions spread over (-1, 1) instead of sitting near 0
    out = policy_params["params"]["hidden_2"]
    out["bias"] = out["bias"].at[:2].set(jnp.array([0.5, -0.7]))
    params = (stats, policy_params) if algo == "sac" else (stats, policy_params, None)
    obs = data[:32]
    want = np.asarray(make(params, deterministic=True)(jnp.asarray(obs), jax.random.PRNGKey(0))[0])
    got = _numpy_actions(brax_to_actor_params(policy_params, stats if normalise else None, N_OBS), obs)
    assert want.shape == got.shape == (32, 2)
    assert np.abs(want).max() < 0.999 and np.std(want) > 0.05  # not saturated, not constant
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)


def test_conversion_rejects_other_layouts() -> None:
    nets = sac_networks.make_sac_networks(N_OBS, 2, hidden_layer_sizes=(64, 64))
    with pytest.raises(ConfigError, match="mlp"):
        brax_to_actor_params(nets.policy_network.init(jax.random.PRNGKey(0)), None, N_OBS)


def test_config_and_settings_errors() -> None:
    with pytest.raises(ConfigError, match="obs.kind"):
        brax_config(load_config("configs/walk.yaml"))  # base.yaml's ldm
    assert brax_config(load_config("configs/walk.yaml", ["obs.kind=lid"])).train.network == "mlp"
    with pytest.raises(ConfigError, match="unknown sac setting"):
        parse_settings("sac", ["num_minibatches=4"])
    with pytest.raises(ConfigError, match="expected int"):
        parse_settings("ppo", ["num_envs=2.5"])
    with pytest.raises(ConfigError, match="must divide"):
        parse_settings("ppo", ["num_envs=3"])
    assert parse_settings("ppo", ["learning_rate=1"]).learning_rate == 1.0


# -- end to end: a tiny run of each algorithm ----------------------------------------------------------------
TINY = {
    "sac": (600, ["num_envs=4", "batch_size=32", "grad_updates_per_step=1", "min_replay_size=64",
                  "num_evals=2", "num_eval_envs=2"]),
    "ppo": (400, ["num_envs=4", "batch_size=4", "num_minibatches=2", "unroll_length=5",
                  "num_updates_per_batch=1", "num_evals=2", "num_eval_envs=2"]),
}


@functools.cache
def _reset_obs() -> np.ndarray:
    from attend_jax.env.env import make_env

    env, params = make_env(_tiny_cfg())
    obs, _ = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(jax.vmap(jax.random.key)(jnp.arange(6)), params)
    return np.asarray(obs)


def _tiny_cfg():  # noqa: ANN202
    return load_config("configs/walk.yaml", ["obs.kind=lid", "env.time_limit_s=2.0"])


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_tiny_run_exports_brax_policy(algo: str, tmp_path) -> None:  # noqa: ANN001
    steps, hp = TINY[algo]
    run = train_brax(algo, _tiny_cfg(), tmp_path, steps, seed=3, settings=parse_settings(algo, hp))
    assert run.summary["timesteps"] >= steps
    assert run.summary["final_eval_reward"] is not None
    for name in ("policy.npz", "policy.json", "config.yaml", "log.jsonl", "brax.json"):
        assert (tmp_path / name).is_file(), name
    rows = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [0, run.summary["timesteps"]]  # num_evals=2: at 0 and at the end
    meta, arrays = load_policy(tmp_path)
    assert meta["network"] == "mlp" and meta["input"]["obs_kind"] == "lid"
    assert meta["trainer"]["name"] == f"brax_{algo}"
    obs = _reset_obs()
    want = brax_deterministic_actions(run, obs)
    np.testing.assert_allclose(run_policy(meta, arrays, obs), want, atol=1e-5, rtol=0)
    _, apply = exported_actor(tmp_path)  # what scripts/evaluate.py runs
    np.testing.assert_allclose(np.asarray(apply(jnp.asarray(obs))), want, atol=1e-5, rtol=0)
    runner = PolicyRunner.load(tmp_path)  # the robot runtime
    np.testing.assert_allclose(runner.act_batch(obs), want, atol=1e-5, rtol=0)
