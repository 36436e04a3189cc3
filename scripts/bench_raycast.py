"""Benchmark the LIDAR raycaster: batched env-raycasts per second on this machine.

Scene: an indoor hall of 40 wall segments (outer walls and partitions), 20 static discs (pillars, chairs) and
12 person discs (r = 0.25 m) scattered around each env's robot; 720 beams, ranges [0.05, 20] m.  Every env has
its own pose and people.  Prints JSON with ``--json``::

    {"raycasts_per_s": {"1024": x, "4096": x}, "compile_s": x, "reference_raycasts_per_s": x, ...}

``raycasts_per_s`` is the steady state of ``jax.jit(jax.vmap(raycast))`` (compile excluded, each call
blocked on); ``compile_s`` is the first call at the largest batch; ``reference_raycasts_per_s`` is the
float64 brute-force numpy oracle, one env at a time.  ``dense_raycasts_per_s`` is the same JAX scan without
culling, and ``overflow_fraction`` the share of envs whose culled scan needed the exact fallback.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from attend_jax import lidar
from attend_jax.reference import raycast_np

N_BEAMS = 720
MAX_RANGE = 20.0
MIN_RANGE = 0.05


def hall_scene(rng: np.random.Generator, n_walls: int = 40, n_static: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """A 24 m x 16 m hall: 12 outer-wall pieces plus axis-aligned partitions, and static discs."""
    w, h = 24.0, 16.0
    walls = []
    for k in range(3):  # each side in three pieces, as a world file drawn by hand would be
        x0, x1 = w * k / 3, w * (k + 1) / 3
        y0, y1 = h * k / 3, h * (k + 1) / 3
        walls += [[x0, 0, x1, 0], [x0, h, x1, h], [0, y0, 0, y1], [w, y0, w, y1]]
    while len(walls) < n_walls:
        x, y = rng.uniform(2, w - 2), rng.uniform(2, h - 2)
        length = rng.uniform(1.0, 4.0)
        walls.append([x, y, x + length, y] if rng.random() < 0.5 else [x, y, x, y + length])
    discs = np.concatenate([rng.uniform([1, 1], [w - 1, h - 1], (n_static, 2)),
                            rng.uniform(0.15, 0.4, (n_static, 1))], axis=1)
    return np.asarray(walls, np.float32), discs.astype(np.float32)


def batch(rng: np.random.Generator, b: int, walls: np.ndarray, static: np.ndarray, n_people: int = 12):
    """Per-env poses (outside every static disc) and person discs 0.5-6 m around the robot."""
    poses = np.stack([rng.uniform(1, 23, b), rng.uniform(1, 15, b), rng.uniform(-np.pi, np.pi, b)], 1)
    d = np.hypot(poses[:, None, 0] - static[None, :, 0], poses[:, None, 1] - static[None, :, 1])
    inside = (d < static[None, :, 2] + 0.3).any(1)
    poses[inside, :2] = [12.0, 0.5]  # near the bottom wall, clear of the partitions' 2 m margin
    rr = rng.uniform(0.5, 6.0, (b, n_people))
    aa = rng.uniform(-np.pi, np.pi, (b, n_people))
    people = np.stack([poses[:, None, 0] + rr * np.cos(aa), poses[:, None, 1] + rr * np.sin(aa),
                       np.full((b, n_people), 0.25)], -1)
    discs = np.concatenate([np.broadcast_to(static, (b,) + static.shape), people], 1)
    return (jnp.asarray(poses, jnp.float32), jnp.asarray(np.broadcast_to(walls, (b,) + walls.shape)),
            jnp.asarray(discs, jnp.float32))


def _time(fn, args, reps: int) -> float:
    jax.block_until_ready(fn(*args))
    t0 = time.perf_counter()
    for _ in range(reps):
        out = fn(*args)
    jax.block_until_ready(out)
    return (time.perf_counter() - t0) / reps


def run(batches=(1024, 4096), reps: int = 10, ref_scans: int = 20, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    walls, static = hall_scene(rng)

    def one(fn):
        return jax.jit(jax.vmap(lambda p, w, d: fn(p, w, d, N_BEAMS, MAX_RANGE, min_range=MIN_RANGE)))

    culled, dense = one(lidar.raycast), one(lidar.raycast_dense)
    out: dict = {"raycasts_per_s": {}, "dense_raycasts_per_s": {}}
    big = max(batches)
    args = batch(rng, big, walls, static)
    t0 = time.perf_counter()
    jax.block_until_ready(culled(*args))
    out["compile_s"] = time.perf_counter() - t0
    for b in batches:
        sub = tuple(a[:b] for a in args)
        out["raycasts_per_s"][str(b)] = b / _time(culled, sub, reps)
        out["dense_raycasts_per_s"][str(b)] = b / _time(dense, sub, max(2, reps // 4))
    over = jax.jit(jax.vmap(lambda p, w, d: lidar._raycast_culled(
        p, w, d, jnp.ones(w.shape[0], bool), jnp.ones(d.shape[0], bool), jnp.float32(MAX_RANGE),
        jnp.float32(MIN_RANGE), n_beams=N_BEAMS)[2]))(*args)
    out["overflow_fraction"] = float(jnp.mean(over))
    p, w, d = (np.asarray(a) for a in args)
    t0 = time.perf_counter()
    for i in range(ref_scans):
        raycast_np(p[i], w[i], d[i], N_BEAMS, MAX_RANGE, MIN_RANGE)
    out["reference_raycasts_per_s"] = ref_scans / (time.perf_counter() - t0)
    out["config"] = {"n_beams": N_BEAMS, "walls": int(walls.shape[0]), "discs": int(d.shape[1]),
                     "sector_beams": lidar.SECTOR_BEAMS, "walls_per_sector": lidar.MAX_WALLS_PER_SECTOR,
                     "discs_per_sector": lidar.MAX_DISCS_PER_SECTOR, "device": jax.devices()[0].device_kind}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--reps", type=int, default=10, help="timed calls per batch size")
    a = ap.parse_args()
    res = run(reps=a.reps)
    print(json.dumps(res) if a.json else json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
