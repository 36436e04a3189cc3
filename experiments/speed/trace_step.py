"""Per-kernel time of one jitted ``step_batch`` at batch B from a jax.profiler trace (XLA:CPU thunks).

    nice -n 19 python experiments/speed/trace_step.py --b 4096 --top 40

Traces ``--calls`` calls of the compiled step on warmed-up states, reads the Perfetto JSON the profiler
writes, and prints the summed duration per event name (the XLA fusion / thunk names), largest first, with
the share of the traced wall time.  Names map to HLO with ``--dump DIR`` (XLA's ``--xla_dump_to``; set before
JAX starts).
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="configs/walk.yaml")
    ap.add_argument("--b", type=int, default=4096)
    ap.add_argument("--edt", default="auto")
    ap.add_argument("--calls", type=int, default=3)
    ap.add_argument("--top", type=int, default=40)
    ap.add_argument("--dump", default="")
    ap.add_argument("--depth", type=int, default=4, help="call-stack frames to group by")
    ap.add_argument("--fn", default="step_batch", help="step_batch | core")
    args = ap.parse_args()
    if args.dump:
        os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + f" --xla_dump_to={args.dump} --xla_dump_hlo_as_text"

    import jax

    from attend_jax.config import load_config
    from attend_jax.env.env import make_env

    env, params = make_env(load_config(args.config, ["obs.kind=ldm", "obs.resolution=50", f"obs.edt={args.edt}"]))
    b = args.b
    obs, st = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(jax.random.split(jax.random.key(0), b), params)
    if args.fn == "core":
        fn = jax.jit(lambda k, s, a, p: jax.vmap(env._step_core, in_axes=(0, 0, 0, None))(k, s, a, p)[:2])
    else:
        fn = jax.jit(lambda k, s, a, p: env.step_batch(k, s, a, p)[:2])
    k = jax.random.key(1)
    step_b = jax.jit(env.step_batch)
    for _ in range(10):
        k, ka, ks = jax.random.split(k, 3)
        a = jax.random.uniform(ka, (b, 2), minval=-1.0, maxval=1.0)
        obs, st, *_ = step_b(jax.random.split(ks, b), st, a, params)
    k, ka, ks = jax.random.split(k, 3)
    a = jax.random.uniform(ka, (b, 2), minval=-1.0, maxval=1.0)
    keys = jax.random.split(ks, b)
    jax.block_until_ready(fn(keys, st, a, params))
    jax.block_until_ready(fn(keys, st, a, params))
    d = tempfile.mkdtemp(prefix="trace_step_")
    jax.profiler.start_trace(d, create_perfetto_trace=True)
    t0 = time.perf_counter()
    for _ in range(args.calls):
        jax.block_until_ready(fn(keys, st, a, params))
    wall = time.perf_counter() - t0
    jax.profiler.stop_trace()
    path = glob.glob(f"{d}/**/perfetto_trace.json.gz", recursive=True)[0]
    with gzip.open(path) as f:
        tr = json.load(f)
    ev = tr["traceEvents"] if isinstance(tr, dict) else tr
    tot = collections.Counter()
    cnt = collections.Counter()
    for e in ev:
        if e.get("ph") == "X" and "dur" in e:
            tot[e["name"]] += e["dur"]
            cnt[e["name"]] += 1
    skip = ("ThunkExecutor", "$", "PjitFunction")
    kern = {n: us for n, us in tot.items() if not n.startswith(skip)}
    print(f"wall per call {1e3 * wall / args.calls:.1f} ms; kernels sum {sum(kern.values()) / 1e3 / args.calls:.1f} "
          f"ms per call; trace {path}")
    where = {}
    if args.dump:
        from experiments.speed.hlo_frames import stacks

        mods = sorted(glob.glob(f"{args.dump}/*jit__lambda*cpu_after_optimizations.txt"), key=os.path.getmtime)
        where = stacks(mods[-1])
    pkg = lambda ch: [f for f in ch if f[1] not in ("trace_step.py",)]  # noqa: E731
    by_fn = collections.Counter()
    for name, us in kern.items():
        ch = pkg(where.get(name, []))
        key = " > ".join(f[0] for f in ch[: args.depth]) if ch else "(unknown) " + name.split(".")[0]
        by_fn[key] += us
    print(f"-- by call stack (first {args.depth} frames)")
    for key, us in by_fn.most_common(args.top):
        print(f"{us / 1e3 / args.calls:9.2f} ms  {key[:160]}")
    print("-- top kernels")
    for name, us in sorted(kern.items(), key=lambda x: -x[1])[: args.top]:
        ch = pkg(where.get(name, []))
        loc = " > ".join(f"{f[0]}:{f[2]}" for f in ch[-3:])
        print(f"{us / 1e3 / args.calls:9.2f} ms  x{cnt[name] // args.calls:<3d} {name[:40]:40s} {loc[:150]}")


if __name__ == "__main__":
    main()
