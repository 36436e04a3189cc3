"""Write the binary local maps of a batched env rollout to a raw file, the masks ``experiments/edt_fh.cc`` reads.

    python experiments/dump_lm_maps.py OUT.bin [--batch 4096] [--steps 10]

The LM observation (``obs.kind=lm``) of ``configs/walk.yaml`` after ``--steps`` random-action steps from
reset, as in ``scripts/bench_obs.py``: (batch, 3, 50, 50) uint8 in C order (obstacles, target, others).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[1]), str(Path(__file__).resolve().parents[1] / "scripts")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out")
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=10)
    args = ap.parse_args()

    import jax
    import jax.numpy as jnp
    import numpy as np
    from bench_obs import _make_rollout

    from attend_jax.config import load_config
    from attend_jax.env.env import make_env
    from attend_jax.sim.step import reset_physics

    env, params = make_env(load_config("configs/walk.yaml", ["obs.kind=lm"]))
    reset = jax.jit(jax.vmap(lambda k, p: reset_physics(k, p, env.static)[0], in_axes=(0, None)))
    st = reset(jax.random.split(jax.random.key(0), args.batch), params.physics)
    ob = jnp.zeros((args.batch, *env.observation_shape), jnp.float32)
    _, ob, _ = jax.jit(_make_rollout(env, args.steps))(params, jax.random.key(1), st, ob)
    m = np.asarray(ob) > 0.5
    m.astype(np.uint8).tofile(args.out)
    print(f"{args.out}: {m.shape}, empty channels {(~m.any(axis=(2, 3))).mean(axis=0).round(3).tolist()}")


if __name__ == "__main__":
    main()
