"""Env API, events, auto-reset, scenario timelines and rollout invariants."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from attend_jax.config import ConfigError, load_config
from attend_jax.env.env import make_env
from attend_jax.sim.step import physics_step, reset_physics
from attend_jax.user_state import UserState


@functools.cache
def _env(scenario: str = "walk", kind: str = "lid", extra: tuple[str, ...] = ()):
    cfg = load_config("configs/base.yaml", [f"env.user_state={scenario}", f"obs.kind={kind}", *extra])
    return make_env(cfg) + (cfg,)


def _with_sim(params, **changes):
    """The same env with changed traced sim params (no recompilation: they are traced floats)."""
    sim = params.physics.sim.replace(**{k: jnp.asarray(v, getattr(params.physics.sim, k).dtype)
                                        for k, v in changes.items()})
    return params.replace(physics=params.physics.replace(sim=sim))


@functools.cache
def _jitted(scenario: str = "walk", kind: str = "lid"):
    env, _, _ = _env(scenario, kind)
    return jax.jit(env.reset), jax.jit(env.step)


@functools.cache
def _phys_rollout(scenario: str, n_envs: int, n_steps: int, seed: int = 0):
    """Physics-only rollout with the robot standing still; returns per-step (user_state, height, pos...)."""
    env, params, _ = _env(scenario)
    phys, static = params.physics, env.static

    @jax.jit
    def run(key):
        keys = jax.random.split(key, n_envs)
        st = jax.vmap(lambda k: reset_physics(k, phys, static)[0])(keys)

        def body(st, k):
            ks = jax.random.split(k, n_envs)
            cmd = jnp.zeros((n_envs, 2))
            st, _, ev = jax.vmap(physics_step, in_axes=(0, 0, 0, None, None))(ks, st, cmd, phys, static)
            rec = dict(user=st.target.user_state, height=st.people.height[:, 0], pos=st.people.pos,
                       vel=st.people.vel, active=st.people.active, goal=st.target.goal,
                       phase=st.target.phase, yaw=st.people.yaw)
            return st, rec

        return jax.lax.scan(body, st, jax.random.split(key, n_steps))

    return jax.device_get(run(jax.random.key(seed)))


def test_reset_step_shapes_and_jit() -> None:
    env, params, _ = _env("walk", "ldm")
    obs, st = jax.jit(env.reset)(jax.random.key(0), params)
    assert obs.shape == (3, 50, 50) and obs.dtype == jnp.float32
    obs2, st2, r, term, trunc, info = jax.jit(env.step)(jax.random.key(1), st, jnp.zeros(2), params)
    assert obs2.shape == obs.shape and r.shape == () and term.dtype == jnp.bool_ and trunc.dtype == jnp.bool_
    assert set(info["reward_terms"]) == {"relative_position", "trans_acc", "rot_acc", "heading", "episode_end"}
    assert info["final_observation"].shape == obs.shape
    assert np.isfinite(np.asarray(obs2)).all()


@pytest.mark.parametrize("kind,shape", [("lm", (3, 25, 25)), ("lid", (720 + 4 + 20,)), ("oi", (3, 32, 360))])
def test_observation_kinds(kind: str, shape: tuple) -> None:
    env, params, _ = _env("walk", kind, ("obs.resolution=25",))
    obs, _ = jax.jit(env.reset)(jax.random.key(0), params)  # params traced, as the trainer passes them
    assert obs.shape == shape == env.observation_shape


@functools.cache
def _reset_physics_batch(scenario: str = "walk"):
    """Jitted, vmapped ``reset_physics`` (keys (B,), physics params) -> (states, sensing): one compile per scenario
    for every test that draws many resets (jitted: 4x faster than the eager vmap)."""
    env, _, _ = _env(scenario)
    return jax.jit(jax.vmap(lambda k, phys: reset_physics(k, phys, env.static), in_axes=(0, None)))


def test_robot_starts_behind_visible_target() -> None:
    _, params, _ = _env("walk")
    keys = jax.random.split(jax.random.key(3), 64)
    st, sensing = _reset_physics_batch("walk")(keys, params.physics)
    d = np.linalg.norm(np.asarray(st.people.pos[:, 0] - st.robot.pose[:, :2]), axis=-1)
    assert (d > 0.55).all() and (d < 1.6).all()
    assert np.asarray(sensing.visible[:, 0]).mean() > 0.95


def test_target_speed_clip_is_config() -> None:
    # the default clip keeps every user within [0.5, 1.1] m/s, below the robot's 1.2 m/s; people.target_speed_max
    # (traced) moves the cap and leaves the draws below it unchanged; the stress list's uniform draw covers
    # [1.1, 1.5] m/s (oracle: the clip of the same normal draws, the bounds of the uniform one)
    _, params, _ = _env("walk")
    keys = jax.random.split(jax.random.key(5), 256)
    draw = _reset_physics_batch("walk")
    base = np.asarray(draw(keys, params.physics)[0].people.desired_speed[:, 0])
    assert base.max() <= 1.1 + 1e-6 and base.min() >= 0.5 - 1e-6 and (base == np.float32(1.1)).any()
    wide = np.asarray(draw(keys, _with_sim(params, target_speed_max=1.8).physics)[0].people.desired_speed[:, 0])
    assert wide.max() > 1.1
    np.testing.assert_array_equal(base, np.minimum(wide, np.float32(1.1)))
    fast = np.asarray(draw(keys, _with_sim(params, target_speed_min=1.1, target_speed_max=1.5,
                                           target_speed_uniform=jnp.bool_(True)).physics)[0].people.desired_speed[:, 0])
    assert fast.min() >= 1.1 - 1e-6 and fast.max() <= 1.5 + 1e-6 and fast.std() > 0.08  # uniform: std 0.115
    with pytest.raises(ConfigError, match="people.target_speed_min/target_speed_max"):
        make_env(load_config("configs/base.yaml", ["people.target_speed_max=0.2"]))


def test_time_limit_truncates_not_terminates() -> None:
    env, params, _ = _env("walk", "lid")
    params = _with_sim(params, time_limit_s=0.5, lost_after_s=5.0)
    reset, step = _jitted("walk", "lid")
    obs, st = reset(jax.random.key(0), params)
    for i in range(5):
        obs, st, r, term, trunc, info = step(jax.random.key(10 + i), st, jnp.zeros(2), params)
        if i < 4:
            assert not bool(trunc)
    assert bool(trunc) and not bool(term)
    assert int(st.steps) == 0, "auto-reset must start a fresh episode"


def test_collision_terminates_and_autoresets_fresh() -> None:
    env, params, _ = _env("walk", "lid")
    params = _with_sim(params, lost_after_s=100.0)
    reset, step = _jitted("walk", "lid")
    obs, st = reset(jax.random.key(0), params)
    # put a wall right in front of the robot: teleport the robot next to the outer wall, facing it
    st = st.replace(robot=st.robot.replace(pose=jnp.array([0.45, 10.0, jnp.pi], jnp.float32)))
    ended = False
    for i in range(20):
        obs, nxt, r, term, trunc, info = step(jax.random.key(i), st, jnp.array([1.0, 0.0]), params)
        if bool(term):
            ended = True
            assert bool(info["collision"]) and not bool(trunc)
            assert float(info["reward_terms"]["episode_end"]) == pytest.approx(-10.0)
            assert int(nxt.steps) == 0 and float(nxt.t) == 0.0
            assert not np.allclose(np.asarray(info["final_observation"]), np.asarray(obs))
            break
        st = nxt
    assert ended


def test_lost_after_one_second_when_target_leaves_view() -> None:
    env, params, _ = _env("walk", "lid")
    reset, step = _jitted("walk", "lid")
    obs, st = reset(jax.random.key(5), params)
    # move the robot far from the target (still inside the world): the target is out of the window
    st = st.replace(robot=st.robot.replace(pose=jnp.array([26.0, 18.0, 0.0], jnp.float32)))
    lost_at = None
    for i in range(20):
        obs, st, r, term, trunc, info = step(jax.random.key(i), st, jnp.zeros(2), params)
        if bool(term):
            lost_at = i + 1
            assert bool(info["lost"])
            break
    assert lost_at == 10  # 1.0 s at dt = 0.1 s


def test_lost_rule_window_is_env_lost_window_not_the_map_window() -> None:
    """The lost rule's window is env.lost_window_m; a wider map (obs.window_m) does not relax it."""
    reset, step = _jitted("walk", "lid")
    _, base, _ = _env("walk", "lid")
    assert float(base.physics.sim.lost_window_m) == 2.5
    _, wide_map, _ = _env("walk", "lid", ("obs.window_m=5.0",))
    _, wide_rule, _ = _env("walk", "lid", ("env.lost_window_m=6.0",))
    assert float(wide_map.physics.sim.lost_window_m) == 2.5 and float(wide_rule.physics.sim.lost_window_m) == 6.0

    def lost_within_1s(params) -> bool:
        obs, st = reset(jax.random.key(5), params)
        t, yaw = st.people.pos[0], st.people.yaw[0]
        u = jnp.array([jnp.cos(yaw), jnp.sin(yaw)])
        # 1.8 m behind the walking target, facing it: outside the 2.5 m window (|x| <= 1.5 m with the disc)
        st = st.replace(robot=st.robot.replace(pose=jnp.concatenate([t - 1.8 * u, yaw[None]]).astype(jnp.float32)))
        for i in range(10):
            obs, st, r, term, trunc, info = step(jax.random.key(i), st, jnp.zeros(2), params)
            if bool(term):
                return bool(info["lost"])
        return False

    assert lost_within_1s(base) and lost_within_1s(wide_map)
    assert not lost_within_1s(wide_rule)
    with pytest.raises(ConfigError, match="env.lost_window_m"):
        _env("walk", "lid", ("env.lost_window_m=0.0",))


def test_same_key_same_episode_and_fresh_keys_differ() -> None:
    env, params, _ = _env("walk")
    reset, _ = _jitted("walk", "lid")
    a = reset(jax.random.key(7), params)[1]
    b = reset(jax.random.key(7), params)[1]
    c = reset(jax.random.key(8), params)[1]
    assert np.array_equal(np.asarray(a.people.pos), np.asarray(b.people.pos))
    assert not np.array_equal(np.asarray(a.people.pos), np.asarray(c.people.pos))


def _runs(user: np.ndarray, value: int) -> list[int]:
    """Lengths of consecutive runs of ``value`` in a 1-D sequence."""
    out, n = [], 0
    for u in user:
        if u == value:
            n += 1
        elif n:
            out.append(n)
            n = 0
    if n:
        out.append(n)
    return out


def test_stand_scenario_timeline() -> None:
    rec = _phys_rollout("stand", 16, 450)[1]
    user = np.asarray(rec["user"])  # (T, B)
    for b in range(user.shape[1]):
        runs = _runs(user[:, b], UserState.STANDING)
        if not runs:
            continue
        # one stop of 5-20 s (the run may be cut by the 45 s horizon)
        assert len(runs) == 1 and 49 <= runs[0] <= 201
    assert (user == UserState.STANDING).any(axis=0).mean() > 0.7


def test_sit_scenario_height_drops_and_recovers() -> None:
    rec = _phys_rollout("sit", 16, 450)[1]
    user, h = np.asarray(rec["user"]), np.asarray(rec["height"])
    sat = (user == UserState.SITTING).any(axis=0)
    assert sat.mean() > 0.7
    for b in np.nonzero(sat)[0]:
        s = user[:, b] == UserState.SITTING
        assert h[s, b].min() < 0.55 * 1.71  # seated height below the classifier threshold
        assert h[0, b] > 1.4  # standing height at the start
        runs = _runs(user[:, b], UserState.SITTING)
        assert len(runs) == 1 and runs[0] >= 100  # 10-30 s dwell + stand-up


def test_talk_scenario_partner_faces_target() -> None:
    rec = _phys_rollout("talk", 16, 450)[1]
    user, pos, yaw = np.asarray(rec["user"]), np.asarray(rec["pos"]), np.asarray(rec["yaw"])
    talked = (user == UserState.TALKING).any(axis=0)
    assert talked.mean() > 0.7
    for b in np.nonzero(talked)[0]:
        t = np.nonzero(user[:, b] == UserState.TALKING)[0][5]
        d = pos[t, b, 1] - pos[t, b, 0]
        dist = np.linalg.norm(d)
        assert 0.5 < dist < 2.0
        # each faces the other within 30 deg
        to_partner = np.arctan2(d[1], d[0])
        err_t = np.angle(np.exp(1j * (yaw[t, b, 0] - to_partner)))
        err_p = np.angle(np.exp(1j * (yaw[t, b, 1] - to_partner - np.pi)))
        assert abs(err_t) < np.radians(30) and abs(err_p) < np.radians(30)


def test_combined_scenario_order() -> None:
    rec = _phys_rollout("combined", 8, 900)[1]
    user = np.asarray(rec["user"])
    order_ok = 0
    for b in range(user.shape[1]):
        seq = [int(u) for i, u in enumerate(user[:, b]) if i == 0 or u != user[i - 1, b]]
        compact = [s for s in seq if s != UserState.WALKING]
        # stand, (turn = standing), sit, talk in this order
        if compact[:4] == [UserState.STANDING, UserState.STANDING, UserState.SITTING, UserState.TALKING]:
            order_ok += 1
    assert order_ok >= 6


def test_rollout_invariants_60s() -> None:
    """60 s (600 steps) of 256 envs: no NaN, nobody inside a wall, speeds within limits."""
    _, rec = _phys_rollout("walk", 256, 600, seed=1)
    pos, vel, active = np.asarray(rec["pos"]), np.asarray(rec["vel"]), np.asarray(rec["active"])
    assert np.isfinite(pos).all() and np.isfinite(vel).all()
    speed = np.linalg.norm(vel, axis=-1)
    assert speed[active].max() <= 1.3 * 1.8 + 1e-4
    from attend_jax.sim.world import load_world

    w = load_world("configs/worlds/env1.yaml")
    p = pos[active]
    xmin, ymin, xmax, ymax = w.bounds
    assert (p[:, 0] > xmin).all() and (p[:, 0] < xmax).all() and (p[:, 1] > ymin).all() and (p[:, 1] < ymax).all()
    # distance of every active person to every wall segment stays positive (no one inside a wall)
    a, b = w.walls[:, :2], w.walls[:, 2:]
    ab = b - a
    sub = p[:: max(1, len(p) // 20000)]
    t = np.clip(np.einsum("nsk,sk->ns", sub[:, None] - a[None], ab) / np.sum(ab * ab, -1), 0, 1)
    d = np.linalg.norm(sub[:, None] - (a[None] + t[..., None] * ab[None]), axis=-1)
    assert d.min() > 0.05


def test_config_cross_checks() -> None:
    cfg = load_config("configs/base.yaml", ["env.crowd_max=20"])
    with pytest.raises(ConfigError, match="env.crowd_min/crowd_max"):
        make_env(cfg)


def test_step_batch_equals_vmapped_step() -> None:
    """The compacted auto-reset gives vmap(step)'s results (to float32 rounding: XLA fuses the chunked
    resets differently), with several envs ending at different steps."""
    env, params, _ = _env("walk", "lid")
    params = _with_sim(params, time_limit_s=0.3)
    b = 12
    keys = jax.random.split(jax.random.key(0), b)
    _, st = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)  # jitted: 3x faster than eager
    # stagger the episodes so that different envs end at different steps
    st = st.replace(t=jnp.linspace(0.0, 0.2, b).astype(jnp.float32))
    vstep = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    bstep = jax.jit(lambda k, s, a, p: env.step_batch(k, s, a, p, reset_chunk=2))  # noqa: E731
    sa, sb = st, st
    ended = 0
    for i in range(4):
        ks = jax.random.split(jax.random.key(100 + i), b)
        acts = jnp.tile(jnp.array([0.3, 0.1]), (b, 1))
        oa, sa, ra, ta, ua, _ = vstep(ks, sa, acts, params)
        ob, sb, rb, tb, ub, _ = bstep(ks, sb, acts, params)
        ended += int(jnp.sum(ta | ua))
        np.testing.assert_allclose(np.asarray(oa), np.asarray(ob), atol=1e-5)
        np.testing.assert_allclose(np.asarray(ra), np.asarray(rb), atol=1e-5)
        for x, y in zip(jax.tree.leaves(sa), jax.tree.leaves(sb), strict=True):
            if jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
                x, y = jax.random.key_data(x), jax.random.key_data(y)
            if jnp.issubdtype(x.dtype, jnp.floating):
                np.testing.assert_allclose(np.asarray(x), np.asarray(y), atol=1e-4)
            else:
                assert np.array_equal(np.asarray(x), np.asarray(y))
    assert ended >= 5


def test_acceleration_limit_of_the_robot_controller() -> None:
    # robot.acc_v_max / acc_w_max: the executed command moves towards the action by at most acc * dt per
    # step; the default 0 executes the action exactly (SPEC); a negative limit is a config error
    from attend_jax.sim.robot import RobotParams, limit_acceleration

    rp = RobotParams(radius=0.3, v_max=1.2, w_max=1.5, acc_v_max=1.5, acc_w_max=3.0)
    prev = jnp.array([0.2, -0.5])
    np.testing.assert_allclose(limit_acceleration(jnp.array([1.2, 1.5]), prev, rp, 0.1), [0.35, -0.2], atol=1e-6)
    np.testing.assert_allclose(limit_acceleration(jnp.array([0.25, -0.6]), prev, rp, 0.1), [0.25, -0.6], atol=1e-6)
    free = rp.replace(acc_v_max=0.0, acc_w_max=0.0)
    cmd = jnp.array([1.2, 1.5], jnp.float32)
    np.testing.assert_array_equal(limit_acceleration(cmd, prev, free, 0.1), cmd)

    env, params, _ = _env("walk", "lid", ("robot.acc_v_max=1.5", "robot.acc_w_max=3.0"))
    _, st = jax.jit(env.reset)(jax.random.key(0), params)
    step = jax.jit(env.step)
    cmds = [np.asarray(st.robot.cmd)]
    for k, a in enumerate([[1.0, 1.0], [1.0, 1.0], [-1.0, -1.0], [0.1, 0.0]]):
        _, st, *_ = step(jax.random.key(k), st, jnp.asarray(a, jnp.float32), params)
        cmds.append(np.asarray(st.robot.cmd))
    d = np.abs(np.diff(np.stack(cmds), axis=0))
    assert np.all(d[:, 0] <= 0.15 + 1e-6) and np.all(d[:, 1] <= 0.3 + 1e-6)
    np.testing.assert_allclose(cmds[2], [0.3, 0.6], atol=1e-6)  # two periods from rest at the limits
    with pytest.raises(ConfigError, match="robot.acc_v_max"):
        make_env(load_config("configs/base.yaml", ["robot.acc_v_max=-1.0"]))


def test_reward_by_true_state_switch() -> None:
    # reward.by_true_state: a sit-scenario step is scored with the walking set while the user walks to the
    # chair and with the sitting set once it sits; the default scores every step with the sitting set
    from attend_jax.reward import rewards

    cfgs = {b: load_config("configs/sit.yaml", [f"reward.by_true_state={str(b).lower()}", "obs.kind=lid"])
            for b in (False, True)}
    env_f, params = make_env(cfgs[False])
    env_t, _ = make_env(cfgs[True])
    _, st = jax.jit(env_f.reset)(jax.random.key(3), params)
    # the robot on the walking prior's left lobe, (-0.2, +0.7) m in the target's frame, facing its way
    ty, tp = st.people.yaw[0], st.people.pos[0]
    lobe = tp + jnp.array([-0.2 * jnp.cos(ty) - 0.7 * jnp.sin(ty), -0.2 * jnp.sin(ty) + 0.7 * jnp.cos(ty)])
    st = st.replace(robot=st.robot.replace(cmd=jnp.array([0.4, 0.1], jnp.float32),
                                           pose=jnp.array([lobe[0], lobe[1], ty], jnp.float32)))
    assert int(st.target.user_state) == UserState.WALKING
    args = lambda s: (s.robot.pose, s.robot.prev_cmd, s.robot.cmd, s.people.pos[0], s.people.yaw[0],  # noqa: E731
                      jnp.asarray(False), jnp.asarray(False), params.physics.sim.dt, params.reward)
    sitting = st.replace(target=st.target.replace(user_state=jnp.asarray(UserState.SITTING, st.target.user_state.dtype)))
    for s, by_state in ((st, "walk"), (sitting, "sit")):
        got_t = env_t.reward_terms(s, jnp.asarray(False), jnp.asarray(False), params)
        got_f = env_f.reward_terms(s, jnp.asarray(False), jnp.asarray(False), params)
        want_t, want_f = rewards.reward_terms(by_state, *args(s)), rewards.reward_terms("sit", *args(s))
        for k in ("relative_position", "heading", "total"):
            assert float(got_t[k]) == pytest.approx(float(want_t[k]), abs=1e-6), (by_state, k)
            assert float(got_f[k]) == pytest.approx(float(want_f[k]), abs=1e-6), k
    # the walking and sitting sets differ at this pose (the lobe's peak against far off the sitting spot)
    assert float(rewards.reward_terms("walk", *args(st))["relative_position"]) > 0.9
    assert float(rewards.reward_terms("sit", *args(st))["relative_position"]) < 0.5


def test_backward_limit_removes_only_the_excess_backward_speed() -> None:
    """people.backward_max_mps: a walking target set moving backwards keeps its velocity's sideways part and
    its backward part is cut to the cap (oracle: the uncapped step with that component raised by hand); a
    cap above the backward speed leaves the step as it was."""
    from attend_jax.sim.scenarios import target_intent
    from attend_jax.sim.step import people_step

    crowd = ("env.crowd_min=0", "env.crowd_max=0")
    env, params, _ = _env("walk", "lid", crowd)
    _, st = jax.jit(env.reset)(jax.random.key(2), params)
    gdir, walks = target_intent(st.target, st.people.pos[0], params.physics.sim)
    assert bool(walks)
    side = jnp.array([-gdir[1], gdir[0]])
    ppl = st.people.replace(vel=st.people.vel.at[0].set(-1.0 * gdir + 0.3 * side))  # backwards and aside
    st = st.replace(people=ppl)
    far = st.robot.pose.at[:2].add(50.0)  # the robot far away: no force from it

    def step(*sets):
        e, p, _ = _env("walk", "lid", crowd + sets)
        new, _ = jax.jit(lambda s: people_step(s.people, s.target, s.discs, far, jnp.zeros(2), p.physics,
                                               e.static))(st)
        return np.asarray(new.pos[0]), np.asarray(new.vel[0])

    free = "people.target_backward_max_mps=null"  # the default caps the target at 0 m/s: switch it off
    pos0, vel0 = step(free)  # no cap
    along0 = float(vel0 @ np.asarray(gdir))
    assert along0 < -0.4  # the driving term alone does not stop a 1 m/s backward motion in one period
    dt = float(params.physics.sim.dt)
    for limit in (0.0, 0.3):
        want = vel0 + (-limit - along0) * np.asarray(gdir)
        for key in ("backward_max_mps", "target_backward_max_mps"):  # the target-only cap: the same here
            pos, vel = step(free, f"people.{key}={limit}")
            np.testing.assert_allclose(vel, want, atol=1e-6)
            np.testing.assert_allclose(pos, np.asarray(st.people.pos[0]) + want * dt, atol=1e-6)
    pos_big, vel_big = step(free, "people.backward_max_mps=5.0")
    np.testing.assert_allclose(vel_big, vel0, atol=1e-7)
    np.testing.assert_allclose(pos_big, pos0, atol=1e-7)
    for key in ("backward_max_mps", "target_backward_max_mps"):
        with pytest.raises(ConfigError, match=f"people.{key}"):
            _env("walk", "lid", (f"people.{key}=-0.1",))


def test_target_backward_cap_leaves_the_crowd_alone() -> None:
    """people.target_backward_max_mps caps the target only; people.backward_max_mps caps walkers too."""
    from attend_jax.sim.people import MODE_WALK, walker_intent
    from attend_jax.sim.step import people_step

    crowd = ("env.crowd_min=8", "env.crowd_max=8", "people.frac_standing=0.0", "people.frac_talking=0.0")
    env, params, _ = _env("walk", "lid", crowd)
    _, st = jax.jit(env.reset)(jax.random.key(4), params)
    walkers = np.flatnonzero(np.asarray(st.people.active & (st.people.mode == MODE_WALK)))
    assert walkers.size > 0
    j = int(walkers[0])
    _, gdir = walker_intent(st.people, params.physics.world, params.physics.sim)
    st = st.replace(people=st.people.replace(vel=st.people.vel.at[j].set(-1.0 * gdir[j])))
    far = st.robot.pose.at[:2].add(50.0)

    def walker_vel(*sets):
        e, p, _ = _env("walk", "lid", crowd + sets)
        new, _ = jax.jit(lambda s: people_step(s.people, s.target, s.discs, far, jnp.zeros(2), p.physics,
                                               e.static))(st)
        return np.asarray(new.vel[j])

    v0 = walker_vel()
    assert float(v0 @ np.asarray(gdir[j])) < -0.4
    np.testing.assert_allclose(walker_vel("people.target_backward_max_mps=null"), v0, atol=1e-7)  # default: 0.0
    assert float(walker_vel("people.backward_max_mps=0.0") @ np.asarray(gdir[j])) > -1e-6


def test_observe_batch_equals_vmapped_observe(monkeypatch: pytest.MonkeyPatch) -> None:
    """step_batch's observation with OTHERS_SLOTS capsule slots is vmap(observe)'s bit for bit, on both sides
    of the batch's check (here forced: one env gets 5 detected others inside its window)."""
    from attend_jax.env import env as env_mod
    from attend_jax.env.env import OTHERS_SLOTS
    from attend_jax.sim.step import sense

    monkeypatch.setattr(env_mod, "OTHERS_SLOTS_MIN_BATCH", 0)  # the two-branch program at this small batch

    env, params, _ = _env("walk", "ldm")
    b = 16
    _, st = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(jax.random.split(jax.random.key(3), b), params)
    sn = jax.vmap(lambda s: sense(jax.random.key(0), s.robot.pose, s.people, s.discs, s.tracks, params.physics,
                                  env.static)[0])(st)
    full = jax.jit(jax.vmap(env.observe, in_axes=(0, 0, None)))
    batch = jax.jit(env._observe_batch)
    near = jax.jit(jax.vmap(env.others_near_window, in_axes=(0, 0, None)))
    assert int(jnp.max(near(st, sn, params))) <= OTHERS_SLOTS
    np.testing.assert_array_equal(np.asarray(batch(st, sn, params)), np.asarray(full(st, sn, params)))
    # env 0: five others detected around the robot, in the world frame
    pose = st.robot.pose[0]
    ring = pose[:2] + 0.6 * jnp.stack([jnp.cos(jnp.arange(5.0)), jnp.sin(jnp.arange(5.0))], -1)
    det = sn.det
    det = det.replace(pos=det.pos.at[0, 1:6].set(ring), vel=det.vel.at[0, 1:6].set(0.1),
                      valid=det.valid.at[0, 1:6].set(True))
    sn = sn.replace(det=det)
    assert int(jnp.max(near(st, sn, params))) > OTHERS_SLOTS
    got = np.asarray(batch(st, sn, params))
    np.testing.assert_array_equal(got, np.asarray(full(st, sn, params)))
    assert float(got[0, 2].min()) == 0.0  # the others' channel of env 0 is marked
