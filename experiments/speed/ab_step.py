"""A/B of the env-step levers in one process: each variant is the current code with some levers switched
back to their previous form (patched in while tracing), compiled as a ``steps``-step rollout of
``step_batch`` (as ``scripts/bench_obs.py``), and all are timed in interleaved rounds on copies of the same
states (best round each), so they see the same background load.

    nice -n 19 python experiments/speed/ab_step.py --b 4096 --variants old,new,old+force,...

A variant is ``new`` or ``old`` optionally followed by ``+lever`` / ``-lever`` items: ``old+force`` = all
previous forms except the closed-form social force; ``new-noise`` = the current code with
``jax.random.normal`` for the noise.  Levers: ``force`` (closed-form social force vs ``jax.grad``),
``noise`` (``attend_jax.rng.normal`` vs ``jax.random.normal``), ``vis`` (bit-mask visibility vs the
(P, beams) comparison), ``slots`` (the others' capsules from ``env.OTHERS_SLOTS`` slots when the batch
allows, vs always all), ``chunk=K`` (``step_batch``'s reset_chunk).  Prints JSON: env-steps/s, compile s.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
import types
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

LEVERS = ("force", "noise", "vis", "slots")


def _parse(spec: str) -> tuple[set[str], int]:
    base, *rest = spec.replace("-", "|-").replace("+", "|+").split("|")
    on = set(LEVERS) if base == "new" else set()
    chunk = 0
    for item in rest:
        name = item[1:]
        if name.startswith("chunk="):
            chunk = int(name.split("=")[1])
        elif item[0] == "+":
            on.add(name)
        else:
            on.discard(name)
    return on, chunk


@contextlib.contextmanager
def patched(on: set[str]):
    import jax
    import jax.numpy as jnp

    from attend_jax.env import env as env_mod
    from attend_jax.sensing import perception
    from attend_jax.sim import social_force as sf
    from attend_jax.sim import step as st

    saved = (st.social_force, st.social_force_autodiff, st.rng, perception.rng, st._hit_people, env_mod.OTHERS_SLOTS)
    old_rng = types.SimpleNamespace(normal=lambda k, shape: jax.random.normal(k, shape))
    # the step takes people.social_force's form (autodiff by default): both names point at the lever's choice
    if "force" not in on:
        st.social_force = sf.social_force_autodiff
    else:
        st.social_force_autodiff = sf.social_force
    if "noise" not in on:
        st.rng = perception.rng = old_rng
    if "vis" not in on:
        st._hit_people = lambda person, n: jnp.any(person[None, :] == jnp.arange(n)[:, None], axis=1)
    if "slots" not in on:
        env_mod.OTHERS_SLOTS = 1 << 20  # every capsule, no cond
    try:
        yield
    finally:
        st.social_force, st.social_force_autodiff, st.rng, perception.rng, st._hit_people, env_mod.OTHERS_SLOTS = saved


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="configs/walk.yaml")
    ap.add_argument("--b", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--edt", default="auto")
    ap.add_argument("--variants", default="old,new")
    args = ap.parse_args()
    import jax
    import jax.numpy as jnp

    from attend_jax.config import load_config
    from attend_jax.env.env import make_env
    from attend_jax.sim.step import reset_physics

    env, params = make_env(load_config(args.config, ["obs.kind=ldm", "obs.resolution=50", f"obs.edt={args.edt}"]))
    b, steps = args.b, args.steps
    states = jax.jit(jax.vmap(lambda k, p: reset_physics(k, p, env.static)[0], in_axes=(0, None)))(
        jax.random.split(jax.random.key(0), b), params.physics)
    obs0 = jnp.zeros((b, *env.observation_shape), jnp.float32)

    def make(chunk):
        def rollout(params, key, st, ob):
            def body(i, carry):
                st, ob, n, k = carry
                k, ka, ks = jax.random.split(k, 3)
                a = jax.random.uniform(ka, (b, 2), minval=-1.0, maxval=1.0)
                ob, st, _, term, trunc, _ = env.step_batch(jax.random.split(ks, b), st, a, params, chunk)
                return st, ob, n + jnp.sum(term | trunc), k

            st, ob, n, _ = jax.lax.fori_loop(0, steps, body, (st, ob, jnp.int32(0), key))
            return st, ob, n

        return rollout

    variants = [v for v in args.variants.split(",") if v]
    calls, comp = [], {}
    key = jax.random.key(1)
    for v in variants:
        on, chunk = _parse(v)
        with patched(on):
            t0 = time.perf_counter()
            fn = jax.jit(make(chunk), donate_argnums=(2, 3)).lower(params, key, states, obs0).compile()
            comp[v] = round(time.perf_counter() - t0, 2)
        copy = lambda t: jax.tree.map(jnp.copy, t)  # noqa: E731
        res = jax.block_until_ready(fn(params, key, copy(states), copy(obs0)))
        calls.append([fn, res])
    best = dict.fromkeys(variants, float("inf"))
    for _ in range(args.repeats):
        for v, c in zip(variants, calls, strict=True):
            t0 = time.perf_counter()
            c[1] = jax.block_until_ready(c[0](params, key, c[1][0], c[1][1]))
            best[v] = min(best[v], time.perf_counter() - t0)
    print(json.dumps({"b": b, "edt": args.edt,
                      "env_steps_per_s": {v: round(b * steps / t, 1) for v, t in best.items()},
                      "compile_s": comp, "done_fraction": {v: round(float(c[1][2]) / (b * steps), 4)
                                                           for v, c in zip(variants, calls, strict=True)}}))


if __name__ == "__main__":
    main()
