"""Social force: hand-computed cases from the Helbing-Molnar formulas, and JAX vs the finite-difference oracle."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference import integrate_people_np, social_force_np

from attend_jax.config import PeopleConfig
from attend_jax.sim.social_force import SocialForceParams, integrate_people, social_force, speed_limit

PRM = SocialForceParams()
_sf = jax.jit(social_force)
NO_WALL = (np.zeros((1, 4)), np.zeros(1, bool))
NO_DISC = (np.zeros((1, 3)), np.zeros(1, bool))
FAR = np.array([100.0, 100.0])
FAR_ROBOT = (FAR, np.zeros(2))  # robot far away, at rest


def _acc(pos, vel, goal, speed, active=None, walls=NO_WALL, discs=NO_DISC, robot=FAR_ROBOT,
         repels=False, params=PRM):
    pos = np.asarray(pos, float)
    active = np.ones(len(pos), bool) if active is None else np.asarray(active)
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return np.asarray(_sf(f32(pos), f32(vel), f32(goal), f32(speed), jnp.asarray(active),
                          f32(walls[0]), jnp.asarray(walls[1]), f32(discs[0]), jnp.asarray(discs[1]),
                          f32(robot[0]), f32(robot[1]), jnp.asarray(repels), params))


def test_two_at_rest_facing_each_other():
    # a at 0, b at (1, 0), both at rest, desired speed 0: b = |r_ab| = 1 m (no step), so the force on a is
    # V0/sigma * exp(-1/sigma) = 2.1/0.3 * exp(-1/0.3) = 7 * 0.0356740 = 0.249718 m/s^2 along -x.
    acc = _acc([[0, 0], [1, 0]], np.zeros((2, 2)), [[1, 0], [-1, 0]], [0.0, 0.0])
    np.testing.assert_allclose(acc, [[-0.249718, 0], [0.249718, 0]], atol=2e-6)


def test_moving_source_ellipse():
    # b at (1, 0) walks toward a at 0.25 m/s: s = 0.25 * 2 s = 0.5 m.  r_ab = (-1, 0), |r_ab - s e_b| = 0.5,
    # 2b = sqrt(1.5^2 - 0.5^2) = sqrt(2).  db/dr = (n1 + n2)(u1 + u2) / (2 * 2b) = 1.5 * (-2, 0) / (2 sqrt 2),
    # force = V0/sigma * exp(-b/sigma) * db/dr = 7 * exp(-0.707107/0.3) * (-1.06066, 0) = (-0.703125, 0).
    acc = _acc([[0, 0], [1, 0]], [[0, 0], [-0.25, 0]], [[1, 0], [-1, 0]], [0.0, 0.25])
    expected = 7.0 * math.exp(-math.sqrt(2) / 2 / 0.3) * 1.5 * 2 / (2 * math.sqrt(2))
    assert abs(expected - 0.703125) < 1e-6
    np.testing.assert_allclose(acc[0], [-expected, 0.0], atol=2e-6)


def test_three_bodies_and_field_of_view():
    # a at 0 facing +x; b ahead at (1, 0), c behind at (-1.5, 0); all at rest.
    # from b: 7 exp(-1/0.3) = 0.249718 along -x, in view (weight 1);
    # from c: 7 exp(-1.5/0.3) = 0.0471650 along +x, outside the 200 deg view: weight 0.5 -> 0.0235825.
    acc = _acc([[0, 0], [1, 0], [-1.5, 0]], np.zeros((3, 2)), [[1, 0], [1, 0], [1, 0]], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(acc[0], [-0.249718 + 0.0235825, 0.0], atol=2e-6)
    # turning a around swaps the weights
    acc = _acc([[0, 0], [1, 0], [-1.5, 0]], np.zeros((3, 2)), [[-1, 0], [1, 0], [1, 0]], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(acc[0], [-0.5 * 0.249718 + 0.0471650, 0.0], atol=2e-6)


def test_wall_disc_and_driving_term():
    # wall y = 0, person at (0, 0.5): U0/R exp(-0.5/0.2) = 50 * 0.0820850 = 4.104250 along +y.
    # driving: desired 1.2 m/s along +y, velocity (0.2, 0): ((0, 1.2) - (0.2, 0)) / 0.5 = (-0.4, 2.4).
    walls = (np.array([[-5.0, 0.0, 5.0, 0.0]]), np.ones(1, bool))
    acc = _acc([[0, 0.5]], [[0.2, 0.0]], [[0, 1]], [1.2], walls=walls)
    np.testing.assert_allclose(acc[0], [-0.4, 2.4 + 4.104250], atol=5e-6)
    # static disc centre (1, 0), r = 0.3: surface 0.7 m away -> 50 exp(-3.5) = 1.509869 along -x
    discs = (np.array([[1.0, 0.0, 0.3]]), np.ones(1, bool))
    acc = _acc([[0, 0]], [[0, 0]], [[0, 1]], [0.0], discs=discs)
    np.testing.assert_allclose(acc[0], [-1.509869, 0.0], atol=5e-6)


def test_robot_switch_inactive_and_padding():
    pos, goal = [[0, 0], [1, 0]], [[1, 0], [-1, 0]]
    # robot 1 m ahead of a lone person, at rest: like a person (0.249718 along -x), only when switched on
    on = _acc([[0, 0]], [[0, 0]], [[1, 0]], [0.0], robot=(np.array([1.0, 0.0]), np.zeros(2)), repels=True)
    off = _acc([[0, 0]], [[0, 0]], [[1, 0]], [0.0], robot=(np.array([1.0, 0.0]), np.zeros(2)), repels=False)
    np.testing.assert_allclose(on[0], [-0.249718, 0.0], atol=2e-6)
    np.testing.assert_allclose(off[0], [0.0, 0.0], atol=1e-7)
    acc = _acc(pos, np.zeros((2, 2)), goal, [0.0, 0.0], active=[True, False])
    np.testing.assert_allclose(acc, 0.0, atol=1e-7)  # b inactive: exerts nothing, feels nothing


def test_no_nan_in_degenerate_configs():
    walls = (np.array([[-1.0, 0.0, 1.0, 0.0]]), np.ones(1, bool))
    discs = (np.array([[3.0, 3.0, 0.3]]), np.ones(1, bool))
    # coincident people, one exactly on the wall, one at a disc centre, zero velocities, a step that puts
    # b exactly where a stands (r_ab = s e_b)
    pos = [[0.0, 0.0], [0.0, 0.0], [0.5, 0.0], [3.0, 3.0], [2.0, -2.0], [3.0, -2.0]]
    vel = [[0, 0], [0, 0], [0, 0], [0, 0], [0, 0], [-0.5, 0]]
    goal = [[1, 0], [1, 0], [0, 1], [0, 1], [1, 0], [-1, 0]]
    acc = _acc(pos, vel, goal, [0.0, 1.0, 0.0, 0.0, 0.0, 0.5], walls=walls, discs=discs,
               robot=(np.array([0.0, 0.0]), np.zeros(2)), repels=True)
    assert np.all(np.isfinite(acc))


def _random_config(rng, p=8, s=10, c=6):
    pos = rng.uniform(0, 6, (p, 2))
    vel = rng.normal(0, 0.8, (p, 2))
    goal = rng.normal(size=(p, 2))
    goal /= np.linalg.norm(goal, axis=1, keepdims=True)
    speed = rng.uniform(0, 1.5, p) * (rng.random(p) < 0.8)
    active = rng.random(p) < 0.85
    a = rng.uniform(-1, 7, (s, 2))
    walls = np.concatenate([a, a + rng.uniform(-2, 2, (s, 2))], 1)
    discs = np.concatenate([rng.uniform(-1, 7, (c, 2)), rng.uniform(0.1, 0.4, (c, 1))], 1)
    c32 = lambda x: np.asarray(x, np.float32).astype(np.float64)  # noqa: E731 - the oracle sees JAX's inputs
    return dict(pos=c32(pos), vel=c32(vel), goal=c32(goal), speed=c32(speed), active=active,
                walls=(c32(walls), rng.random(s) < 0.8), discs=(c32(discs), rng.random(c) < 0.8),
                robot=(c32(rng.uniform(0, 6, 2)), c32(rng.normal(0, 0.5, 2))), repels=bool(rng.random() < 0.7))


@pytest.mark.parametrize("seed", range(6))
def test_matches_finite_difference_oracle(seed):
    rng = np.random.default_rng(seed)
    cfg = _random_config(rng)
    acc = _acc(cfg["pos"], cfg["vel"], cfg["goal"], cfg["speed"], cfg["active"], cfg["walls"], cfg["discs"],
               cfg["robot"], cfg["repels"])
    ref = social_force_np(cfg["pos"], cfg["vel"], cfg["goal"], cfg["speed"], cfg["active"], *cfg["walls"],
                          *cfg["discs"], *cfg["robot"], cfg["repels"], PRM)
    # float32 sums of forces up to ~200 m/s^2 (overlapping obstacles) that partly cancel: scale the tolerance
    scale = 1.0 + np.abs(ref).max()
    np.testing.assert_allclose(acc, ref, rtol=1e-4, atol=1e-5 * scale)


def test_params_from_config_and_traced():
    p = SocialForceParams.from_config(PeopleConfig(tau=0.7, v0=3.0))
    assert (p.tau, p.v0, p.sigma, p.ellipse_dt) == (0.7, 3.0, 0.3, 2.0)
    # params are a pytree of traced floats: vmap over two relaxation times
    taus = SocialForceParams(tau=jnp.array([0.5, 1.0]))
    out = jax.vmap(lambda prm: social_force(
        jnp.zeros((1, 2)), jnp.zeros((1, 2)), jnp.array([[1.0, 0.0]]), jnp.array([1.0]), jnp.ones(1, bool),
        jnp.zeros((1, 4)), jnp.zeros(1, bool), jnp.zeros((1, 3)), jnp.zeros(1, bool), jnp.array([9.0, 9.0]),
        jnp.zeros(2), False, prm), in_axes=(SocialForceParams(tau=0, v0=None, sigma=None, u0=None, r_obs=None,
                                                              fov_deg=None, fov_weight=None, ellipse_dt=None),)
    )(taus)
    np.testing.assert_allclose(out[:, 0, 0], [2.0, 1.0], atol=1e-6)


def test_integrate_people():
    rng = np.random.default_rng(3)
    pos, vel, acc = rng.normal(size=(6, 2)), rng.normal(size=(6, 2)), 5 * rng.normal(size=(6, 2))
    speed = np.array([1.0, 0.0, 1.3, 0.8, 0.0, 1.5])
    vmax = np.asarray(speed_limit(jnp.asarray(speed)))
    np.testing.assert_allclose(vmax, [1.3, 0.5, 1.69, 1.04, 0.5, 1.95], atol=1e-6)
    frozen = np.array([False, False, True, False, False, False])
    p, v = integrate_people(*(jnp.asarray(x, jnp.float32) for x in (pos, vel, acc, vmax)), 0.1, jnp.asarray(frozen))
    p_ref, v_ref = integrate_people_np(pos, vel, acc, vmax, 0.1, frozen)
    np.testing.assert_allclose(p, p_ref, atol=1e-5)
    np.testing.assert_allclose(v, v_ref, atol=1e-5)
    assert np.all(np.linalg.norm(np.asarray(v), axis=1)[~frozen] <= vmax[~frozen] + 1e-5)
    np.testing.assert_array_equal(np.asarray(p)[2], pos[2].astype(np.float32))


@pytest.mark.parametrize("seed", range(6))
def test_closed_form_equals_autodiff(seed):
    """social_force (closed-form gradients) against social_force_autodiff (jax.grad of the potentials)."""
    from attend_jax.sim.social_force import social_force_autodiff

    cfg = _random_config(np.random.default_rng(100 + seed), p=12, s=16, c=12)
    args = (cfg["pos"], cfg["vel"], cfg["goal"], cfg["speed"], cfg["active"], cfg["walls"], cfg["discs"],
            cfg["robot"], cfg["repels"])
    global _sf
    acc = _acc(*args)
    saved, _sf = _sf, jax.jit(social_force_autodiff)
    try:
        ref = _acc(*args)
    finally:
        _sf = saved
    scale = 1.0 + np.abs(ref).max()
    np.testing.assert_allclose(acc, ref, rtol=1e-4, atol=1e-5 * scale)


def test_people_social_force_picks_the_form_the_step_runs() -> None:
    # people.social_force (static): the env's people step calls the closed form or the autodiff form; the two
    # steps agree to float32 rounding and the config default is the autodiff form of the published numbers
    import jax

    from attend_jax.config import load_config
    from attend_jax.env.env import make_env

    sets = ["obs.kind=lid", "lidar.noise=false", "perception.enabled=false"]
    out = {}
    for form in ("autodiff", "closed_form"):
        env, params = make_env(load_config("configs/walk.yaml", sets + [f"people.social_force={form}"]))
        assert env.static.social_force == form
        _, st = jax.jit(env.reset)(jax.random.key(3), params)
        step = jax.jit(env._step_core)
        for t in range(5):
            _, st, *_ = step(jax.random.fold_in(jax.random.key(3), t + 1), st, jnp.array([0.3, 0.1]), params)
        out[form] = np.asarray(st.people.pos)
    assert load_config("configs/walk.yaml").people.social_force == "autodiff"
    np.testing.assert_allclose(out["closed_form"], out["autodiff"], atol=1e-4)
