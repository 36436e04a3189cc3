"""On-policy action gap (experiments/diagnostics.py): bookkeeping against the protocol, the teacher at the
reset states, the critic branch against a direct critic call, and bad input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from attend_jax.config import ConfigError, load_config
from attend_jax.eval.protocol import get_protocol, protocol_config
from experiments.diagnostics import action_gap

ROOT = Path(__file__).resolve().parents[2]
STEPS = 25  # episodes cut at 2.5 s: enough for the buckets 0-1, 1-2 and 2-5 s


@pytest.fixture(scope="module")
def walk_cfg():
    return protocol_config("geometric", scenario="walk")


@pytest.fixture(scope="module")
def self_gap(walk_cfg):
    """The geometric attendant against itself as the teacher, 4 cases of 2.5 s."""
    return action_gap("geometric", walk_cfg, "geometric", trials=4, max_steps=STEPS)


def test_self_gap_is_zero_and_steps_match_the_protocol(walk_cfg, self_gap):
    rep = self_gap
    # in the walking scenario the protocol's geometric attendant and the geometric teacher are the same map
    assert rep["all"]["gap_abs"] == [0.0, 0.0] and rep["all"]["gap_sq"] == 0.0
    assert rep["all"]["policy_mean"] == rep["all"]["teacher_mean"]
    # every step of every episode counts once: the totals are the protocol's episode lengths
    proto = get_protocol("geometric", walk_cfg, None, STEPS)
    lengths = np.asarray(proto.run(*proto.reset(jnp.arange(4, dtype=jnp.int32)))["length"])
    assert rep["all"]["steps"] == int(lengths.sum())
    assert rep["mean_episode_s"] == pytest.approx(lengths.sum() * 0.1 / 4)
    assert sum(g["steps"] for g in rep["by_user_state"].values()) == rep["all"]["steps"]
    assert sum(b["steps"] for b in rep["by_time_s"]) == rep["all"]["steps"]
    assert rep["by_time_s"][0]["steps"] == 4 * min(10, int(lengths.min()))  # the first second, while all live
    assert rep["first_step"]["steps"] == 4
    assert rep["by_time_s"][-1]["to_s"] is None and rep["case_list_version"].startswith("cases-v3-walk-n4-")
    # every case either ended one way or was cut at STEPS; the protocol's own counts agree
    out = rep["outcomes"]
    pc = proto.report(proto.run(*proto.reset(jnp.arange(4, dtype=jnp.int32))))
    assert (out["goal"], out["collision"], out["lost"], out["time_limit"], out["unfinished"]) == (
        pc["goal"], pc["collision"], pc["lost"], pc["time_limit"], pc["unfinished"])


def test_other_teacher_sees_the_same_episodes_and_is_scored_at_the_reset_states(walk_cfg, self_gap):
    own = self_gap
    rep = action_gap("geometric", walk_cfg, "dwa", trials=4, max_steps=STEPS)
    # the policy drives, so the visited states and its actions do not depend on the teacher asked
    assert rep["all"]["steps"] == own["all"]["steps"]
    assert rep["all"]["policy_mean"] == pytest.approx(own["all"]["policy_mean"], abs=1e-6)
    assert rep["all"]["gap_sq"] > 0.01
    # first step: the DWA's action at the reset states, computed here directly
    proto = get_protocol("geometric", walk_cfg, None, STEPS)
    _, _, states = proto.reset(jnp.arange(4, dtype=jnp.int32))
    e = jax.jit(jax.vmap(lambda s: proto.env.expert_action(s, proto.params, "dwa")))(states)
    a = proto.batch_policy(None, states)
    np.testing.assert_allclose(rep["first_step"]["teacher_mean"], np.asarray(e).mean(0), atol=1e-6)
    np.testing.assert_allclose(rep["first_step"]["gap_abs"], np.abs(np.asarray(a - e)).mean(0), atol=1e-6)


def test_teacher_driver_runs_the_teachers_episodes(walk_cfg, self_gap):
    # the DWA drives and the geometric attendant is only asked: the episodes are the DWA's, not the geometric's
    rep = action_gap("geometric", walk_cfg, "dwa", trials=4, max_steps=STEPS, driver="teacher")
    proto = get_protocol("dwa", walk_cfg, None, STEPS)
    lengths = np.asarray(proto.run(*proto.reset(jnp.arange(4, dtype=jnp.int32)))["length"])
    assert rep["driver"] == "teacher" and rep["all"]["steps"] == int(lengths.sum())
    # the reset states do not depend on the driver; the later states do
    assert rep["first_step"]["policy_mean"] == pytest.approx(self_gap["first_step"]["policy_mean"], abs=1e-6)
    assert rep["all"]["policy_mean"] != pytest.approx(self_gap["all"]["policy_mean"], abs=1e-3)


def test_bad_input_is_a_config_error(walk_cfg):
    with pytest.raises(ConfigError, match="teacher: unknown 'oracle'"):
        action_gap("geometric", walk_cfg, "oracle", trials=2)
    with pytest.raises(ConfigError, match="time_edges_s: must start at 0"):
        action_gap("geometric", walk_cfg, "dwa", trials=2, time_edges_s=(1.0, 2.0))
    with pytest.raises(ConfigError, match="driver: unknown 'robot'"):
        action_gap("geometric", walk_cfg, "dwa", trials=2, driver="robot")
    with pytest.raises(ConfigError, match="trials: must be >= 1"):
        action_gap("geometric", walk_cfg, "dwa", trials=0)


def test_cli_bad_input_is_one_line():
    for argv, msg in ((["--teacher", "oracle"], "teacher: unknown 'oracle'"),
                      (["--time-edges", "0,a"], "--time-edges: expected comma-separated seconds")):
        p = subprocess.run([sys.executable, str(ROOT / "experiments" / "action_gap.py"), "--policy", "geometric", *argv],
                           capture_output=True, text=True, cwd=ROOT)
        assert p.returncode == 2 and msg in p.stderr and "Traceback" not in p.stderr, p.stderr


@pytest.mark.slow
def test_critic_branch_scores_both_actions_with_the_runs_first_critic(tmp_path):
    from attend_jax.agents.ddpg import train as tr
    from attend_jax.env.env import make_env

    sets = ["obs.kind=lid", "train.network=mlp", "train.n_envs=4", "train.batch_size=8", "train.buffer_bytes=2000000",
            "train.learning_starts=8", "train.steps_per_chunk=2", "train.updates_per_step=1.0",
            "train.total_env_steps=16", "train.checkpoint_every_chunks=1", "train.twin_critics=true",
            "eval.every_steps=1000000", "eval.train_trials=2"]
    run = tmp_path / "run"
    tr.train(load_config(ROOT / "configs" / "walk.yaml", sets), run, progress=False)
    cfg = protocol_config(str(run))
    rep = action_gap(str(run), cfg, "geometric", trials=3, max_steps=5, critic_run=run)
    # the first step, scored here with the restored first critic at the reset observations
    rcfg = load_config(run / "config.yaml")
    env, _ = make_env(rcfg)
    ts = tr.load_checkpoint(rcfg, run)
    crit = tr.make_learner(rcfg, env).critic
    cp = jax.tree.map(lambda x: x[0], ts.nets.critic)
    proto = get_protocol(str(run), cfg, None, 5)
    _, obs, states = proto.reset(jnp.arange(3, dtype=jnp.int32))
    a = proto.batch_policy(obs, states)
    e = jax.jit(jax.vmap(lambda s: proto.env.expert_action(s, proto.params, "geometric")))(states)
    qa, qe = np.asarray(crit.apply(cp, obs, a)), np.asarray(crit.apply(cp, obs, e))
    f = rep["first_step"]
    assert f["q_policy"] == pytest.approx(float(qa.mean()), abs=1e-4)
    assert f["q_teacher"] == pytest.approx(float(qe.mean()), abs=1e-4)
    assert f["critic_prefers_policy"] == pytest.approx(float((qa > qe).mean()))
    with pytest.raises(FileNotFoundError, match="no config.yaml"):
        action_gap(str(run), cfg, "geometric", trials=2, max_steps=2, critic_run=tmp_path / "nothing")
