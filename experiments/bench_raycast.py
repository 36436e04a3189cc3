"""Benchmark the LIDAR raycaster: batched env-raycasts per second, new vs old in one run.

Two scenes.  ``env``: the training env's real scene, exactly as ``attend_jax.sim.step.sense`` calls the raycaster:
``configs/walk.yaml``'s world (walls padded to the config's slots, world discs + chairs, then the person discs
of r = 0.25 m, inactive ones masked) at the states of ``attend_jax.sim.step.reset_physics``, walls shared by the
batch (``in_axes=None``).  ``hall``: an indoor hall of 40 wall segments (outer walls and partitions), 20 static discs (pillars, chairs) and
12 person discs (r = 0.25 m) scattered around each env's robot; 720 beams, ranges [0.05, 20] m.  Every env has
its own pose and people.  Prints JSON with ``--json``::

    {"env": {"4096": {"new": x, "old": x, "ratio": x}, ...}, "hall": {...}, "compile_s": {...}, ...}

Per scene and batch size the steady-state env-raycasts/s of ``jax.jit(jax.vmap(f))`` for ``new`` =
:func:`attend_jax.sensing.lidar.raycast` and ``old`` = ``raycasters._raycast_sectors`` (the previous sector-culled scan),
compile excluded and every call blocked on.  The machine is shared, so the two are timed in interleaved
rounds and each reports its fastest round; ``ratio`` = new / old.  ``max_abs_diff_m`` compares new and old on
the env scene.  ``overflow_fraction`` is the share of hall scans that made the old scan take its fallback;
``reference_raycasts_per_s`` is the float64 brute-force numpy oracle, one env at a time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

_REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(_REPO), str(_REPO / "tests")]  # a source checkout: experiments/ and the tests' numpy oracle

from reference import raycast_np  # noqa: E402

from attend_jax.sensing import lidar  # noqa: E402
from experiments import raycasters  # noqa: E402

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


def env_scene(b: int, seed: int = 0):
    """(fn -> jitted batched scan, args) for the training env's scene at ``b`` reset states."""
    from attend_jax.config import load_config
    from attend_jax.env.env import make_env
    from attend_jax.sim.step import reset_physics

    env, params = make_env(load_config("configs/walk.yaml"))
    p, s = params.physics, env.static
    w = p.world
    keys = jax.random.split(jax.random.key(seed), b)
    st = jax.jit(jax.vmap(lambda k: reset_physics(k, p, s)[0]))(keys)
    rad = jnp.full(st.people.pos.shape[:-1] + (1,), p.sim.person_radius)
    discs = jnp.concatenate([st.discs, jnp.concatenate([st.people.pos, rad], -1)], 1)
    mask = jnp.concatenate([jnp.broadcast_to(w.disc_mask, st.discs.shape[:2]), st.people.active], 1)
    n_beams, r_max, r_min = s.n_beams, p.sim.lidar_max_range, p.sim.lidar_min_range

    def make(fn):
        return jax.jit(jax.vmap(lambda pose, d, dm, ww, wm: fn(pose, ww, d, n_beams, r_max, wall_mask=wm,
                                                                disc_mask=dm, min_range=r_min),
                                in_axes=(0, 0, 0, None, None)))

    info = {"n_beams": n_beams, "wall_slots": int(w.walls.shape[0]), "walls_real": int(w.wall_mask.sum()),
            "disc_slots": int(discs.shape[1]), "discs_real_mean": float(mask.sum(1).mean())}
    return make, (st.robot.pose, discs, mask, w.walls, w.wall_mask), info


def _interleaved(fns: dict, args: tuple, rounds: int, reps: int) -> dict:
    """Fastest-round seconds per call of each fn, the fns timed in turn in every round."""
    for f in fns.values():
        jax.block_until_ready(f(*args))
    best = {k: float("inf") for k in fns}
    for _ in range(rounds):
        for k, f in fns.items():
            t0 = time.perf_counter()
            for _ in range(reps):
                out = f(*args)
            jax.block_until_ready(out)
            best[k] = min(best[k], (time.perf_counter() - t0) / reps)
    return best


def _compile_s(f, args) -> float:
    t0 = time.perf_counter()
    jax.block_until_ready(f(*args))
    return time.perf_counter() - t0


def run(batches=(1024, 4096), rounds: int = 5, reps: int = 2, ref_scans: int = 10, seed: int = 0) -> dict:
    out: dict = {"env": {}, "hall": {}, "compile_s": {}}
    impls = {"new": lidar.raycast, "old": raycasters._raycast_sectors}
    big = max(batches)

    make, args, info = env_scene(big, seed)
    fns = {k: make(f) for k, f in impls.items()}
    out["compile_s"]["env"] = {k: _compile_s(f, args) for k, f in fns.items()}
    r_new, r_old = fns["new"](*args), fns["old"](*args)
    out["env_max_abs_diff_m"] = float(jnp.max(jnp.abs(r_new[0] - r_old[0])))
    out["env_hit_agreement"] = float(jnp.mean(r_new[1] == r_old[1]))
    for b in batches:
        sub = tuple(a[:b] for a in args[:3]) + args[3:]
        t = _interleaved(fns, sub, rounds, reps)
        out["env"][str(b)] = {k: b / v for k, v in t.items()} | {"ratio": t["old"] / t["new"]}

    rng = np.random.default_rng(seed)
    walls, static = hall_scene(rng)
    hall = batch(rng, big, walls, static)
    hfns = {k: jax.jit(jax.vmap(lambda p, w, d, f=f: f(p, w, d, N_BEAMS, MAX_RANGE, min_range=MIN_RANGE)))
            for k, f in impls.items()}
    out["compile_s"]["hall"] = {k: _compile_s(f, hall) for k, f in hfns.items()}
    for b in batches:
        sub = tuple(a[:b] for a in hall)
        t = _interleaved(hfns, sub, rounds, reps)
        out["hall"][str(b)] = {k: b / v for k, v in t.items()} | {"ratio": t["old"] / t["new"]}
    over = jax.jit(jax.vmap(lambda p, w, d: raycasters._raycast_culled(
        p, w, d, jnp.ones(w.shape[0], bool), jnp.ones(d.shape[0], bool), jnp.float32(MAX_RANGE),
        jnp.float32(MIN_RANGE), n_beams=N_BEAMS)[2]))(*hall)
    out["overflow_fraction"] = float(jnp.mean(over))
    p, w, d = (np.asarray(a) for a in hall)
    t0 = time.perf_counter()
    for i in range(ref_scans):
        raycast_np(p[i], w[i], d[i], N_BEAMS, MAX_RANGE, MIN_RANGE)
    out["reference_raycasts_per_s"] = ref_scans / (time.perf_counter() - t0)
    out["config"] = {"env": info, "hall": {"n_beams": N_BEAMS, "walls": int(walls.shape[0]),
                                           "discs": int(d.shape[1])},
                     "rounds": rounds, "reps": reps, "device": jax.devices()[0].device_kind}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved timing rounds per batch size")
    ap.add_argument("--reps", type=int, default=2, help="calls per round")
    ap.add_argument("--batches", type=int, nargs="+", default=[1024, 4096], help="batch sizes (envs)")
    a = ap.parse_args()
    res = run(batches=tuple(a.batches), rounds=a.rounds, reps=a.reps)
    print(json.dumps(res) if a.json else json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
