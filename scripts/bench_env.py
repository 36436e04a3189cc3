"""Benchmark the full simulation step (people, robot, raycast, detector, events; 12 people, 720 beams, env1).

    python scripts/bench_env.py --json [--sizes 256,1024,4096,16384] [--steps 50] [--backend kinematic|mjx]

Prints one JSON object: env_steps_per_s per batch size (steady state, a jitted ``lax.fori_loop`` of
``--steps`` vmapped steps), compile_s (first call at the first size, including tracing), peak_rss_mb, the
numpy reference's steps/s for one env (raycast + social force + kinematics, reference) and the
speed-up at B = 4096.  Observation and reward are not included (scripts/bench_obs.py measures those).
``--backend mjx`` runs the same step with ``sim.backend=mjx`` (MuJoCo MJX robot physics and the ``mjx.ray``
corner-LRF scan, see attend_jax.sim.step); the JSON keys are the same plus ``backend``.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print only the JSON object")
    ap.add_argument("--config", default="configs/walk.yaml")
    ap.add_argument("--sizes", default="256,1024,4096,16384")
    ap.add_argument("--steps", type=int, default=50, help="steps per timed call")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--backend", default="kinematic", choices=["kinematic", "mjx"])
    args = ap.parse_args()

    import jax
    import jax.numpy as jnp
    import numpy as np

    # the tests' numpy oracles (tests/reference.py) are the benchmark's baseline, from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from reference import integrate_people_np, raycast_np, social_force_np, unicycle_np

    from attend_jax.config import load_config
    from attend_jax.env.env import make_env
    from attend_jax.sim.step import physics_step, reset_physics

    cfg = load_config(args.config, [f"sim.backend={args.backend}"])
    env, params = make_env(cfg)
    phys, static, mjx_backend = params.physics, env.static, env.mjx_backend  # mjx_backend None: kinematic

    def rollout(keys: jax.Array, states, n: int):
        def body(i, carry):
            st, k = carry
            k, ks = jax.random.split(k)
            sub = jax.random.split(ks, keys.shape[0])
            cmd = jnp.tile(jnp.array([0.5, 0.2]), (keys.shape[0], 1))
            st, _, _ = jax.vmap(physics_step, in_axes=(0, 0, 0, None, None, None))(sub, st, cmd, phys, static,
                                                                               mjx_backend)
            return st, k

        st, _ = jax.lax.fori_loop(0, n, body, (states, keys[0]))
        return st

    run = jax.jit(rollout, static_argnums=2, donate_argnums=1)
    reset = jax.jit(jax.vmap(lambda k: reset_physics(k, phys, static, mjx_backend)[0]))
    out = {"env_steps_per_s": {}, "config": args.config, "backend": args.backend, "steps_per_call": args.steps,
           "device": str(jax.devices()[0])}
    compile_s = None
    for b in [int(s) for s in args.sizes.split(",")]:
        keys = jax.random.split(jax.random.key(0), b)
        states = reset(keys)
        t0 = time.perf_counter()
        states = jax.block_until_ready(run(keys, states, args.steps))
        if compile_s is None:
            compile_s = time.perf_counter() - t0
        best = float("inf")
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            states = jax.block_until_ready(run(keys, states, args.steps))
            best = min(best, time.perf_counter() - t0)
        out["env_steps_per_s"][str(b)] = round(b * args.steps / best, 1)
        if not np.isfinite(np.asarray(states.people.pos)).all():
            raise SystemExit(f"bench_env: NaN/inf people positions at B={b}")
    out["compile_s"] = round(compile_s or 0.0, 2)

    # numpy reference: one env, the same primitives (real rows only), the same people
    w = env.world
    st0 = jax.device_get(reset(jax.random.split(jax.random.key(1), 1)))
    walls = w.walls
    discs = np.asarray(st0.discs[0])[np.asarray(phys.world.disc_mask)]
    act = np.asarray(st0.people.active[0])
    pos, vel = np.asarray(st0.people.pos[0], np.float64), np.zeros((act.size, 2))
    pose = np.asarray(st0.robot.pose[0], np.float64)
    sf = jax.device_get(phys.social)
    goal = np.tile([1.0, 0.0], (act.size, 1))
    speed = np.full(act.size, 1.2)
    n_ref = 20
    t0 = time.perf_counter()
    for _ in range(n_ref):
        pose = unicycle_np(pose, 0.5, 0.2, cfg.env.dt)
        acc = social_force_np(pos, vel, goal, speed, act, walls, np.ones(len(walls), bool), discs,
                              np.ones(len(discs), bool), pose[:2], np.zeros(2), True, sf)
        pos, vel = integrate_people_np(pos, vel, acc, 1.3 * speed, cfg.env.dt, ~act)
        pdiscs = np.concatenate([pos[act], np.full((act.sum(), 1), cfg.people.radius)], axis=1)
        raycast_np(pose, walls, np.concatenate([discs, pdiscs]), cfg.lidar.n_beams, cfg.lidar.max_range)
    ref = n_ref / (time.perf_counter() - t0)
    out["reference_steps_per_s"] = round(ref, 2)
    if "4096" in out["env_steps_per_s"]:
        out["speedup_vs_reference_at_4096"] = round(out["env_steps_per_s"]["4096"] / ref, 1)
    out["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)
    print(json.dumps(out) if args.json else json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
