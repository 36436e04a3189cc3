"""Where the time of one batched env step goes: each jitted sub-function of ``AttendEnv.step_batch`` timed
alone at batch B on the same (warmed-up) states, best of ``--repeats`` rounds, interleaved.

    nice -n 19 python experiments/speed/profile_step.py --b 4096 --edt auto

Prints one JSON object: ms per B-env call of each part (``parts_ms``) and the full step (``step_batch``).
The parts overlap (``core`` contains ``physics``, which contains ``people`` and ``sense``, ...); the tree is
in ``PARTS`` below.  Everything runs with params as traced arguments, as in the trainer.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="configs/walk.yaml")
    ap.add_argument("--b", type=int, default=4096)
    ap.add_argument("--edt", default="auto")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--warm-steps", type=int, default=20)
    ap.add_argument("--only", default="", help="comma list of parts to time (default all)")
    args = ap.parse_args()

    import jax
    import jax.numpy as jnp

    from attend_jax.config import load_config
    from attend_jax.env.env import make_env
    from attend_jax.obs import maps as maps_lib
    from attend_jax.sensing import lidar
    from attend_jax.sim import step as step_lib
    from attend_jax.sim.robot import action_to_command, limit_acceleration, rotate_to_body, to_body_frame

    env, params = make_env(load_config(args.config, ["obs.kind=ldm", "obs.resolution=50", f"obs.edt={args.edt}"]))
    s = env.static
    b = args.b
    keys = jax.random.split(jax.random.key(0), b)
    obs0, st = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)

    step_b = jax.jit(env.step_batch)

    def actions(k):
        return jax.random.uniform(k, (b, 2), minval=-1.0, maxval=1.0)

    k = jax.random.key(1)
    for _ in range(args.warm_steps):  # realistic states: some steps in
        k, ka, ks = jax.random.split(k, 3)
        obs0, st, *_ = step_b(jax.random.split(ks, b), st, actions(ka), params)
    jax.block_until_ready(st)
    k, ka, ks = jax.random.split(k, 3)
    acts = actions(ka)
    skeys = jax.random.split(ks, b)

    # intermediate inputs
    def cmd_of(state, action, p):
        rp, dt = p.physics.robot, p.physics.sim.dt
        return limit_acceleration(action_to_command(action, rp), state.robot.cmd, rp, dt)

    def phys(key, state, action, p):
        return step_lib.physics_step(jax.random.split(key)[0], state, cmd_of(state, action, p), p.physics, s)

    new, sensing, ev = jax.jit(jax.vmap(phys, in_axes=(0, 0, 0, None)))(skeys, st, acts, params)
    cmd = jax.vmap(cmd_of, in_axes=(0, 0, None))(st, acts, params)

    def people(state, c, p):
        pose = step_lib.unicycle_step(state.robot.pose, c, p.physics.sim.dt)
        return step_lib.people_step(state.people, state.target, state.discs, pose, c, p.physics, s)

    def sense(key, state, n, p):
        return step_lib.sense(key, n.robot.pose, n.people, state.discs, state.tracks, p.physics, s)

    def raycast(n, p):
        w, sp = p.physics.world, p.physics.sim
        pdiscs = jnp.concatenate([n.people.pos, jnp.full((s.max_people, 1), sp.person_radius)], axis=1)
        all_discs = jnp.concatenate([n.discs, pdiscs], axis=0)
        mask = jnp.concatenate([w.disc_mask, n.people.active])
        return lidar.raycast(n.robot.pose, w.walls, all_discs, s.n_beams, sp.lidar_max_range,
                             wall_mask=w.wall_mask, disc_mask=mask, min_range=sp.lidar_min_range)

    def observe(n, sen, p):
        return env.observe(n, sen, p)

    def maps_only(n, sen, p):
        sp = p.physics.sim
        det = sen.det
        pose = n.robot.pose
        rel = to_body_frame(det.pos, pose)
        relv = rotate_to_body(det.vel, pose[2])
        hit_xy, hit_valid = lidar.raycast_points(pose, sen.ranges, sen.hit, s.n_beams)
        return maps_lib.local_maps(hit_xy, hit_valid, rel[0], relv[0], det.valid[0], rel[1:], relv[1:],
                                   det.valid[1:], s.resolution, sp.window_m, sp.t_pred_s, sp.person_radius,
                                   impl=s.edt)

    lm = jax.jit(jax.vmap(maps_only, in_axes=(0, 0, None)))(new, sensing, params)

    def edt_only(m):
        return maps_lib.ldm(m, s.edt)

    def reward(n, e, p):
        return env.reward_terms(n, e.collision, e.lost, p)

    def collide(n, p):
        return step_lib.robot_collides(n.robot.pose, n.people, n.discs, p.physics)

    def reset_chunk(kk, p):
        return jax.vmap(env.reset, in_axes=(0, None))(kk, p)

    def reset_physics_chunk(kk, p):
        return jax.vmap(lambda k1, pp: step_lib.reset_physics(k1, pp.physics, s), in_axes=(0, None))(kk, p)

    def core(kk, state, a, p):
        return jax.vmap(env._step_core, in_axes=(0, 0, 0, None))(kk, state, a, p)

    def full_vmap_step(kk, state, a, p):
        return jax.vmap(env.step, in_axes=(0, 0, 0, None))(kk, state, a, p)

    ck = skeys[: max(1, b // 16)]
    parts = {
        "step_batch": (env.step_batch, (skeys, st, acts, params)),
        "step_batch reset_chunk=64": (lambda *x: env.step_batch(*x, reset_chunk=64), (skeys, st, acts, params)),
        "step_batch reset_chunk=128": (lambda *x: env.step_batch(*x, reset_chunk=128), (skeys, st, acts, params)),
        "core (no reset)": (core, (skeys, st, acts, params)),
        "physics_step": (jax.vmap(phys, in_axes=(0, 0, 0, None)), (skeys, st, acts, params)),
        "people_step": (jax.vmap(people, in_axes=(0, 0, None)), (st, cmd, params)),
        "sense (raycast+detect)": (jax.vmap(sense, in_axes=(0, 0, 0, None)), (skeys, st, new, params)),
        "raycast": (jax.vmap(raycast, in_axes=(0, None)), (new, params)),
        "collision": (jax.vmap(collide, in_axes=(0, None)), (new, params)),
        "observe (ldm)": (jax.vmap(observe, in_axes=(0, 0, None)), (new, sensing, params)),
        "local_maps (no EDT)": (jax.vmap(maps_only, in_axes=(0, 0, None)), (new, sensing, params)),
        "EDT (ldm of maps)": (jax.vmap(edt_only), (lm,)),
        "reward": (jax.vmap(reward, in_axes=(0, 0, None)), (new, ev, params)),
        f"reset x{ck.shape[0]} (one chunk, with obs)": (reset_chunk, (ck, params)),
        "reset x64 (with obs)": (reset_chunk, (skeys[:64], params)),
        f"reset_physics x{ck.shape[0]}": (reset_physics_chunk, (ck, params)),
        "vmap(step) (reset for all)": (full_vmap_step, (skeys, st, acts, params)),
    }
    only = [x for x in args.only.split(",") if x]
    if only:
        parts = {n: v for n, v in parts.items() if any(o in n for o in only)}
    compiled, compile_s = {}, {}
    for name, (fn, a) in parts.items():
        t0 = time.perf_counter()
        compiled[name] = jax.jit(fn).lower(*a).compile()
        compile_s[name] = round(time.perf_counter() - t0, 2)
        jax.block_until_ready(compiled[name](*a))
    best = dict.fromkeys(parts, float("inf"))
    for _ in range(args.repeats):
        for name, (_fn, a) in parts.items():
            t0 = time.perf_counter()
            jax.block_until_ready(compiled[name](*a))
            best[name] = min(best[name], time.perf_counter() - t0)
    out = {
        "b": b, "edt": args.edt,
        "parts_ms": {n: round(1e3 * t, 2) for n, t in best.items()},
        "compile_s": compile_s,
        "done_in_state": int(jnp.sum(ev.collision | ev.lost | new.target.goal | ev.time_limit)),
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
