"""Sweep: seeds x grid in one vmapped program on the stub env."""

from __future__ import annotations

import json

import pytest
from stub_env import make_stub_factory

from attend_jax.agents.ddpg.sweep import build_runs, parse_grid, sweep
from attend_jax.agents.ddpg.train import TrainError
from attend_jax.config import load_config

TINY = [
    "train.n_envs=8",
    "train.batch_size=32",
    "train.buffer_bytes=4000000",
    "train.learning_starts=80",
    "train.steps_per_chunk=10",
    "train.updates_per_step=1.0",
    "train.network=mlp",
    "eval.train_trials=16",
    "train.total_env_steps=1600",
]


@pytest.mark.slow  # ~25-50 s on 2 shared cores, almost all of it compiling the vmapped programs
def test_sweep_table_and_learning_rate_effect(tmp_path):
    cfg = load_config(None, TINY)
    grid = parse_grid(["train.actor_lr=0.0,3.0e-3"])
    rows = sweep(cfg, 2, grid, tmp_path, env_factory=make_stub_factory((6,)), progress=False)
    assert [(r["train.actor_lr"], r["seed"]) for r in rows] == [(0.0, 0), (0.0, 1), (3.0e-3, 0), (3.0e-3, 1)]
    # actor_lr = 0 keeps the initial (near-zero) policy: about -2/3 per step; a learning actor beats it.
    frozen = [r["eval/return"] for r in rows[:2]]
    learnt = [r["eval/return"] for r in rows[2:]]
    assert min(learnt) > max(frozen) + 1.0, (frozen, learnt)
    assert frozen[0] != frozen[1]  # seeds differ
    assert json.loads((tmp_path / "results.json").read_text())["meta"]["runs"] == 4
    assert (tmp_path / "results.csv").read_text().count("\n") == 5


@pytest.mark.parametrize(
    "item, msg",
    [
        ("train.batch_size=32,64", "not a traced hyperparameter"),
        ("obs.resolution=25,50", "only float fields are traced"),
        ("train.nope=1.0", "unknown config key"),
    ],
)
def test_static_grid_keys_are_refused(item, msg):
    with pytest.raises(TrainError, match=msg):
        build_runs(load_config(None, TINY), 1, parse_grid([item]))
