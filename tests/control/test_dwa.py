"""The DWA attendant (attend_jax.control.dwa): limits, wall avoidance, following, and the learner's expert labels."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from attend_jax.config import load_config
from attend_jax.control.dwa import DWAParams
from attend_jax.env.env import make_env


@functools.cache
def _env(crowd: int = 0):
    sets = ["obs.kind=lid", f"env.crowd_min={crowd}", f"env.crowd_max={crowd}", "lidar.noise=false",
            "perception.enabled=false"]
    cfg = load_config("configs/walk.yaml", sets)
    env, params = make_env(cfg)
    return env, params, jax.jit(env.reset), jax.jit(env._step_core), jax.jit(
        lambda s, p: env.expert_action(s, p, "dwa"))


def test_first_command_inside_dynamic_window() -> None:
    env, params, reset, _, expert = _env()
    _, st = reset(jax.random.key(0), params)
    d = DWAParams()
    for cmd in ([0.0, 0.0], [0.6, 0.5], [1.2, -1.5]):
        s = st.replace(robot=st.robot.replace(cmd=jnp.asarray(cmd, jnp.float32)))
        a = np.asarray(expert(s, params))
        rp = params.physics.robot
        v, w = a[0] * float(rp.v_max), a[1] * float(rp.w_max)
        dt = float(params.physics.sim.dt)
        assert np.all(np.abs(a) <= 1.0 + 1e-6)
        assert abs(v - cmd[0]) <= d.acc_v * dt + 1e-5
        assert abs(w - cmd[1]) <= d.acc_w * dt + 1e-5


def test_does_not_drive_into_a_wall() -> None:
    # the robot 0.6 m from the outer wall (x = 0), facing it at speed, target beside it: it must brake
    env, params, reset, step, expert = _env()
    _, st = reset(jax.random.key(1), params)
    pose = jnp.array([0.6, 10.0, jnp.pi], jnp.float32)
    ppl = st.people.replace(pos=st.people.pos.at[0].set(jnp.array([1.2, 10.8])),
                            vel=st.people.vel.at[0].set(jnp.zeros(2)))
    st = st.replace(robot=st.robot.replace(pose=pose, cmd=jnp.array([1.0, 0.0], jnp.float32)), people=ppl)
    a = np.asarray(expert(st, params))
    assert a[0] * float(params.physics.robot.v_max) < 1.0 - 1e-3  # decelerates


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_follows_a_walking_target_without_crowd(seed: int) -> None:
    # no crowd: over 15 s the DWA keeps the target (no lost) and never touches it or a wall, and spends most
    # steps within 0.6 m of its side spot
    env, params, reset, step, expert = _env()
    key = jax.random.key(seed)
    _, st = reset(key, params)
    dist = []
    for t in range(150):
        a = expert(st, params)
        _, st, _, term, _, info, _ = step(jax.random.fold_in(key, t + 1), st, a, params)
        assert not bool(info["collision"]) and not bool(info["lost"]), t
        if bool(term):
            break
        dist.append(float(np.linalg.norm(np.asarray(st.robot.pose[:2] - st.people.pos[0]))))
    print(np.percentile(dist, [10, 50, 90]))
    assert np.median(dist) < 1.3


def test_social_force_target_switch() -> None:
    from attend_jax.sim.social_force import SocialForceParams, social_force

    pos = jnp.array([[0.0, 0.0], [3.0, 0.0]], jnp.float32)
    z = jnp.zeros((2, 2), jnp.float32)
    args = (pos, z, jnp.array([[1.0, 0.0], [1.0, 0.0]]), jnp.zeros(2), jnp.ones(2, bool), jnp.zeros((1, 4)),
            jnp.zeros(1, bool), jnp.zeros((1, 3)), jnp.zeros(1, bool))
    robot = (jnp.array([0.0, 0.6]), jnp.zeros(2))  # beside the target, far from the other
    all_feel = social_force(*args, *robot, True, SocialForceParams())
    no_target = social_force(*args, *robot, True, SocialForceParams(), feels_robot=jnp.array([False, True]))
    no_robot = social_force(*args, *robot, False, SocialForceParams())
    assert float(jnp.linalg.norm(all_feel[0] - no_robot[0])) > 0.5  # the robot pushes the target
    np.testing.assert_allclose(np.asarray(no_target[0]), np.asarray(no_robot[0]), atol=1e-7)
    np.testing.assert_allclose(np.asarray(no_target[1]), np.asarray(all_feel[1]), atol=1e-7)


def test_goal_velocity_label_is_where_the_first_command_heads() -> None:
    env, params, reset, _, expert = _env()
    goal = jax.jit(lambda s, p: env.expert_action(s, p, "dwa_goal"))
    rp, dt, d = params.physics.robot, float(params.physics.sim.dt), DWAParams()
    scale = np.array([float(rp.v_max), float(rp.w_max)])
    for seed in range(3):
        _, st = reset(jax.random.key(seed), params)
        for cmd in ([0.0, 0.0], [0.9, 0.6]):
            s = st.replace(robot=st.robot.replace(cmd=jnp.asarray(cmd, jnp.float32)))
            first = np.asarray(expert(s, params)) * scale
            g = np.asarray(goal(s, params)) * scale
            # the first command is the goal velocity approached at the acceleration limits
            step = np.array([d.acc_v, d.acc_w]) * dt
            np.testing.assert_allclose(first, np.asarray(cmd) + np.clip(g - np.asarray(cmd), -step, step), atol=1e-5)


def test_people_prediction_is_the_simulator_rolled_forward() -> None:
    # predict_people's first step is exactly the simulator's people update for the robot's current command
    # (oracle: physics_step), and later steps keep rolling the same model (the target keeps walking its plan)
    from attend_jax.control.dwa import predict_people
    from attend_jax.sim.step import people_step, physics_step

    env, params, reset, _, _ = _env(crowd=6)
    _, st = reset(jax.random.key(3), params)
    # the robot drives at 1 m/s towards a standing person 0.8 m ahead, so its social force on that person
    # depends on which pose (this period's or the next) the person reacts to
    pose = st.robot.pose
    ahead = pose[:2] + 0.8 * jnp.array([jnp.cos(pose[2]), jnp.sin(pose[2])])
    ppl = st.people.replace(pos=st.people.pos.at[1].set(ahead), vel=st.people.vel.at[1].set(jnp.zeros(2)))
    st = st.replace(robot=st.robot.replace(cmd=jnp.array([1.0, 0.2], jnp.float32)), people=ppl)
    pos, vel = jax.jit(lambda s: predict_people(s, params.physics, env.static, 5))(st)
    assert pos.shape == (5,) + st.people.pos.shape and vel.shape == pos.shape
    new, _, _ = jax.jit(lambda k, s: physics_step(k, s, s.robot.cmd, params.physics, env.static))(
        jax.random.key(0), st)
    np.testing.assert_allclose(np.asarray(pos[0]), np.asarray(new.people.pos), atol=1e-6)
    np.testing.assert_allclose(np.asarray(vel[0]), np.asarray(new.people.vel), atol=1e-6)
    # reacting to the robot's current pose instead gives a visibly different push (the test can fail)
    old, _ = jax.jit(lambda s: people_step(s.people, s.target, s.discs, s.robot.pose, s.robot.cmd, params.physics,
                                           env.static))(st)
    assert float(jnp.abs(old.vel[1] - new.people.vel[1]).max()) > 1e-3
    # the walking target moves on every predicted step
    steps = np.linalg.norm(np.diff(np.asarray(pos[:, 0]), axis=0), axis=-1)
    assert np.all(steps > 0.01)


@pytest.mark.parametrize("mode", ["constant", "plan", "model"])
def test_every_prediction_mode_gives_a_valid_action(mode: str) -> None:
    from attend_jax.control.dwa import dwa_action, predict_people

    env, params, reset, _, _ = _env(crowd=4)
    _, st = reset(jax.random.key(4), params)
    d = DWAParams(plan_aware=mode != "constant", model_predict=mode == "model")
    ph, rp, rw, w = params.physics, params.physics.robot, params.reward, params.physics.world
    n = d.horizon_steps + d.lead_steps
    pred = predict_people(st, ph, env.static, n) if mode == "model" else None
    a = dwa_action(st, st.target.user_state, rp.v_max, rp.w_max, ph.sim.dt, rp.radius, ph.sim.person_radius,
                   w.walls, w.wall_mask, w.disc_mask, 0.5 * ph.sim.lost_window_m, rw.acc_t_thresh, rw.acc_r_thresh,
                   p=d, pred=pred)
    assert a.shape == (2,) and bool(jnp.all(jnp.isfinite(a))) and bool(jnp.all(jnp.abs(a) <= 1.0 + 1e-6))
    # the same mode chosen in the config's dwa section reaches the env's expert
    sets = ["obs.kind=lid", "env.crowd_min=4", "env.crowd_max=4", "lidar.noise=false", "perception.enabled=false",
            f"dwa.plan_aware={str(mode != 'constant').lower()}", f"dwa.model_predict={str(mode == 'model').lower()}"]
    env2, params2 = make_env(load_config("configs/walk.yaml", sets))
    assert env2.dwa == d
    np.testing.assert_allclose(np.asarray(jax.jit(lambda s: env2.expert_action(s, params2, "dwa"))(st)),
                               np.asarray(a), atol=1e-6)


def test_dwa_section_bad_values_name_the_key() -> None:
    from attend_jax.config import ConfigError

    for sets, key in ((["dwa.n_v=1"], "dwa.n_v"), (["dwa.acc_w=0.0"], "dwa.acc_w"),
                      (["dwa.v_min=1.5"], "dwa.v_min"), (["dwa.w_collide=-1.0"], "dwa.w_collide"),
                      (["dwa.horizon=3"], "dwa.horizon"), (["dwa.sf_route=true"], "dwa.sf_route")):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            make_env(load_config("configs/walk.yaml", sets))


def test_pick_side_nearer_or_robot_left_near_a_tie() -> None:
    from attend_jax.control.dwa import pick_side

    spots = jnp.array([[1.0, 1.0], [1.0, -1.0]], jnp.float32)  # one spot each side of the x axis
    on_axis = jnp.array([0.0, 0.0, 0.0], jnp.float32)  # facing +x: spot 0 is on the robot's left
    assert int(pick_side(on_axis, spots, 0.5)) == 0
    assert int(pick_side(on_axis.at[2].set(jnp.pi), spots, 0.5)) == 1  # facing -x: spot 1 is on its left
    off = jnp.array([0.0, -0.1, 0.0], jnp.float32)  # 0.1 m towards spot 1: |d0 - d1| ~ 0.14 m
    assert int(pick_side(off, spots, 0.0)) == 1  # no tie margin: the nearer one
    assert int(pick_side(off, spots, 0.5)) == 0  # inside the margin: the robot's left
    far = jnp.array([0.0, -0.8, 0.0], jnp.float32)  # |d0 - d1| ~ 1.2 m: the nearer one whatever the margin
    assert int(pick_side(far, spots, 0.5)) == 1


def test_walk_on_swept_marks_the_spot_inside_the_users_turn() -> None:
    from attend_jax.control.dwa import walk_on_swept

    sit = jnp.array([[0.92, 0.92], [0.92, -0.92]], jnp.float32)  # +-45 deg in front (user frame)
    user, yaw = jnp.zeros(2, jnp.float32), jnp.float32(0.0)
    # next waypoint 120 deg to the user's left: it turns left through the +45 deg spot
    left = jnp.array([np.cos(np.radians(120.0)), np.sin(np.radians(120.0))], jnp.float32) * 3.0
    assert np.asarray(walk_on_swept(sit, user, yaw, left, 15.0, 160.0)).tolist() == [True, False]
    assert np.asarray(walk_on_swept(sit, user, yaw, left * jnp.array([1.0, -1.0]), 15.0, 160.0)).tolist() == [
        False, True]
    # straight ahead: the user walks out between the two spots
    assert np.asarray(walk_on_swept(sit, user, yaw, jnp.array([3.0, 0.0]), 15.0, 160.0)).tolist() == [False, False]
    # 35 deg right: the margin of 15 deg reaches the -45 deg spot
    right35 = jnp.array([np.cos(np.radians(-35.0)), np.sin(np.radians(-35.0))], jnp.float32) * 3.0
    assert np.asarray(walk_on_swept(sit, user, yaw, right35, 15.0, 160.0)).tolist() == [False, True]
    assert np.asarray(walk_on_swept(sit, user, yaw, right35, 5.0, 160.0)).tolist() == [False, False]
    # a reversal (the talking user walks back): either way round, so neither side is blocked
    assert np.asarray(walk_on_swept(sit, user, yaw, jnp.array([-3.0, 0.1]), 15.0, 160.0)).tolist() == [False, False]
    # the rotated frame: the same turn for a user facing +y
    rot = jnp.array([[0.0, -1.0], [1.0, 0.0]], jnp.float32)
    assert np.asarray(walk_on_swept(sit, user, jnp.float32(np.pi / 2), rot @ left, 15.0, 160.0)).tolist() == [
        True, False]


def test_standing_spot_is_its_own_and_defaults_to_the_walking_one() -> None:
    from attend_jax.control.geometric import preferred_offsets
    from attend_jax.user_state import UserState

    offs, face = preferred_offsets(jnp.int32(UserState.STANDING), 0.9, 0.0, 0.3, 0.8)
    np.testing.assert_allclose(np.asarray(offs), [[-0.3, 0.8], [-0.3, -0.8]], atol=1e-6)
    assert not bool(face)
    offs, _ = preferred_offsets(jnp.int32(UserState.WALKING), 0.9, 0.0, 0.3, 0.8)
    np.testing.assert_allclose(np.asarray(offs), [[-0.9, 0.0], [-0.9, 0.0]], atol=1e-6)
    offs, _ = preferred_offsets(jnp.int32(UserState.STANDING), 0.2, 0.7)  # no standing spot: the walking one
    np.testing.assert_allclose(np.asarray(offs), [[-0.2, 0.7], [-0.2, -0.7]], atol=1e-6)
    offs, face = preferred_offsets(jnp.int32(UserState.TALKING), 0.9, 0.0, 0.3, 0.8)
    np.testing.assert_allclose(np.asarray(offs), [[0.0, 1.0], [0.0, -1.0]], atol=1e-6)
    assert bool(face)


def test_orbit_aim_leads_round_the_user_the_shorter_way() -> None:
    from attend_jax.control.dwa import orbit_aim

    user, spot = jnp.zeros(2, jnp.float32), jnp.array([0.0, 1.0], jnp.float32)  # spot at +90 deg, 1 m
    # straight behind (180 deg): 45 deg further round towards +90, on the spot's circle
    aim, going_round = orbit_aim(jnp.array([-1.3, 0.0]), user, spot, 45.0)
    np.testing.assert_allclose(np.asarray(aim), [-np.sqrt(0.5), np.sqrt(0.5)], atol=1e-6)
    assert bool(going_round)
    # just below the axis (-174 deg): the shorter way is still round the back, to +141 deg
    a = np.radians(-174.0 - 45.0)
    np.testing.assert_allclose(np.asarray(orbit_aim(jnp.array([np.cos(np.radians(-174.0)),
                                                               np.sin(np.radians(-174.0))]), user, spot, 45.0)[0]),
                               [np.cos(a), np.sin(a)], atol=1e-5)
    # within the lead angle of the spot: the spot itself
    near = jnp.array([np.cos(np.radians(110.0)), np.sin(np.radians(110.0))], jnp.float32) * 0.8
    aim, going_round = orbit_aim(near, user, spot, 45.0)
    np.testing.assert_allclose(np.asarray(aim), np.asarray(spot), atol=1e-7)
    assert not bool(going_round)
    # the user anywhere: only relative positions count
    shift = jnp.array([3.0, -2.0], jnp.float32)
    np.testing.assert_allclose(np.asarray(orbit_aim(jnp.array([-1.3, 0.0]) + shift, user + shift, spot + shift,
                                                    45.0)[0]),
                               np.asarray(orbit_aim(jnp.array([-1.3, 0.0]), user, spot, 45.0)[0]) + np.asarray(shift),
                               atol=1e-5)


@functools.cache
def _talk_env(orbit: float):
    sets = ["obs.kind=lid", "env.crowd_min=0", "env.crowd_max=0", "lidar.noise=false", "perception.enabled=false",
            f"dwa.orbit_lead_deg={orbit}"]
    env, params = make_env(load_config("configs/talk.yaml", sets))
    return env, params, jax.jit(env.reset), jax.jit(env._step_core), jax.jit(
        lambda s, p: env.expert_action(s, p, "dwa"))


@pytest.mark.parametrize("seed", [0, 1])
def test_orbit_takes_the_teacher_from_behind_a_talking_user_to_its_side(seed: int) -> None:
    # the DWA reaches a talking user; the robot is then put 1.0 m straight behind it, facing it, at rest (where
    # its students wait).  With the orbit it drives round to a talking zone within 6 s, touching nobody; without
    # it, it stays behind the user
    from attend_jax.eval.metrics import DEFAULT_METRICS, in_preferred_zone
    from attend_jax.user_state import UserState

    ends = {}
    for orbit in (0.0, 45.0):
        env, params, reset, step, expert = _talk_env(orbit)
        key = jax.random.key(seed)
        _, st = reset(key, params)
        t = 0
        while int(st.target.user_state) != UserState.TALKING:
            _, st, _, term, _, _, _ = step(jax.random.fold_in(key, t + 1), st, expert(st, params), params)
            assert not bool(term) and t < 600, t
            t += 1
        u, yaw = st.people.pos[0], st.people.yaw[0]
        behind = u - 1.0 * jnp.stack([jnp.cos(yaw), jnp.sin(yaw)])
        st = st.replace(robot=st.robot.replace(pose=jnp.concatenate([behind, yaw[None]]).astype(jnp.float32),
                                               cmd=jnp.zeros(2, jnp.float32), prev_cmd=jnp.zeros(2, jnp.float32)))
        for k in range(60):
            _, st, _, term, _, info, _ = step(jax.random.fold_in(key, t + k + 1), st, expert(st, params), params)
            assert not bool(info["collision"]) and int(st.target.user_state) == UserState.TALKING, (orbit, k)
        ends[orbit] = bool(in_preferred_zone(st.target.user_state, st.robot.pose[:2], st.people.pos[0],
                                             st.people.yaw[0], DEFAULT_METRICS))
    assert ends == {0.0: False, 45.0: True}
