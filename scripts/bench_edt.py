"""Benchmark the exact EDT (attend_jax.maps.distance_transform) against scipy, and the full LDM observation.

    python scripts/bench_edt.py [--batch 4096] [--n 50] [--reps 5] [--json]

Prints ``edt_maps_per_s`` (one N x N channel per map, jit(vmap) over --batch maps, steady state, after
block_until_ready), ``scipy_edt_maps_per_s`` (scipy.ndimage.distance_transform_edt, one map at a time),
``compile_s`` (first call of the jitted EDT), and for context ``ldm_obs_envs_per_s`` / ``ldm_obs_compile_s``:
local_maps + ldm of one env (720 hits, target, 11 others) vmapped over --batch envs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy import ndimage

from attend_jax.maps import distance_transform, ldm, local_maps


def _time(fn, args, reps: int) -> tuple[float, float]:
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(reps):
        jax.block_until_ready(fn(*args))
    return compile_s, (time.perf_counter() - t0) / reps


def run(batch: int = 4096, n: int = 50, reps: int = 5) -> dict:
    rng = np.random.default_rng(0)
    masks = rng.random((batch, n, n)) < 0.02
    edt = jax.jit(jax.vmap(distance_transform))
    compile_s, step_s = _time(edt, (jnp.asarray(masks),), reps)
    n_sc = 200
    t0 = time.perf_counter()
    for k in range(n_sc):
        ndimage.distance_transform_edt(~masks[k])
    scipy_rate = n_sc / (time.perf_counter() - t0)

    nb, k_all = 720, 11
    ang = 2 * np.pi * np.arange(nb) / nb
    rr = rng.uniform(0.3, 3.0, (batch, nb))
    hits = np.stack([rr * np.cos(ang), rr * np.sin(ang)], -1).astype(np.float32)
    args = (
        jnp.asarray(hits), jnp.ones((batch, nb), bool),
        jnp.asarray(rng.uniform(-1, 1, (batch, 2)), jnp.float32), jnp.asarray(rng.uniform(-1, 1, (batch, 2)), jnp.float32),
        jnp.ones((batch,), bool),
        jnp.asarray(rng.uniform(-2, 2, (batch, k_all, 2)), jnp.float32),
        jnp.asarray(rng.uniform(-1, 1, (batch, k_all, 2)), jnp.float32), jnp.ones((batch, k_all), bool),
    )
    obs = jax.jit(jax.vmap(lambda *a: ldm(local_maps(*a, n, 2.5, 1.0, 0.25))))
    obs_compile_s, obs_step_s = _time(obs, args, reps)
    return {
        "edt_maps_per_s": batch / step_s,
        "scipy_edt_maps_per_s": scipy_rate,
        "compile_s": compile_s,
        "ldm_obs_envs_per_s": batch / obs_step_s,
        "ldm_obs_compile_s": obs_compile_s,
        "batch": batch,
        "n": n,
        "backend": jax.default_backend(),
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    res = run(args.batch, args.n, args.reps)
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:24s} {v:.4g}" if isinstance(v, float) else f"{k:24s} {v}")


if __name__ == "__main__":
    main(sys.argv[1:])
