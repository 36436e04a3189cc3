"""Time ``social_force`` (closed form) against ``social_force_autodiff`` (the previous jax.grad form) under
jit(vmap) at B envs of the training env's sizes (12 people, 16 walls, 12 discs), interleaved rounds, best of
each; prints ms per B-env call and the largest difference relative to the force scale.

    nice -n 19 python experiments/speed/bench_social.py --b 4096
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--b", type=int, default=4096)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    import jax
    import jax.numpy as jnp
    import numpy as np

    from attend_jax.sim.social_force import SocialForceParams, social_force, social_force_autodiff

    rng = np.random.default_rng(0)
    b, p, s, c = args.b, 12, 16, 12
    f = lambda *sh: jnp.asarray(rng.uniform(0, 6, sh), jnp.float32)  # noqa: E731
    goal = rng.normal(size=(b, p, 2))
    goal /= np.linalg.norm(goal, axis=-1, keepdims=True)
    walls = np.concatenate([rng.uniform(-1, 7, (s, 2)), rng.uniform(-1, 7, (s, 2))], 1)
    discs = np.concatenate([rng.uniform(-1, 7, (c, 2)), rng.uniform(0.1, 0.4, (c, 1))], 1)
    a = (f(b, p, 2), jnp.asarray(rng.normal(0, 0.8, (b, p, 2)), jnp.float32), jnp.asarray(goal, jnp.float32),
         jnp.asarray(rng.uniform(0, 1.5, (b, p)), jnp.float32), jnp.asarray(rng.random((b, p)) < 0.85),
         jnp.asarray(walls, jnp.float32), jnp.asarray(rng.random(s) < 0.7), jnp.asarray(discs, jnp.float32),
         jnp.asarray(rng.random(c) < 0.8), f(b, 2), jnp.asarray(rng.normal(0, 0.5, (b, 2)), jnp.float32))
    prm = SocialForceParams()
    ax = (0, 0, 0, 0, 0, None, None, None, None, 0, 0)
    fns = {name: jax.jit(jax.vmap(lambda *x, fn=fn: fn(*x, True, prm), in_axes=ax))
           for name, fn in (("closed_form", social_force), ("autodiff", social_force_autodiff))}
    outs = {k: np.asarray(fn(*a)) for k, fn in fns.items()}
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(args.repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*a))
            best[k] = min(best[k], time.perf_counter() - t0)
    scale = 1.0 + np.abs(outs["autodiff"]).max(axis=(1, 2))
    err = (np.abs(outs["closed_form"] - outs["autodiff"]).max(axis=(1, 2)) / scale)
    print({k: round(1e3 * v, 2) for k, v in best.items()}, "ratio", round(best["autodiff"] / best["closed_form"], 2),
          "max rel diff", float(err.max()), "median", float(np.median(err)))


if __name__ == "__main__":
    main()
