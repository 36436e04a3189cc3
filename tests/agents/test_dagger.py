"""DAgger trainer: settings validation, and a tiny run that fits its labels and exports a runnable student."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from attend_jax.agents.dagger import DaggerSettings, ou_coefficients, train_dagger
from attend_jax.agents.ddpg.train import TrainError
from attend_jax.config import load_config

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("bad", [dict(iterations=0), dict(beta0=1.5), dict(lr=0.0), dict(rollout_steps=0),
                                 dict(teacher_noise=-0.1), dict(teacher_noise_corr_s=0.0)])
def test_settings_are_checked(bad: dict) -> None:
    DaggerSettings().check()  # the stand-alone defaults are valid, so each error below is the bad knob's
    with pytest.raises(TrainError, match=next(iter(bad))):
        DaggerSettings(**bad).check()


def test_cli_bad_key_is_one_line() -> None:
    r = subprocess.run([sys.executable, str(ROOT / "scripts/train_dagger.py"), "--config", "configs/walk.yaml",
                        "--set", "train.no_such_key=1"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2
    assert "no_such_key" in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_tiny_run_fits_labels_and_exports(tmp_path: Path) -> None:
    from attend_jax.policy_io.format import load_policy, run_policy

    cfg = load_config("configs/walk.yaml", ["obs.kind=lid", "train.network=mlp", "train.n_envs=4",
                                            "eval.train_trials=2", "train.expert=dwa", "train.batch_size=32"])
    s = DaggerSettings(iterations=3, rollout_steps=16, updates_per_iter=200, dataset_size=512, lr=1e-3)
    out = train_dagger(cfg, tmp_path, s, progress=False)
    lines = [json.loads(x) for x in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert len(lines) == 3 and lines[-1]["dataset"] == 3 * 4 * 16 == out["env_steps"]
    assert [x["beta"] for x in lines] == pytest.approx([1.0, 0.85, 0.85 ** 2])
    # the student fits the teacher's labels: its loss falls well below the first iteration's
    assert lines[-1]["bc_loss"] < 0.7 * lines[0]["bc_loss"]
    meta, arrays = load_policy(tmp_path)
    assert meta["input"]["obs_kind"] == "lid"
    obs = np.random.default_rng(0).normal(size=(5, *meta["input"]["shape"])).astype(np.float32)
    a = run_policy(meta, arrays, obs)
    assert a.shape == (5, 2) and np.all(np.abs(a) <= 1.0)
    assert (tmp_path / "best" / "policy.json").is_file()
    # the saved config is the whole run config, loadable as such
    assert load_config(tmp_path / "config.yaml") == cfg
    assert json.loads((tmp_path / "dagger.json").read_text())["iterations"] == 3


def test_teacher_noise_has_the_stationary_std_and_correlation_time_asked_for() -> None:
    # simulate the discrete process with numpy: std 0.2, correlation time 1 s at dt 0.1 s
    theta, kick = ou_coefficients(0.1, 0.2, 1.0)
    assert theta == pytest.approx(0.1)
    rng = np.random.default_rng(0)
    n, rows = np.zeros(2000), []  # 2,000 independent processes, 600 steps
    for _ in range(600):
        n = (1.0 - theta) * n + kick * rng.standard_normal(n.size)
        rows.append(n)
    tail = np.stack(rows)[200:]  # past the start-up transient (20 correlation times)
    assert tail.std() == pytest.approx(0.2, rel=0.03)
    lag = 10
    r = np.mean(tail[lag:] * tail[:-lag]) / tail.var()
    assert r == pytest.approx(0.9 ** lag, abs=0.03)  # (1 - theta) ** k: ~e^-1 after one correlation time
    assert ou_coefficients(0.1, 0.3, 0.05) == (1.0, pytest.approx(0.3))  # shorter than a step: white noise
