"""Dump a short batched rollout (observations, rewards, dones, final state) to an .npz, to compare two
checkouts bit for bit: run it with each checkout on PYTHONPATH and compare with ``--compare A B``.

    PYTHONPATH=/tmp/base nice -n 19 python experiments/speed/dump_rollout.py --out /tmp/a.npz
    PYTHONPATH=. nice -n 19 python experiments/speed/dump_rollout.py --out /tmp/b.npz [--autodiff-force]
    python experiments/speed/dump_rollout.py --compare /tmp/a.npz /tmp/b.npz

``--autodiff-force``: run with ``social_force_autodiff`` patched in for ``social_force`` (where it exists), to
check that everything else is unchanged bit for bit.  The env takes the autodiff form anyway unless the config
sets ``people.social_force: closed_form``.
"""

from __future__ import annotations

import argparse
import sys


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="configs/walk.yaml")
    ap.add_argument("--b", type=int, default=512)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--kind", default="ldm")
    ap.add_argument("--edt", default="auto")
    ap.add_argument("--out", default="")
    ap.add_argument("--autodiff-force", action="store_true")
    ap.add_argument("--compare", nargs=2, default=None)
    args = ap.parse_args()
    import numpy as np

    if args.compare:
        a, b = (np.load(p) for p in args.compare)
        bad = [k for k in a.files if not np.array_equal(a[k], b[k], equal_nan=True)]
        print("identical" if not bad else f"differ: {bad[:20]} ({len(bad)} of {len(a.files)})")
        for k in bad[:5]:
            d = np.abs(a[k].astype(np.float64) - b[k].astype(np.float64))
            print(f"  {k}: max |diff| {np.nanmax(d):.3g}, {np.mean(d > 0):.3%} of entries")
        return
    import jax

    from attend_jax.config import load_config
    from attend_jax.env.env import make_env

    if args.autodiff_force:
        from attend_jax.sim import social_force as sf
        from attend_jax.sim import step as st

        st.social_force = sf.social_force_autodiff
    env, params = make_env(load_config(args.config, [f"obs.kind={args.kind}", f"obs.edt={args.edt}"]))
    b = args.b
    obs, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(jax.random.split(jax.random.key(0), b), params)
    step = jax.jit(env.step_batch)
    out = {}
    k = jax.random.key(1)
    for i in range(args.steps):
        k, ka, ks = jax.random.split(k, 3)
        acts = jax.random.uniform(ka, (b, 2), minval=-1.0, maxval=1.0)
        obs, state, rew, term, trunc, info = step(jax.random.split(ks, b), state, acts, params)
        out[f"obs{i}"] = np.asarray(obs)
        out[f"rew{i}"] = np.asarray(rew)
        out[f"done{i}"] = np.asarray(term | trunc)
    for path, leaf in jax.tree_util.tree_flatten_with_path(state)[0]:
        leaf = jax.random.key_data(leaf) if jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key) else leaf
        out["state" + jax.tree_util.keystr(path)] = np.asarray(leaf)
    np.savez(args.out, **out)
    print("wrote", args.out, len(out), "arrays")


if __name__ == "__main__":
    sys.exit(main())
