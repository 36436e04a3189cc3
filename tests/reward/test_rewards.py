"""Rewards against the paper's equations (1)-(7) evaluated by hand."""

import math

import jax
import jax.numpy as jnp
import pytest

from attend_jax.config import RewardConfig
from attend_jax.reward.rewards import (
    RewardParams,
    heading_sit_talk,
    heading_walk,
    position_sit,
    position_talk,
    position_walk,
    reward_terms,
    reward_terms_by_state,
    rot_acc,
    trans_acc,
)

PI = math.pi


@pytest.mark.parametrize("acc,want", [(0.0, 0.0), (0.3, 0.0), (0.31, -0.01), (1.0, -0.7), (2.5, -2.2)])
def test_trans_acc(acc, want):
    assert float(trans_acc(acc)) == pytest.approx(want, abs=1e-6)


@pytest.mark.parametrize("acc,want", [(0.5, 0.0), (PI / 6, 0.0), (1.0, PI / 6 - 1.0), (3.0, PI / 6 - 3.0)])
def test_rot_acc(acc, want):
    assert float(rot_acc(acc)) == pytest.approx(want, abs=1e-6)


@pytest.mark.parametrize(
    "theta,want",
    [(0.0, 0.0), (PI / 2, 0.0), (PI / 2 + 0.01, -1.0), (-PI / 2 - 0.01, -1.0), (3.0, -1.0),
     (2 * PI - 0.1, 0.0), (-(2 * PI - 0.1), 0.0), (PI, -1.0), (-PI, -1.0)],
)
def test_heading_walk(theta, want):
    assert float(heading_walk(theta)) == want


@pytest.mark.parametrize(
    "theta,want",
    [(0.0, 0.0), (PI / 4, 0.0), (1.0, PI / 4 - 1.0), (-1.0, PI / 4 - 1.0), (PI, PI / 4 - PI),
     (2 * PI - 1.0, PI / 4 - 1.0), (2 * PI - 0.5, 0.0)],  # 2pi - 1 wraps to -1 -> pi/4 - 1 = -0.2146
)
def test_heading_sit_talk(theta, want):
    assert float(heading_sit_talk(theta)) == pytest.approx(want, abs=1e-5)


def test_position_walk():
    # far: 1 - d
    assert float(position_walk(2.0, 0.0)) == pytest.approx(-1.0, abs=1e-6)
    assert float(position_walk(0.0, -1.5)) == pytest.approx(-0.5, abs=1e-6)
    # at a lobe centre (-0.2, 0.7): d = 0.728 < 1 -> distrib = 1 (the other lobe is 1.4 m away: 7e-22)
    assert float(position_walk(-0.2, 0.7)) == pytest.approx(1.0, abs=1e-5)
    # (0.05, 0.7): exp(-0.5 (0.25/0.25)^2) = exp(-0.5) = 0.60653
    assert float(position_walk(0.05, 0.7)) == pytest.approx(math.exp(-0.5), abs=1e-5)
    # (-0.2, 0.5): exp(-0.5 (0.2/0.2)^2) = 0.60653 ; d = 0.539
    assert float(position_walk(-0.2, -0.5)) == pytest.approx(math.exp(-0.5), abs=1e-5)
    # d exactly 1.0 is not "> 1": distrib at (0.6, 0.8): exp(-0.5((0.8/0.25)^2 + (0.1/0.2)^2)) = exp(-5.245)
    assert float(position_walk(0.6, 0.8)) == pytest.approx(math.exp(-0.5 * (3.2**2 + 0.5**2)), abs=1e-5)


def test_position_sit():
    # at d = 1.3, theta = pi/4: 1
    c = 1.3 / math.sqrt(2)
    assert float(position_sit(c, c)) == pytest.approx(1.0, abs=1e-6)
    assert float(position_sit(c, -c)) == pytest.approx(1.0, abs=1e-6)
    # straight ahead at 1.3 m: exp(-8 (pi/4)^2) = exp(-4.9348) = 0.007192
    assert float(position_sit(1.3, 0.0)) == pytest.approx(math.exp(-8 * (PI / 4) ** 2), abs=1e-6)
    # at 1.0 m on the front-left diagonal: exp(-16 * 0.09) = exp(-1.44) = 0.23693
    assert float(position_sit(1 / math.sqrt(2), 1 / math.sqrt(2))) == pytest.approx(math.exp(-1.44), abs=1e-6)
    # behind (theta = pi): nearest lobe is 3pi/4 away -> exp(-8 (3pi/4)^2) ~ 1.2e-19
    assert float(position_sit(-1.3, 0.0)) == pytest.approx(0.0, abs=1e-9)


def test_position_talk_wrap():
    assert float(position_talk(0.0, 1.0)) == pytest.approx(1.0, abs=1e-6)
    assert float(position_talk(0.0, -1.0)) == pytest.approx(1.0, abs=1e-6)
    # theta = atan2(-1e-3, -1) ~ -pi + 1e-3 : wrapped distance to -pi/2 is pi/2 - 1e-3 (not 3pi/2)
    th = math.atan2(-1e-3, -1.0)
    want = math.exp(-16 * (math.hypot(1e-3, 1.0) - 1.0) ** 2) * math.exp(-8 * (th + PI / 2) ** 2)
    assert float(position_talk(-1.0, -1e-3)) == pytest.approx(want, rel=1e-4)
    assert want > 1e3 * math.exp(-8 * (1.5 * PI) ** 2) and want == pytest.approx(math.exp(-8 * (PI / 2) ** 2), rel=5e-2)


def _terms(name, **kw):
    p = RewardParams.from_config(RewardConfig())
    args = dict(robot_pose=jnp.array([0.0, 0.0, 0.0]), prev_cmd=jnp.array([0.0, 0.0]), cmd=jnp.array([0.0, 0.0]),
                target_pos=jnp.array([0.2, -0.7]), target_yaw=jnp.array(0.0), collided=jnp.array(False),
                lost=jnp.array(False), dt=0.1)
    args.update(kw)
    return {k: float(v) for k, v in reward_terms(name, params=p, **args).items()}


def test_reward_terms_walk():
    # robot at (0,0) facing +x; target at (0.2, -0.7) facing +x -> robot at (-0.2, 0.7) in its frame: distrib 1
    t = _terms("walk", cmd=jnp.array([0.1, 0.2]))  # acc_t = 1.0 -> -0.7; acc_r = 2.0 -> pi/6 - 2
    assert t["relative_position"] == pytest.approx(1.0, abs=1e-5)
    assert t["trans_acc"] == pytest.approx(-0.7, abs=1e-5)
    assert t["rot_acc"] == pytest.approx(PI / 6 - 2.0, abs=1e-5)
    assert t["heading"] == 0.0 and t["episode_end"] == 0.0
    assert t["total"] == pytest.approx(1.0 - 0.7 + PI / 6 - 2.0, abs=1e-5)
    t = _terms("stand", robot_pose=jnp.array([0.0, 0.0, PI]), collided=jnp.array(True))
    assert t["heading"] == -1.0 and t["episode_end"] == -10.0
    # one penalty per event (the paper's Table III): a loss alone -10, a collision and a loss in one step -20
    assert _terms("walk", lost=jnp.array(True))["episode_end"] == -10.0
    both = _terms("walk", collided=jnp.array(True), lost=jnp.array(True))
    assert both["episode_end"] == -20.0 and both["total"] == pytest.approx(both["relative_position"] - 20.0 + both["trans_acc"] + both["rot_acc"] + both["heading"], abs=1e-5)


def test_reward_terms_sit_heading():
    # target straight to the left of the robot: bearing pi/2 -> heading term pi/4 - pi/2
    t = _terms("sit", target_pos=jnp.array([0.0, 1.3]), target_yaw=jnp.array(-PI / 2 - PI / 4))
    assert t["heading"] == pytest.approx(PI / 4 - PI / 2, abs=1e-5)
    # robot in target frame: target faces -3pi/4; robot offset (0, -1.3) rotated -> at angle -pi/2 + 3pi/4 = pi/4
    assert t["relative_position"] == pytest.approx(1.0, abs=1e-5)


def test_reward_terms_by_state_selects_and_jits():
    p = RewardParams.from_config(RewardConfig())
    f = jax.jit(lambda s: reward_terms_by_state(s, jnp.array([0.0, 0.0, 0.0]), jnp.zeros(2), jnp.zeros(2),
                                                jnp.array([1.0, 0.0]), jnp.array(PI), False, False, 0.1, p))
    for s, name in enumerate(["walk", "stand", "sit", "talk"]):
        want = _terms(name, target_pos=jnp.array([1.0, 0.0]), target_yaw=jnp.array(PI))
        got = {k: float(v) for k, v in f(s).items()}
        assert got == pytest.approx(want, abs=1e-6)
    batched = jax.vmap(f)(jnp.arange(4))
    assert batched["total"].shape == (4,)


def test_reward_params_are_traced_pytree():
    p = RewardParams.from_config(RewardConfig(d_sit=1.0))
    leaves = jax.tree_util.tree_leaves(p)
    assert all(isinstance(x, jax.Array) for x in leaves)
    assert float(position_sit(1.0 / math.sqrt(2), 1.0 / math.sqrt(2), p.d_sit)) == pytest.approx(1.0, abs=1e-6)
