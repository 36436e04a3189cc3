"""Ray Tune backend of the sweep: a 2-trial static grid on a 1-CPU local Ray cluster (skipped without ray)."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest
import yaml
from stub_env import make_stub_factory

from attend_jax.agents.ddpg.ray_sweep import build_trials
from attend_jax.config import ConfigError

TESTS = Path(__file__).resolve().parents[1]
TINY = [
    "train.n_envs=4",
    "train.buffer_bytes=400000",
    "train.learning_starts=16",
    "train.steps_per_chunk=4",
    "train.updates_per_step=1.0",
    "train.network=mlp",
    "train.log_every_chunks=1",
    "train.total_env_steps=48",
    "eval.train_trials=4",
]


def test_trials_cover_grid_times_seeds_and_validate_on_the_driver():
    trials = build_trials(None, [*TINY, "train.seed=5"], 2, ["train.batch_size=16,32", "obs.kind=lid"])
    assert [(lab["train.batch_size"], lab["seed"]) for _, lab in trials] == [(16, 5), (16, 6), (32, 5), (32, 6)]
    assert [(c.train.batch_size, c.train.seed, c.obs.kind) for c, _ in trials] == [
        (16, 5, "lid"), (16, 6, "lid"), (32, 5, "lid"), (32, 6, "lid")]
    with pytest.raises(ConfigError, match="batch_size"):
        build_trials(None, TINY, 1, ["train.batch_size=16,sixteen"])


def test_two_trial_static_grid_on_local_ray(tmp_path):
    ray = pytest.importorskip("ray", reason="ray is not installed (the [ray] extra: pip install 'ray[tune]')")
    pytest.importorskip("ray.tune", reason="ray is installed without Tune (pip install 'ray[tune]')")
    from attend_jax.agents.ddpg.ray_sweep import ray_sweep

    path = os.pathsep.join([str(TESTS), str(TESTS.parent), os.environ.get("PYTHONPATH", "")])
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": path}})  # the workers import stub_env from tests/
    try:
        rows = ray_sweep(None, TINY, 1, ["train.batch_size=16,32"], tmp_path, cpus_per_trial=1.0,
                         env_factory=make_stub_factory((6,)))
    finally:
        ray.shutdown()
    assert [(r["run"], r["train.batch_size"], r["seed"], r["error"]) for r in rows] == [(0, 16, 0, ""), (1, 32, 0, "")]
    for r in rows:
        # 48 env steps / (4 envs x 4 steps) = 3 chunks; updates from the second chunk (16 stored): 2 x 4
        assert (r["env_steps"], r["updates"]) == (48, 8), r
        assert "eval/return" in r and "loss/critic_loss" in r
    for i, bs in enumerate((16, 32)):
        run = tmp_path / "trials" / f"{i:03d}"
        assert yaml.safe_load((run / "config.yaml").read_text())["train"]["batch_size"] == bs
        assert (run / "policy.npz").is_file()
    assert json.loads((tmp_path / "results.json").read_text())["meta"]["trials"] == 2
    assert (tmp_path / "results.csv").read_text().count("\n") == 3


def test_ray_backend_without_ray_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    from attend_jax.cli.sweep import main

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError, as where it is not installed
    assert main(["--backend", "ray", "--set", "train.n_envs=4", "--grid", "train.batch_size=16,32",
                 "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --backend ray: ray[tune] is not installed; pip install 'attend_jax[ray]' "
                   "(or: pip install 'ray[tune]')"]
