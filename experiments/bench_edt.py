"""Benchmark the pure-JAX EDT variants: the product's (attend_jax.obs.edt.distance_transform_jax) against the
superseded all-int16 chain (experiments/edt_variants.py) and scipy, and the full LDM observation in pure JAX.
The native kernel against the pure-JAX transform: ``scripts/bench_edt.py``.

    python experiments/bench_edt.py [--batch 4096] [--n 50] [--reps 5] [--json]

Prints ``edt_maps_per_s`` (one N x N channel per map, jit(vmap) over --batch maps, steady state, after
block_until_ready; best of --reps), ``edt_old_maps_per_s`` (the previous all-int16 transform,
``edt_variants.edt_separable_full``, timed interleaved with the new one in the same process because the machine is
shared) and ``edt_speedup`` (median over the --reps interleaved pairs of old time / new time),
``edt_cpu_speedup`` (ratio of the best process CPU times, less sensitive to the other
engineers' load than wall time), ``scipy_edt_maps_per_s`` (scipy.ndimage.distance_transform_edt, one map at a time),
``compile_s`` (first call of the jitted EDT), and for context ``ldm_obs_envs_per_s`` / ``ldm_obs_compile_s``:
local_maps + ldm (pure JAX) of one env (720 hits, target, 11 others) vmapped over --batch envs.

glibc serves allocations above its mmap threshold (at most 32 MiB by default) with fresh pages, so every
call page-faults its whole output (40 MB of float32 at B = 4096, N = 50): run with
``MALLOC_MMAP_THRESHOLD_=4294967296 MALLOC_TRIM_THRESHOLD_=4294967296`` to measure the kernels
themselves; ``malloc_mmap_threshold`` in the output records which setting was used.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy import ndimage

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # a source checkout: experiments/

from attend_jax.obs.edt import distance_transform_jax as distance_transform  # noqa: E402
from attend_jax.obs.maps import ldm, local_maps  # noqa: E402
from experiments.edt_variants import edt_separable_full as _edt_separable_full  # noqa: E402


def _time(fn, args, reps: int) -> tuple[float, float]:
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(reps):
        jax.block_until_ready(fn(*args))
    return compile_s, (time.perf_counter() - t0) / max(reps, 1)


def run(batch: int = 4096, n: int = 50, reps: int = 5) -> dict:
    rng = np.random.default_rng(0)
    masks = rng.random((batch, n, n)) < 0.02
    edt = jax.jit(jax.vmap(distance_transform))
    edt_old = jax.jit(jax.vmap(_edt_separable_full))
    m_dev = jnp.asarray(masks)
    compile_s, _ = _time(edt, (m_dev,), 0)
    old_compile_s, _ = _time(edt_old, (m_dev,), 0)
    new_t, old_t, new_cpu, old_cpu = [], [], [], []
    for _ in range(reps):  # interleaved: both see the same background load
        for fn, wall, cpu in ((edt_old, old_t, old_cpu), (edt, new_t, new_cpu)):
            c0 = time.process_time()
            wall.append(_time(fn, (m_dev,), 1)[1])
            cpu.append((time.process_time() - c0) / 2.0)  # _time ran fn twice (warm call + timed call)
    step_s, old_step_s = min(new_t), min(old_t)
    speedup = float(np.median(np.asarray(old_t) / np.asarray(new_t)))
    cpu_speedup = float(min(old_cpu) / min(new_cpu))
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
    obs = jax.jit(jax.vmap(lambda *a: ldm(local_maps(*a, n, 2.5, 1.0, 0.25), "jax")))
    obs_compile_s, obs_step_s = _time(obs, args, reps)
    return {
        "edt_maps_per_s": batch / step_s,
        "edt_old_maps_per_s": batch / old_step_s,
        "edt_speedup": speedup,
        "edt_cpu_s_per_batch": min(new_cpu),
        "edt_old_cpu_s_per_batch": min(old_cpu),
        "edt_cpu_speedup": cpu_speedup,
        "malloc_mmap_threshold": os.environ.get("MALLOC_MMAP_THRESHOLD_", "glibc default"),
        "edt_old_compile_s": old_compile_s,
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
