"""End-to-end DDPG training on the stub env: learning, retracing, exact resume, errors, NaN guard."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest
from stub_env import make_stub_factory

from attend_jax.agents.ddpg import train as tr
from attend_jax.config import load_config

MAP = (3, 10, 10)  # pool 2 -> 5 x 5 -> one 5 x 5 patch: the smallest map conv_small accepts

TINY = [
    "train.n_envs=8",
    "train.batch_size=32",
    "train.buffer_bytes=2000000",
    "train.learning_starts=80",
    "train.steps_per_chunk=5",
    "train.updates_per_step=1.0",
    "train.log_every_chunks=2",
    "train.checkpoint_every_chunks=3",
    "eval.every_steps=80",
    "eval.train_trials=8",
]


def _cfg(*extra: str):
    return load_config(None, [*TINY, *extra])


def test_learns_stub_task_past_threshold_without_retracing(tmp_path):
    # Random actions earn -4/3 per step (-13.3 per 10-step episode), a = 0 earns -2/3 per step (-6.7).
    env_traces: list[int] = []  # a list in the env also keeps the compiled-program cache out of the way
    cfg = _cfg(
        "train.n_envs=16",
        "train.total_env_steps=6400",
        "train.actor_lr=1.0e-3",
        "train.steps_per_chunk=10",
        "eval.every_steps=1600",
        "eval.train_trials=32",
    )
    factory = make_stub_factory(MAP, episode_len=10, trace_count=env_traces)
    summary = tr.train(cfg, tmp_path / "run", env_factory=factory, progress=False)
    assert summary["env_steps"] == 6400
    assert summary["eval"]["return"] > -1.5, summary["eval"]
    # 40 chunks (collect-only and collect+update), 4 evaluations, 3 checkpoints: each body traced once.
    assert tr.TRACE_COUNTS == {
        "collect_chunk": 1,
        "collect": 1,
        "update_chunk": 1,
        "update_step": 1,
        "evaluate": 1,
    }
    assert len(env_traces) == 3  # collect + the evaluation rollout + eval_shape of its info
    lines = [json.loads(x) for x in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert any("loss/critic_loss" in x for x in lines)
    assert sum("eval/return" in x for x in lines) == 4
    for name in ("config.yaml", "policy.npz", "policy.json", "tb"):
        assert (tmp_path / "run" / name).exists()


# Host-driven loop and TD3 switches on, so the exact-resume test also covers the host loop, twin critics,
# target smoothing and policy delay.
EXT = [
    "train.network=mlp",
    "train.loop=host",
    "train.twin_critics=true",
    "train.policy_delay=2",
    "train.target_noise=0.2",
    "eval.train_trials=0",
]


def test_resume_continues_exactly_without_retracing(tmp_path):
    env_traces: list[int] = []
    factory = make_stub_factory((6,), episode_len=7, terminal_prob=0.05, trace_count=env_traces)
    full = _cfg("train.total_env_steps=240", *EXT)
    tr.train(full, tmp_path / "a", env_factory=factory, progress=False)
    # 6 chunks of 5 single-step calls, then 5 single-update calls: each body traced once ...
    assert tr.TRACE_COUNTS == {"collect": 1, "update": 1, "update_step": 1}
    assert len(env_traces) == 1
    half = _cfg("train.total_env_steps=120", *EXT)
    tr.train(half, tmp_path / "b", env_factory=factory, progress=False)
    tr.train(full, tmp_path / "b", resume=True, env_factory=factory, progress=False)
    # ... and never again in later runs with the same static config (a resume included).
    assert tr.TRACE_COUNTS == {} and len(env_traces) == 1
    a = tr.state_to_numpy(tr.load_checkpoint(full, tmp_path / "a", factory))
    b = tr.state_to_numpy(tr.load_checkpoint(full, tmp_path / "b", factory))
    assert int(a.steps) == int(b.steps) == 240 // 8
    flat_a, tree_a = jax.tree_util.tree_flatten(a)
    flat_b, tree_b = jax.tree_util.tree_flatten(b)
    assert tree_a == tree_b
    for x, y in zip(flat_a, flat_b, strict=True):
        np.testing.assert_array_equal(x, y)
    pa, pb = np.load(tmp_path / "a" / "policy.npz"), np.load(tmp_path / "b" / "policy.npz")
    for k in pa.files:
        np.testing.assert_array_equal(pa[k], pb[k])


def test_expected_errors_are_one_line(tmp_path):
    factory = make_stub_factory((6,))
    with pytest.raises(tr.TrainError, match="no checkpoint"):
        tr.train(_cfg("train.network=mlp"), tmp_path / "x", resume=True, env_factory=factory, progress=False)
    with pytest.raises(tr.TrainError, match="buffer_bytes=1000 is too small"):
        tr.train(
            _cfg("train.network=mlp", "train.buffer_bytes=1000"),
            tmp_path / "y",
            env_factory=factory,
            progress=False,
        )
    with pytest.raises(tr.TrainError, match="expects a \\(C, N, N\\) map"):
        tr.train(_cfg("train.network=conv_small"), tmp_path / "z", env_factory=factory, progress=False)


def test_nan_guard_stops_and_keeps_last_good_checkpoint(tmp_path):
    # rewards of -1e38 * |a - a*|^2 overflow float32: the critic goes inf/NaN at the first update chunk.
    # Same static config as the resume test (reward_scale is a traced env param), so no recompilation.
    factory = make_stub_factory((6,), episode_len=7, reward_scale=1.0e38, terminal_prob=0.05)
    cfg = _cfg(
        "train.total_env_steps=400", "train.learning_starts=200", "train.checkpoint_every_chunks=2", *EXT
    )
    with pytest.raises(tr.TrainError, match="non-finite.*last good checkpoint: step 160"):
        tr.train(cfg, tmp_path / "run", env_factory=factory, progress=False)
    ts = tr.load_checkpoint(cfg, tmp_path / "run", factory)
    assert bool(tr.params_finite(ts.nets))
    # a checkpoint whose tree differs from the state this config builds (here: one critic, not twin) is a
    # one-line TrainError, not orbax's structure dump
    single = _cfg("train.total_env_steps=400", "train.learning_starts=200", "train.checkpoint_every_chunks=2",
                  *[x for x in EXT if x != "train.twin_critics=true"], "train.twin_critics=false")
    with pytest.raises(tr.TrainError, match="does not fit this version's training state") as err:
        tr.load_checkpoint(single, tmp_path / "run", factory)
    assert "\n" not in str(err.value)


def test_init_actor_loads_exported_weights(tmp_path):
    factory = make_stub_factory((6,), episode_len=7, terminal_prob=0.05)
    base = _cfg("train.total_env_steps=80", *EXT)
    tr.train(base, tmp_path / "a", env_factory=factory, progress=False)
    # a run initialised from a's export starts with exactly those weights (actor and its target)
    learner = tr.make_learner(base, factory(base)[0])
    ts = jax.jit(learner.init)(jax.random.PRNGKey(1), factory(base)[1], tr.losses.hparams_from_config(base.train))
    ts = tr._with_initial_actor(ts, str(tmp_path / "a"), learner.env, base.train.network)
    exported = np.load(tmp_path / "a" / "policy.npz")
    flat = {"/".join(str(getattr(k, "key", k)) for k in path): np.asarray(v)
            for path, v in jax.tree_util.tree_flatten_with_path(ts.nets.actor)[0]}
    assert set(flat) == set(exported.files)
    for k in exported.files:
        np.testing.assert_array_equal(flat[k], exported[k])
    for x, y in zip(jax.tree.leaves(ts.nets.actor), jax.tree.leaves(ts.nets.actor_target), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    # and the training entry point accepts it; a wrong directory is a one-line TrainError
    tr.train(_cfg("train.total_env_steps=80", *EXT, f"train.init_actor={tmp_path / 'a'}"), tmp_path / "b",
             env_factory=factory, progress=False)
    with pytest.raises(tr.TrainError, match="init_actor: .* has no policy.json"):
        tr.train(_cfg("train.total_env_steps=80", *EXT, f"train.init_actor={tmp_path / 'nothing'}"),
                 tmp_path / "c", env_factory=factory, progress=False)
