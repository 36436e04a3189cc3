"""Fit the companion prior distrib(x, y) of eq. (5) to real walking dyads (ETH/UCY) and write it as YAML.

Two-person groups, frames where both walk faster than --min-speed m/s; partner offset in the group-heading
frame (heading = mean velocity direction; x forward, y left); two mirrored Gaussian lobes fitted to (x, |y|)
(see attend_jax.reward.prior.load_eth_ucy_dyads / fit_mirrored_lobes).

    python scripts/fit_companion_prior.py [--data DIR] [--out configs/companion_prior_ethucy.yaml] [--json]

--data DIR: the ETH/UCY folder, one sub-folder per scene with obsmat.txt and groups.txt (written by
``attend-data ethucy --dest DIR``); default ../shared/data/eth_ucy beside the repository.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from attend_jax.cli.common import run_cli
from attend_jax.data import ethucy
from attend_jax.reward.prior import default_prior, fit_mirrored_lobes, load_eth_ucy_dyads, save_prior


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, metavar="DIR",
                    help=f"ETH/UCY folder, one sub-folder per scene (default: {ethucy.FALLBACK_LABEL})")
    ap.add_argument("--out", default="configs/companion_prior_ethucy.yaml", help="output YAML")
    ap.add_argument("--min-speed", type=float, default=0.3, help="m/s, both members must walk this fast")
    ap.add_argument("--max-dist", type=float, default=2.0, help="m, offsets farther than this are dropped")
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args(argv)
    result: dict = {}

    def go() -> None:
        result.update(_fit(args))  # a PriorError is one of run_cli's expected errors: one line, exit 2

    run_cli(go)
    return result


def _fit(args: argparse.Namespace) -> dict:
    root = ethucy.find_root(args.data)
    if root is None:
        raise FileNotFoundError(f"no --data DIR given and no ETH/UCY folder at {ethucy.FALLBACK_LABEL} "
                                "(attend-data ethucy --dest DIR fetches it)")
    off = load_eth_ucy_dyads(root, args.min_speed)
    prior = fit_mirrored_lobes(off["x"], off["y"], args.max_dist)
    n_kept = int((np.hypot(off["x"], off["y"]) <= args.max_dist).sum())
    per_scene = {s: int((off["scene"] == s).sum()) for s in sorted(set(off["scene"].tolist()))}
    extra = {
        "data": str(args.data) if args.data is not None else ethucy.FALLBACK_LABEL,
        "min_speed_mps": args.min_speed,
        "max_dist_m": args.max_dist,
        "offsets": int(off["x"].size),
        "offsets_used": n_kept,
        "offsets_per_scene": per_scene,
    }
    save_prior(prior, args.out, extra)
    d = default_prior()
    lobe = lambda p: {k: float(np.asarray(getattr(p, k))[0]) for k in ("mu_x", "mu_y", "sigma_x", "sigma_y")}  # noqa: E731
    result = {"fitted": lobe(prior), "spec_default": lobe(d), **extra, "out": str(args.out)}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{'':10s} {'fitted':>8s} {'spec':>8s}")
        for k in ("mu_x", "mu_y", "sigma_x", "sigma_y"):
            print(f"{k:10s} {result['fitted'][k]:8.3f} {result['spec_default'][k]:8.3f}")
        print(f"offsets: {n_kept} used of {extra['offsets']} ({per_scene}); wrote {args.out}")
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
