"""Latency of the numpy robot runtime on one core: scan -> map -> classify -> act -> safety, per decision.

    taskset -c 0 python scripts/bench_runtime.py --json                        # the shipped set, policies/
    taskset -c 0 python scripts/bench_runtime.py --json --policy-dir policies/walk
    python scripts/bench_runtime.py --json --random-policy                     # conv_small32, random weights, N = 50
    python scripts/bench_runtime.py --json --legacy-actor                      # decisions with the old numpy actor

Prints one JSON object: ``decision_ms`` (p50 / p99 / max wall-clock per decision), ``decision_cpu_ms`` (the
thread's CPU time, which preemption by other processes on a shared machine does not inflate), the actor of
the policy the decisions used timed three ways, interleaved (``numpy_actor_ms``: the runtime's
:class:`~attend_jax.runtime.policy.PolicyRunner`; ``numpy_actor_legacy_ms``: the per-layer numpy actor it
replaced, kept here only as the baseline; ``onnxruntime_actor_ms``), ``numpy_over_onnxruntime``, the LDM of a
3-channel map (``ldm_3ch_ms``), which policy the decisions used, ``load_avg_1min`` (how shared the machine
was), ``cpus`` (the affinity mask's size) and ``blas_threads`` (threadpoolctl's count, null without it).

One core: the BLAS / OpenMP thread counts are set to 1 before numpy loads, onnxruntime runs with one intra-
and one inter-op thread; pin the process with ``taskset -c 0`` (OpenBLAS then starts one thread anyway).
``--policy-dir`` (default: the repository's ``policies``, the per-state set the docs use) is read by
``AttendantRuntime.load``.  ``--random-policy`` instead exports a ``conv_small32``-shaped policy (2x2 average
pool, 5x5 / stride-5 patch conv with 32 filters, dense 256, dense 2; the shipped ones are ``conv_small``, 16
filters) with random weights through the production exporter; latency does not depend on the weights.  The scene is an indoor
corridor (walls 1.2 m left and right, one 6 m ahead) with the target walking beside the robot and five other
people; the target and the others move every step, so every decision rebuilds the maps.  No JAX is imported.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import collections  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from types import SimpleNamespace  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parent.parent

from attend_jax.cli.common import run_cli  # noqa: E402
from attend_jax.config import ConfigError  # noqa: E402
from attend_jax.policy_io.format import export_policy  # noqa: E402
from attend_jax.runtime import AttendantRuntime, PolicyRunner, maps_np  # noqa: E402

N_BEAMS = 720
DEFAULT_POLICIES = REPO / "policies"  # the per-state set the docs use (walk, sit, talk)


def random_policy(out: Path, resolution: int, seed: int = 0) -> None:
    """Export a random-weight policy shaped like networks.NETWORKS['conv_small32'] (numpy only)."""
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
    cfg = SimpleNamespace(train=SimpleNamespace(network="conv_small32"),
                          obs=SimpleNamespace(resolution=resolution, window_m=2.5, t_pred_s=1.0),
                          robot=SimpleNamespace(v_max=1.2, w_max=np.pi / 2), env=SimpleNamespace(user_state="walk"))
    export_policy(out, spec, params, cfg, (3, resolution, resolution), "ldm")


def legacy_actor(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
    """The numpy actor PolicyRunner used before its preallocated im2col plan (the baseline of
    ``numpy_actor_legacy_ms`` and ``--legacy-actor``): one numpy op per layer, a patch conv as reshape +
    matmul, any other conv as a sliding-window einsum.  obs (B, *shape) -> actions (B, 2)."""
    f32 = np.float32
    ops = []
    for layer in meta["layers"]:
        t = layer["type"]
        if t == "to_hwc":
            op = lambda x: x.transpose(0, 2, 3, 1)  # noqa: E731
        elif t == "avg_pool":
            def op(x, f=int(layer["factor"])):
                b, h, w, c = x.shape
                ph, pw = (-h) % f, (-w) % f
                if ph or pw:
                    x = np.pad(x, ((0, 0), (0, ph), (0, pw), (0, 0)), mode="edge")
                y = x.reshape(b, (h + ph) // f, f, (w + pw) // f, f, c).sum(axis=4).sum(axis=2)
                return y * f32(1.0 / (f * f))
        elif t == "conv2d":
            kern, bias = np.asarray(arrays[layer["kernel"]], f32), np.asarray(arrays[layer["bias"]], f32)
            op = _legacy_conv(kern, bias, int(layer["stride"]))
        elif t == "flatten":
            op = lambda x: x.reshape(x.shape[0], -1)  # noqa: E731
        else:  # dense
            kern, bias = np.asarray(arrays[layer["kernel"]], f32), np.asarray(arrays[layer["bias"]], f32)
            op = lambda x, kern=kern, bias=bias: x @ kern + bias  # noqa: E731
        act = {"relu": lambda x: np.maximum(x, f32(0.0)), "tanh": np.tanh, None: None}[layer.get("activation")]
        ops.append(op if act is None else (lambda x, op=op, act=act: act(op(x))))

    def run(obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, f32)
        for op in ops:
            x = op(x)
        return x.astype(f32)

    return run


def _legacy_conv(kern: np.ndarray, bias: np.ndarray, s: int) -> Callable[[np.ndarray], np.ndarray]:
    k = kern.shape[0]
    if k == s:
        flat = kern.reshape(-1, kern.shape[-1])

        def op(x: np.ndarray) -> np.ndarray:
            b, h, w, c = x.shape
            ho, wo = (h - k) // k + 1, (w - k) // k + 1
            p = x[:, : ho * k, : wo * k].reshape(b, ho, k, wo, k, c).transpose(0, 1, 3, 2, 4, 5)
            return p.reshape(b, ho, wo, k * k * c) @ flat + bias
    else:

        def op(x: np.ndarray) -> np.ndarray:
            win = np.lib.stride_tricks.sliding_window_view(x, (k, k), axis=(1, 2))[:, ::s, ::s]
            return np.einsum("bhwcij,ijcf->bhwf", win, kern, optimize=True) + bias
    return op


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


def blas_threads() -> int | None:
    """Threads of the BLAS numpy loaded (threadpoolctl), None where threadpoolctl is not installed."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return None
    return sum(int(i["num_threads"]) for i in threadpool_info() if i.get("user_api") == "blas") or None


def actor_times(policy: PolicyRunner, reps: int) -> dict[str, float | None]:
    """Median ms per single-observation call of the runtime's actor, the legacy numpy actor and onnxruntime:
    blocks of 25 back-to-back calls (warm caches, as a tight loop), the three actors' blocks interleaved so
    that a change in machine load hits all three alike."""
    obs = np.random.default_rng(1).uniform(0, 1.4, policy.input_shape).astype(np.float32)
    arrays = dict(np.load(policy.path / "policy.npz"))
    legacy = legacy_actor(policy.meta, arrays)
    fns: dict[str, Callable[[], object]] = {"numpy_actor_ms": lambda: policy.act(obs),
                                            "numpy_actor_legacy_ms": lambda: legacy(obs[None])[0]}
    try:
        import onnxruntime as ort

        from attend_jax.policy_io.onnx import build_model

        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        so.inter_op_num_threads = 1
        sess = ort.InferenceSession(build_model(policy.meta, arrays).SerializeToString(), so,
                                    providers=["CPUExecutionProvider"])
        feed = {"obs": obs[None]}
        fns["onnxruntime_actor_ms"] = lambda: sess.run(["action"], feed)
    except ImportError:
        pass
    ts: dict[str, list[float]] = {k: [] for k in fns}
    block = 25
    for _ in range(max(1, reps // block)):
        for k, fn in fns.items():
            fn()  # back in the caches after the other actors' block
            for _ in range(block):
                a = time.perf_counter()
                fn()
                ts[k].append(time.perf_counter() - a)
    out: dict[str, float | None] = {k: float(np.median(v) * 1e3) for k, v in ts.items()}
    out.setdefault("onnxruntime_actor_ms", None)
    return out


def bench(policy_dir: Path | None, resolution: int, steps: int, actor_reps: int, legacy: bool) -> dict[str, object]:
    with tempfile.TemporaryDirectory() as tmp:
        if policy_dir is None:
            policy_dir = Path(tmp)
            random_policy(policy_dir / "walk", resolution)
        try:
            rt = AttendantRuntime.load(policy_dir)
        except (ValueError, KeyError) as e:  # a malformed policy.json / policy.npz
            raise ConfigError(f"--policy-dir {policy_dir}: {e}") from e
        if legacy:  # the decisions run the legacy actor (the runtime calls policy.command)
            for p in rt.policies.values():
                run = legacy_actor(p.meta, dict(np.load(p.path / "policy.npz")))
                p.command = lambda obs, run=run, p=p: run(obs[None])[0].astype(np.float64) * p.action_scale
        rng = np.random.default_rng(0)
        scans = [corridor_scan(rng) for _ in range(64)]
        tracks = [scene_tracks(k, rng) for k in range(64)]
        for k in range(50):  # warm-up (caches, allocator)
            rt.step(scans[k % 64], tracks[k % 64], 0, 0.1 * k)
        t0 = 0.1 * 50
        lat = np.empty(steps)
        cpu = np.empty(steps)  # thread CPU time: immune to preemption by other processes on a shared machine
        reasons = 0
        used: collections.Counter[str] = collections.Counter()
        for k in range(steps):
            sc, tr = scans[k % 64], tracks[k % 64]
            c0 = time.thread_time()
            a = time.perf_counter()
            _, _, info = rt.step(sc, tr, 0, t0 + 0.1 * k)
            lat[k] = time.perf_counter() - a
            cpu[k] = time.thread_time() - c0
            reasons += info["reason"] is not None
            used[str(info["policy"])] += 1
        name = used.most_common(1)[0][0]
        policy = rt.policies.get(name) or next(iter(rt.policies.values()))
        actor = actor_times(policy, actor_reps)
        n = policy.input_shape[-1]
        maps = np.zeros((3, n, n), bool)
        maps[0, 0, :] = maps[0, :, 5] = True
        maps[1, 20:30, 30:40] = True
        maps[2, 35:45, 5:12] = True
        ts = []
        for _ in range(actor_reps):
            a = time.perf_counter()
            maps_np.ldm(maps)
            ts.append(time.perf_counter() - a)
    ort_ms, np_ms = actor["onnxruntime_actor_ms"], actor["numpy_actor_ms"]
    return {
        "decision_ms": {"p50": float(np.percentile(lat, 50) * 1e3), "p99": float(np.percentile(lat, 99) * 1e3),
                        "max": float(lat.max() * 1e3)},
        "decision_cpu_ms": {"p50": float(np.percentile(cpu, 50) * 1e3), "p99": float(np.percentile(cpu, 99) * 1e3)},
        **actor,
        "numpy_over_onnxruntime": None if ort_ms is None else np_ms / ort_ms,
        "ldm_3ch_ms": float(np.median(ts) * 1e3),
        "decision_actor": "legacy" if legacy else "PolicyRunner",
        "policy": name,
        "policies_used": dict(used),
        "obs_kind": policy.obs_kind,
        "input_shape": list(policy.input_shape),
        "steps": steps,
        "invalid_steps": int(reasons),
        "load_avg_1min": os.getloadavg()[0],
        "cpus": len(os.sched_getaffinity(0)),
        "blas_threads": blas_threads(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print one JSON object (the default output too)")
    ap.add_argument("--policy-dir", type=Path, default=DEFAULT_POLICIES,
                    help="exported policies, DIR/<state>/policy.json (default: the repository's policies/)")
    ap.add_argument("--random-policy", action="store_true",
                    help="instead of --policy-dir: a conv_small32-shaped policy with random weights")
    ap.add_argument("--resolution", type=int, default=50, help="map resolution of the --random-policy")
    ap.add_argument("--legacy-actor", action="store_true", help="decisions with the legacy numpy actor (baseline)")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--actor-reps", type=int, default=500)
    args = ap.parse_args()
    run_cli(lambda: print(json.dumps(bench(None if args.random_policy else args.policy_dir, args.resolution,
                                           args.steps, args.actor_reps, args.legacy_actor))))


if __name__ == "__main__":
    main()
