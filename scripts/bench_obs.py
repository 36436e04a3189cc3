"""Benchmark the full env step (simulation + observation + reward, auto-reset) per state representation.

    python scripts/bench_obs.py --json [--kinds ldm,lm,lid,oi] [--sizes 1024,4096] [--steps 10] [--repeats 2]

For every ``--kinds`` x ``--sizes`` pair: a jitted ``lax.fori_loop`` of ``--steps`` calls of
``env.step_batch`` (resets only the envs that finished) with uniform random actions in [-1, 1]^2, the env
states and the observations carried and donated (carrying the observation keeps XLA from dropping it as
dead code, as a collector that feeds it to the actor would).  ``env_steps_per_s`` = B * steps / best
steady-state call (after a warm-up call, ``jax.block_until_ready``); ``compile_s`` is the first call of the
first pair (trace + compile + one run of ``--steps``), ``compile_s_by_kind`` every pair's first call.
The env params are passed traced, as the trainer does; a kind that cannot trace them (a Python float
taken of a traced param) falls back to params closed over as constants and is listed in
``params_as_constants``.  ``done_fraction``: the fraction of env steps that ended an episode (each one
pays a reset inside the step).

EDT: ``edt_maps_per_s`` = ``attend_jax.obs.maps.distance_transform`` jit(vmap) over 4096 random N x N masks
(2 % occupied), steady state; ``scipy_edt_maps_per_s`` = ``scipy.ndimage.distance_transform_edt`` one map
at a time.  Initial states come from one jitted batched reset at the largest size (the physics state does
not depend on the observation kind), sliced for the smaller sizes.

Measured (shared 2-core CPU, load ~6-8, N = 50, 10 steps x 2 repeats; env steps/s at B = 1024 / 4096):
ldm 3126 / 3521, lm 10788 / 3778 (rerun alone: 13496 / 13347; one call hit a load spike), lid
19673 / 16381, oi 1530 / 1610 (params closed over, see above); 4 % of steps end an episode under random
actions; compile 40-80 s per pair; EDT 57k maps/s vs scipy 4.7k maps/s.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def _make_rollout(env, steps: int):
    """``rollout(params, key, states, obs) -> (states, obs, episodes ended)``: ``steps`` batched env steps
    with uniform random actions in a ``lax.fori_loop``, the observation carried."""
    import jax
    import jax.numpy as jnp

    def rollout(params, key, states, obs):
        b = obs.shape[0]

        def body(i, carry):
            st, ob, done_n, k = carry
            k, k_act, k_step = jax.random.split(k, 3)
            actions = jax.random.uniform(k_act, (b, 2), minval=-1.0, maxval=1.0)
            ob, st, _, term, trunc, _ = env.step_batch(jax.random.split(k_step, b), st, actions, params)
            return st, ob, done_n + jnp.sum(term | trunc), k

        st, ob, done_n, _ = jax.lax.fori_loop(0, steps, body, (states, obs, jnp.int32(0), key))
        return st, ob, done_n

    return rollout


def _head(tree, b: int):
    """The first ``b`` envs of a batched pytree, copied (the rollout donates its inputs)."""
    import jax
    import jax.numpy as jnp

    return jax.tree.map(lambda x: jnp.copy(x[:b]), tree)


def bench_env(
    config: str, kinds: list[str], sizes: list[int], steps: int, repeats: int, resolution: int, seed: int = 0
) -> dict:
    import functools

    import jax
    import jax.numpy as jnp
    import numpy as np

    from attend_jax.config import load_config
    from attend_jax.env.env import make_env
    from attend_jax.sim.step import reset_physics

    env0, params0 = make_env(load_config(config, [f"obs.resolution={resolution}"]))
    reset = jax.jit(jax.vmap(lambda k, p: reset_physics(k, p, env0.static)[0], in_axes=(0, None)))
    states_max = jax.block_until_ready(
        reset(jax.random.split(jax.random.key(seed), max(sizes)), params0.physics)
    )

    out: dict = {
        "env_steps_per_s": {},
        "compile_s_by_kind": {},
        "done_fraction": {},
        "params_as_constants": [],
    }
    fallback_errors = (jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError)
    for kind in kinds:
        env, params = make_env(load_config(config, [f"obs.kind={kind}", f"obs.resolution={resolution}"]))
        rollout = _make_rollout(env, steps)
        traced = jax.jit(rollout, donate_argnums=(2, 3))  # params an argument, as in the trainer
        closed = jax.jit(functools.partial(rollout, params), donate_argnums=(1, 2))  # params constants
        for d in ("env_steps_per_s", "compile_s_by_kind", "done_fraction"):
            out[d][kind] = {}
        for b in sizes:
            states, obs = _head(states_max, b), jnp.zeros((b, *env.observation_shape), jnp.float32)
            key = jax.random.key(seed + 1)
            call = functools.partial(traced, params, key)
            t0 = time.perf_counter()
            if kind in out["params_as_constants"]:
                call = functools.partial(closed, key)
                res = jax.block_until_ready(call(states, obs))
            else:
                try:
                    res = jax.block_until_ready(call(states, obs))
                except fallback_errors:  # raised while tracing, before any buffer is donated
                    out["params_as_constants"].append(kind)
                    call = functools.partial(closed, key)
                    res = jax.block_until_ready(call(states, obs))
            out["compile_s_by_kind"][kind][str(b)] = round(time.perf_counter() - t0, 2)
            best = float("inf")
            for _ in range(repeats):
                t0 = time.perf_counter()
                res = jax.block_until_ready(call(res[0], res[1]))
                best = min(best, time.perf_counter() - t0)
            out["env_steps_per_s"][kind][str(b)] = round(b * steps / best, 1)
            out["done_fraction"][kind][str(b)] = round(float(res[2]) / (b * steps), 4)
            if not np.isfinite(np.asarray(res[1])).all():
                raise SystemExit(f"bench_obs: non-finite observation for kind={kind} B={b}")
            del states, obs, res
    out["compile_s"] = out["compile_s_by_kind"][kinds[0]][str(sizes[0])]
    return out


def bench_edt(n: int = 50, batch: int = 4096, repeats: int = 3, n_scipy: int = 200, seed: int = 0) -> dict:
    import jax
    import jax.numpy as jnp
    import numpy as np
    from scipy import ndimage

    from attend_jax.obs.maps import distance_transform

    masks = np.random.default_rng(seed).random((batch, n, n)) < 0.02
    edt = jax.jit(jax.vmap(distance_transform))
    m = jnp.asarray(masks)
    t0 = time.perf_counter()
    jax.block_until_ready(edt(m))
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(edt(m))
        best = min(best, time.perf_counter() - t0)
    t0 = time.perf_counter()
    for k in range(n_scipy):
        ndimage.distance_transform_edt(~masks[k])
    scipy_rate = n_scipy / (time.perf_counter() - t0)
    return {
        "edt_maps_per_s": round(batch / best, 1),
        "scipy_edt_maps_per_s": round(scipy_rate, 1),
        "edt_compile_s": round(compile_s, 2),
        "edt_batch": batch,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print only the JSON object (one line)")
    ap.add_argument("--config", default="configs/walk.yaml")
    ap.add_argument("--kinds", default="ldm,lm,lid,oi")
    ap.add_argument("--sizes", default="1024,4096")
    ap.add_argument("--steps", type=int, default=10, help="env steps per timed call")
    ap.add_argument("--repeats", type=int, default=2, help="timed calls per pair (best taken)")
    ap.add_argument("--resolution", type=int, default=50, help="obs.resolution N of the local maps")
    ap.add_argument("--no-edt", action="store_true", help="skip the EDT micro-benchmark")
    args = ap.parse_args()

    import jax

    kinds = [k for k in args.kinds.split(",") if k]
    sizes = [int(s) for s in args.sizes.split(",") if s]
    out = bench_env(args.config, kinds, sizes, args.steps, args.repeats, args.resolution)
    if not args.no_edt:
        out.update(bench_edt(args.resolution))
    out.update(
        {
            "config": args.config,
            "resolution": args.resolution,
            "steps_per_call": args.steps,
            "repeats": args.repeats,
            "device": str(jax.devices()[0]),
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        }
    )
    print(json.dumps(out) if args.json else json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
