"""``sim.backend = mjx`` through the normal env API (make_env, vmapped reset, ``step_batch``).

Fast (default run; nothing is compiled): the backend is built from the env's world with the env's padded
layout and person radius, ``EnvStatic`` stays hashable, a missing model is an error, and ``jax.eval_shape``
traces reset and step through the MJX path with the state structure the auto-reset needs.  Every test that
compiles the MJX env is ``slow``: the compile alone of one env program (MJX step + two ``mjx.ray`` scans +
observation) takes ~100 s on the 2 shared cores, even at 4 envs.

Slow: two compiled programs, each a vmapped reset plus a ``lax.scan`` of ``step_batch`` over 256 envs:

1. walk (``configs/walk.yaml`` + ``sim.backend=mjx``, exactly): no NaN anywhere; the state's robot pose is the
   MJX body's pose after every step and auto-reset; the first scan agrees with the float64 brute-force
   raycast of :mod:`reference` from the robot centre (the corner LRFs see the same surfaces except
   near occluders).
2. combined (``obs.kind=lid`` so the scan is readable in the observation), env 0 moved in front of a wall and
   driven straight at it: it stops with its 0.30 m chassis touching the wall (read from the LIDAR range in
   ``info["final_observation"]``) and ``info["collision"]`` is set on that step and not before.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from reference import raycast_np

from attend_jax.config import load_config
from attend_jax.env.env import AttendEnv, make_env
from attend_jax.sim import people as crowd
from attend_jax.sim.mjx import MJXBackend
from attend_jax.sim.step import reset_physics

N_ENVS = 256
WALL_START = (20.0, 0.62, -0.5 * math.pi)  # env1: 0.32 m of gap to the south wall y = 0, nothing else near
TARGET_AWAY = (22.0, 5.0)  # the target, in the same empty room, out of the robot's way
R_ROBOT = 0.30  # m, chassis radius (robot.radius)


@functools.cache
def _env(path: str, extra: tuple[str, ...] = ()):
    cfg = load_config(path, list(extra))
    return make_env(cfg) + (cfg,)


def _mjx_walk():
    return _env("configs/walk.yaml", ("sim.backend=mjx",))


# -- fast ---------------------------------------------------------------------------------------------------
def test_backend_built_from_the_env_world() -> None:
    env, params, cfg = _mjx_walk()
    kin, _, _ = _env("configs/walk.yaml")
    be = env.mjx_backend
    assert isinstance(be, MJXBackend) and kin.mjx_backend is None
    assert env.static.backend == "mjx" and kin.static.backend == "kinematic"
    # hashable (a jit static argument), and differs from the kinematic static only by the backend name
    assert isinstance(hash(env.static), int) and env.static != kin.static
    assert dataclasses.replace(kin.static, backend="mjx") == env.static
    w = env.world
    assert (be.n_walls, be.n_discs, be.max_people) == (len(w.walls), len(w.all_discs()), cfg.env.max_people)
    assert be.n_substeps * be.mj_model.opt.timestep == pytest.approx(cfg.env.dt)
    # raw hit indices in the padded layout of sim.sense: S + C + p for person p
    s_pad, c_pad = params.physics.world.walls.shape[0], params.physics.world.discs.shape[0]
    m = be.mj_model
    for p in (0, cfg.env.max_people - 1):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"person_{p}")
        assert be.geom_hit[g] == s_pad + c_pad + p
        assert m.geom_size[g][0] == pytest.approx(cfg.people.radius)
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "chassis")
    assert m.geom_size[g][0] == pytest.approx(cfg.robot.radius)


def test_person_radius_follows_the_config() -> None:
    env, _, _ = _env("configs/walk.yaml", ("sim.backend=mjx", "people.radius=0.3"))
    m = env.mjx_backend.mj_model
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "person_0")
    assert m.geom_size[g][0] == pytest.approx(0.3)


def test_mjx_without_a_model_is_an_error() -> None:
    env, params, _ = _mjx_walk()
    with pytest.raises(ValueError, match="mjx_backend"):
        AttendEnv(env.static, env.world)
    with pytest.raises(ValueError, match="mjx_backend"):
        reset_physics(jax.random.key(0), params.physics, env.static)
    with pytest.raises(ValueError, match="unknown"):
        reset_physics(jax.random.key(0), params.physics, dataclasses.replace(env.static, backend="bullet"))


def test_traced_shapes_match_the_kinematic_env() -> None:
    """reset/step trace through the MJX path (no compile): same obs and state shapes as the kinematic env
    except ``mjx_data``, and a step returns exactly the reset's state structure (the auto-reset selects
    between the two)."""
    env, params, _ = _mjx_walk()
    kin, kparams, _ = _env("configs/walk.yaml")
    key = jax.random.key(0)
    obs, st = jax.eval_shape(env.reset, key, params)
    kobs, kst = jax.eval_shape(kin.reset, key, kparams)
    assert kst.mjx_data is None
    assert obs.shape == kobs.shape == env.observation_shape
    strip = lambda s: jax.tree.map(lambda x: (x.shape, x.dtype), s.replace(mjx_data=None))  # noqa: E731
    assert strip(st) == strip(kst)
    nq = env.mjx_backend.mj_model.nq
    assert st.mjx_data.qpos.shape == (nq,)
    out = jax.eval_shape(env.step, key, st, jnp.zeros(2), params)
    assert out[0].shape == obs.shape
    assert jax.tree.structure(out[1]) == jax.tree.structure(st)
    assert jax.tree.map(lambda x: (x.shape, x.dtype), out[1]) == jax.tree.map(lambda x: (x.shape, x.dtype), st)
    assert out[5]["collision"].dtype == jnp.bool_


# -- slow: compiled batches -------------------------------------------------------------------------------
def _put_at_wall(env: AttendEnv, st):
    """Env 0 of the batch: robot at WALL_START at rest, target at TARGET_AWAY, everybody else inactive."""
    be = env.mjx_backend
    p = env.static.max_people
    slot = jnp.arange(p)
    pose = jnp.asarray(WALL_START, jnp.float32)
    active = slot == 0
    pos = jnp.where(active[:, None], jnp.asarray(TARGET_AWAY, jnp.float32),
                    crowd.PARK + 3.0 * slot[:, None].astype(jnp.float32))
    ppl = jax.tree.map(lambda x: x[0], st.people).replace(pos=pos, vel=jnp.zeros((p, 2)), active=active)
    d0 = be.reset(pose, pos, active, disc_xy=st.discs[0, :be.n_discs, :2])
    return st.replace(
        robot=st.robot.replace(pose=st.robot.pose.at[0].set(pose)),
        people=jax.tree.map(lambda a, b: a.at[0].set(b), st.people, ppl),
        mjx_data=jax.tree.map(lambda a, b: a.at[0].set(b), st.mjx_data, d0),
    )


@functools.cache
def _rollout(path: str, extra: tuple[str, ...], n_steps: int, wall: bool) -> dict:
    env, params, _ = _env(path, extra)
    if wall:  # never "lost" (the wall env's target is out of view); the time limit is far away
        sim = params.physics.sim.replace(lost_after_s=jnp.float32(1.0e6))
        params = params.replace(physics=params.physics.replace(sim=sim))
    be = env.mjx_backend
    b = N_ENVS

    def finite(tree) -> jax.Array:
        return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)
                                  if jnp.issubdtype(x.dtype, jnp.floating)]))

    @jax.jit
    def run(key):
        k0, k1 = jax.random.split(key)
        obs, st = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k0, b), params)
        if wall:
            st = _put_at_wall(env, st)
        first = dict(pose=st.robot.pose, pos=st.people.pos, active=st.people.active, discs=st.discs,
                     ranges=st.ranges, hit=st.hit, finite=finite((obs, st.mjx_data)))

        def body(st, k):
            ka, ks = jax.random.split(k)
            act = jax.random.uniform(ka, (b, 2), minval=-1.0, maxval=1.0)
            if wall:
                act = act.at[0].set(jnp.array([1.0, 0.0]))  # full speed ahead, no turn
            obs, st, r, term, trunc, info = env.step_batch(jax.random.split(ks, b), st, act, params)
            rec = dict(pose=st.robot.pose, collision=info["collision"], steps=st.steps,
                       pose_err=jnp.max(jnp.abs(jax.vmap(be.pose)(st.mjx_data) - st.robot.pose)),
                       front=info["final_observation"][:, 0] if env.obs_kind == "lid" else r,
                       ranges_ok=jnp.all((st.ranges >= params.physics.sim.lidar_min_range)
                                         & (st.ranges <= params.physics.sim.lidar_max_range)),
                       user=info["user_state"], done=term | trunc,
                       finite=finite((obs, r, info["final_observation"], st.robot, st.people, st.mjx_data)))
            return st, rec

        _, recs = jax.lax.scan(body, st, jax.random.split(k1, n_steps))
        return first, recs

    first, recs = jax.device_get(run(jax.random.key(7)))
    return {"first": first, **recs, "max_range": float(params.physics.sim.lidar_max_range)}


@pytest.mark.slow
def test_walk_batch_runs_without_nan() -> None:
    env, params, cfg = _mjx_walk()
    out = _rollout("configs/walk.yaml", ("sim.backend=mjx",), 3, False)
    assert out["first"]["finite"] and out["finite"].all() and out["ranges_ok"].all()
    assert np.isfinite(out["pose"]).all() and (np.abs(out["pose"][..., 2]) <= math.pi).all()
    # the state's pose is the MJX body's, after steps and after auto-resets alike
    assert out["pose_err"].max() < 1e-5
    # the robot moved (physics ran) but by at most what the 1.0 m/s^2 acceleration limit allows from rest
    moved = np.linalg.norm(out["pose"][-1, :, :2] - out["first"]["pose"][:, :2], axis=-1)
    live = ~out["done"].any(axis=0)
    assert (moved[live] > 0.0).mean() > 0.9
    assert moved[live].max() < 0.5 * 1.05 * (0.1 * 3) ** 2 + 1e-3

    # first scan vs the float64 brute force from the robot centre (real rows only)
    f = out["first"]
    w = env.world
    n_w, n_d = len(w.walls), len(w.all_discs())
    s_pad, c_pad = params.physics.world.walls.shape[0], params.physics.world.discs.shape[0]
    close, same = [], []
    for e in range(8):
        act = np.flatnonzero(f["active"][e])
        discs = np.concatenate([f["discs"][e, :n_d], np.c_[f["pos"][e, act], np.full(act.size, cfg.people.radius)]])
        ra, ha = raycast_np(f["pose"][e], w.walls, discs, cfg.lidar.n_beams, cfg.lidar.max_range,
                            cfg.lidar.min_range)
        # reference hit n_w + n_d + i is the i-th active person, i.e. slot act[i] (slot 0 = target)
        slot_ref = act[np.clip(ha - n_w - n_d, 0, act.size - 1)]
        kind_ref = np.where(ha < 0, 0, np.where(ha < n_w + n_d, 1, np.where(slot_ref == 0, 2, 3)))
        person = f["hit"][e] - (s_pad + c_pad)
        kind = np.where(f["hit"][e] < 0, 0, np.where(person < 0, 1, np.where(person == 0, 2, 3)))
        same.append(kind == kind_ref)
        close.append(np.abs(f["ranges"][e] - ra) < 0.05)  # noise std 0.01 m
    assert np.mean(same) > 0.9 and np.mean(close) > 0.85


@pytest.mark.slow
def test_combined_batch_and_wall_stop() -> None:
    out = _rollout("configs/combined.yaml", ("sim.backend=mjx", "obs.kind=lid"), 12, True)
    assert out["first"]["finite"] and out["finite"].all() and out["ranges_ok"].all()
    assert out["pose_err"].max() < 1e-5
    assert set(np.unique(out["user"])) <= {0, 1, 2, 3}

    col = out["collision"][:, 0]
    assert col.any(), "the robot driven at the wall never touched it"
    k = int(np.argmax(col))
    assert k >= 4  # 0.32 m from rest at <= 1.0 m/s^2 takes >= 0.8 s
    pose = out["pose"][:k, 0]  # before the contact (the contact step auto-resets env 0)
    assert np.all(np.diff(pose[:, 1]) < 0)  # it drove at the wall...
    assert np.all(pose[:, 1] > R_ROBOT - 0.01)  # ...never through it
    assert np.abs(pose[:, 0] - WALL_START[0]).max() < 0.02  # head-on: no sliding
    assert np.abs(pose[:, 2] - WALL_START[2]).max() < 0.02  # nor turning
    front = out["front"][:, 0] * out["max_range"]  # beam 0 (straight ahead) of the lid observation [m]
    np.testing.assert_allclose(front[:k], pose[:, 1], atol=0.04)  # the scan sees the wall where the pose is
    assert abs(front[k] - R_ROBOT) < 0.04  # stopped with the chassis touching the wall, not beyond it
    assert out["steps"][k, 0] == 0  # and the episode ended there (auto-reset)
