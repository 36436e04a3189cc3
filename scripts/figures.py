"""Regenerate the paper's pictures (Figs. 5, 6, 7, 14 and the OI / LID representations) from the real env.

    python scripts/figures.py [--out docs/figures] [--config configs/walk.yaml] [--set section.key=value]

Builds the Fig. 5-like scene of :mod:`attend_jax.viz.figures` (a reset of the env, then the robot and people
placed by hand, perception and LIDAR noise off) and writes fig5_scene.png, fig6_local_maps.png,
fig7_distance_maps.png, fig14_rewards.png, oi_panorama.png and lid_vector.png.
"""

from __future__ import annotations

import argparse

from attend_jax.cli.common import run_cli  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="docs/figures", help="output folder")
    ap.add_argument("--config", default="configs/walk.yaml")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="section.key=value",
        help="config override (after the figures' perception.enabled=false, lidar.noise=false)",
    )
    ap.add_argument(
        "--prior",
        default="configs/companion_prior_ethucy.yaml",
        help="fitted companion prior for the 4th reward panel ('' = none)",
    )
    ap.add_argument("--seed", type=int, default=0, help="reset key of the base state")
    args = ap.parse_args()

    def go() -> None:
        from attend_jax.viz.figures import make_figures

        paths = make_figures(args.out, args.config, args.set, args.prior or None, seed=args.seed)
        for name, path in paths.items():
            print(f"{name}: {path}")

    run_cli(go)


if __name__ == "__main__":
    main()
