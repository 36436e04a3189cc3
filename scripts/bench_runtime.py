"""Latency of the numpy robot runtime on one core: scan -> map -> classify -> act -> safety, per decision.

    python scripts/bench_runtime.py --json                    # conv_small-shaped random policy, LDM N = 50
    python scripts/bench_runtime.py --json --policy-dir DIR   # the exported policies in DIR (AttendantRuntime.load)

Prints ``{"decision_ms": {"p50": x, "p99": x}, "onnxruntime_actor_ms": x, "numpy_actor_ms": x, ...}``
(wall-clock per decision; ``decision_cpu_ms`` is the thread's CPU time, which preemption by other processes
on a shared machine does not inflate; ``load_avg_1min`` says how shared the machine was).
One core: the BLAS / OpenMP thread counts are set to 1 before numpy loads, onnxruntime runs with one
intra- and one inter-op thread.  Without ``--policy-dir`` the policy has the default learner architecture
(``conv_small``: 2x2 average pool, 5x5/stride-5 patch conv with 32 filters, dense 256, dense 2) with random
weights written by the production exporter; latency does not depend on the weights.  The scene is an indoor
corridor (walls 1.2 m left and right, one 6 m ahead) with the target walking beside the robot and five other
people; the target and the others move every step, so every decision rebuilds the maps.  No JAX is imported.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from types import SimpleNamespace  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from attend_jax.policy_io.format import export_policy  # noqa: E402
from attend_jax.runtime import (  # noqa: E402
    AttendantRuntime,
    PolicyRunner,
    maps_np,  # noqa: E402
)

N_BEAMS = 720


def conv_small_policy(out: Path, resolution: int, seed: int = 0) -> None:
    """Export a random-weight policy shaped like networks.NETWORKS['conv_small'] (numpy only)."""
    spec = SimpleNamespace(trunk=({"kind": "pool", "factor": 2},
                                  {"kind": "conv", "features": 32, "kernel": 5, "stride": 5},
                                  {"kind": "flatten"}), head_hidden=256, map_input=True)
    side = ((resolution + 1) // 2 - 5) // 5 + 1
    rng = np.random.default_rng(seed)
    params = {"params": {
        "trunk": {"conv1_kernel": rng.normal(0, 0.1, (5, 5, 3, 32)), "conv1_bias": np.zeros(32)},
        "hidden": {"kernel": rng.normal(0, 0.05, (side * side * 32, 256)), "bias": np.zeros(256)},
        "out": {"kernel": rng.normal(0, 0.1, (256, 2)), "bias": np.zeros(2)},
    }}
    cfg = SimpleNamespace(train=SimpleNamespace(network="conv_small"),
                          obs=SimpleNamespace(resolution=resolution, window_m=2.5),
                          robot=SimpleNamespace(v_max=1.2, w_max=np.pi / 2), env=SimpleNamespace(user_state="walk"))
    export_policy(out, spec, params, cfg, (3, resolution, resolution), "ldm")


def corridor_scan(rng: np.random.Generator) -> np.ndarray:
    """Ranges (720,) to walls y = +-1.2 m and x = 6 m, with 1 cm noise."""
    ang = 2 * np.pi * np.arange(N_BEAMS) / N_BEAMS
    c, s = np.cos(ang), np.sin(ang)
    with np.errstate(divide="ignore"):
        r = np.minimum(np.where(np.abs(s) > 1e-9, 1.2 / np.abs(s), np.inf), np.where(c > 1e-9, 6.0 / c, np.inf))
    return np.clip(r + rng.normal(0, 0.01, N_BEAMS), 0.05, 20.0)


def scene_tracks(k: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    ph = 0.05 * k
    pos = np.array([[0.3 + 0.1 * np.sin(ph), 0.7], [2.0, -0.6], [3.5, 0.5], [-1.5, 0.8], [1.0, -1.0], [5.0, 0.0]])
    pos = pos + rng.normal(0, 0.02, pos.shape)
    vel = np.array([[1.0, 0.0], [-1.2, 0.0], [0.0, 0.0], [1.0, 0.1], [0.0, 0.0], [-0.8, 0.2]])
    return {"ids": np.arange(6), "pos": pos, "vel": vel, "height": np.array([1.6, 1.7, 1.65, 1.8, 1.5, 1.7]),
            "yaw": np.array([0.0, np.pi, 1.0, 0.0, 2.0, np.pi])}


def bench(policy_dir: Path | None, resolution: int, steps: int, actor_reps: int) -> dict[str, object]:
    with tempfile.TemporaryDirectory() as tmp:
        if policy_dir is None:
            policy_dir = Path(tmp)
            conv_small_policy(policy_dir / "walk", resolution)
        rt = AttendantRuntime.load(policy_dir)
        rng = np.random.default_rng(0)
        scans = [corridor_scan(rng) for _ in range(64)]
        tracks = [scene_tracks(k, rng) for k in range(64)]
        for k in range(50):  # warm-up (caches, allocator)
            rt.step(scans[k % 64], tracks[k % 64], 0, 0.1 * k)
        t0 = 0.1 * 50
        lat = np.empty(steps)
        cpu = np.empty(steps)  # thread CPU time: immune to preemption by other processes on a shared machine
        reasons = 0
        for k in range(steps):
            sc, tr = scans[k % 64], tracks[k % 64]
            c0 = time.thread_time()
            a = time.perf_counter()
            _, _, info = rt.step(sc, tr, 0, t0 + 0.1 * k)
            lat[k] = time.perf_counter() - a
            cpu[k] = time.thread_time() - c0
            reasons += info["reason"] is not None
        policy: PolicyRunner = rt.state_policy[next(iter(rt.state_policy))]
        obs = np.random.default_rng(1).uniform(0, 1.4, policy.input_shape).astype(np.float32)

        def per_call(fn, reps: int) -> float:
            fn()
            ts = []
            for _ in range(reps):
                a = time.perf_counter()
                fn()
                ts.append(time.perf_counter() - a)
            return float(np.median(ts) * 1e3)

        numpy_ms = per_call(lambda: policy.act(obs), actor_reps)
        onnx_ms: float | None = None
        try:
            import onnxruntime as ort

            from attend_jax.policy_io.onnx import build_model

            so = ort.SessionOptions()
            so.intra_op_num_threads = 1
            so.inter_op_num_threads = 1
            model = build_model(policy.meta, {k: v for k, v in np.load(policy.path / "policy.npz").items()})
            sess = ort.InferenceSession(model.SerializeToString(), so, providers=["CPUExecutionProvider"])
            feed = {"obs": obs[None]}
            onnx_ms = per_call(lambda: sess.run(["action"], feed), actor_reps)
        except ImportError:
            pass
        n = policy.input_shape[-1]
        maps = np.zeros((3, n, n), bool)
        maps[0, 0, :] = maps[0, :, 5] = True
        maps[1, 20:30, 30:40] = True
        maps[2, 35:45, 5:12] = True
        ldm_ms = per_call(lambda: maps_np.ldm(maps), actor_reps)
    return {
        "decision_ms": {"p50": float(np.percentile(lat, 50) * 1e3), "p99": float(np.percentile(lat, 99) * 1e3),
                        "max": float(lat.max() * 1e3)},
        "decision_cpu_ms": {"p50": float(np.percentile(cpu, 50) * 1e3), "p99": float(np.percentile(cpu, 99) * 1e3)},
        "load_avg_1min": os.getloadavg()[0],
        "onnxruntime_actor_ms": onnx_ms,
        "numpy_actor_ms": numpy_ms,
        "ldm_3ch_ms": ldm_ms,
        "obs_kind": policy.obs_kind,
        "input_shape": list(policy.input_shape),
        "steps": steps,
        "invalid_steps": int(reasons),
        "threads": 1,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print one JSON object (the default output too)")
    ap.add_argument("--policy-dir", type=Path, default=None)
    ap.add_argument("--resolution", type=int, default=50, help="map resolution of the built-in policy")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--actor-reps", type=int, default=500)
    args = ap.parse_args()
    print(json.dumps(bench(args.policy_dir, args.resolution, args.steps, args.actor_reps)))


if __name__ == "__main__":
    main()
