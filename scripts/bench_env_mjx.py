"""Benchmark the MJX backend: one control period (robot physics step + corner-LRF mjx.ray scan), vmapped.

Prints ``{"env_steps_per_s": {"256": x, "1024": x}, "compile_s": x, "peak_rss_mb": x, ...}`` with ``--json``.
CPU only; one short measurement per batch size (compile reported separately, steady state after
``jax.block_until_ready``).
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import time

import jax
import jax.numpy as jnp
import numpy as np

from attend_jax.sim.mjx import MJXBackend
from attend_jax.sim.mjx.lidar import UST20_BEAMS, mjx_raycast
from attend_jax.sim.world import load_world


def bench(world_path: str, batches: list[int], n_steps: int, max_people: int, n_site_beams: int,
          lidar: bool = True) -> dict:
    be = MJXBackend(load_world(world_path), max_people=max_people)

    def period(d, cmd, ppl, active):
        d, pose, col = be.step(d, cmd, ppl, 0.1, active)
        if not lidar:
            return d, (pose, col)
        rng, kind, hit = mjx_raycast(be, d, 720, 20.0, 0.05, n_site_beams)
        return d, (pose, col, rng, kind, hit)

    step = jax.jit(jax.vmap(period))
    reset = jax.jit(jax.vmap(be.reset))
    out: dict = {"env_steps_per_s": {}, "compile_s": {}, "world": world_path, "max_people": max_people,
                 "n_site_beams": n_site_beams, "lidar": lidar, "n_substeps": be.n_substeps, "n_steps": n_steps,
                 "device": jax.devices()[0].platform}
    for b in batches:
        rng = np.random.default_rng(0)
        lo, hi = np.array(be.mj_model.stat.center[:2]) - 1.0, np.array(be.mj_model.stat.center[:2]) + 1.0
        poses = np.c_[rng.uniform(lo[0], hi[0], b), rng.uniform(lo[1], hi[1], b), rng.uniform(-math.pi, math.pi, b)]
        ppl = jnp.asarray(rng.uniform(1.0, 5.0, (b, max_people, 2)), jnp.float32)
        active = jnp.ones((b, max_people), bool)
        cmd = jnp.asarray(np.c_[rng.uniform(-1.2, 1.2, b), rng.uniform(-1.5, 1.5, b)], jnp.float32)
        d = reset(jnp.asarray(poses, jnp.float32), ppl, active)
        t0 = time.perf_counter()
        d, y = step(d, cmd, ppl, active)
        jax.block_until_ready(y)
        out["compile_s"][str(b)] = round(time.perf_counter() - t0, 2)
        t0 = time.perf_counter()
        for _ in range(n_steps):
            d, y = step(d, cmd, ppl, active)
        jax.block_until_ready(y)
        out["env_steps_per_s"][str(b)] = round(b * n_steps / (time.perf_counter() - t0), 1)
    out["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    ap.add_argument("--world", default="configs/worlds/env1.yaml")
    ap.add_argument("--batches", default="256,1024")
    ap.add_argument("--steps", type=int, default=3, help="timed control periods per batch size")
    ap.add_argument("--max-people", type=int, default=12)
    ap.add_argument("--no-lidar", action="store_true", help="time the physics step alone")
    ap.add_argument("--site-beams", type=int, default=UST20_BEAMS, help="rays per 270 deg LRF")
    a = ap.parse_args()
    res = bench(a.world, [int(x) for x in a.batches.split(",")], a.steps, a.max_people, a.site_beams, not a.no_lidar)
    print(json.dumps(res) if a.json else json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
