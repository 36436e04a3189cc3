"""Draw a world with robot, people (coloured by state), LIDAR hits and routes as PNG; an episode as GIF.

    python scripts/render.py --config configs/combined.yaml --png out/world.png --gif out/episode.gif --steps 300

The robot is driven by the geometric attendant (attend_jax.control.geometric) unless --policy DIR names an exported
policy (policy.npz + policy.json from scripts/train.py).
"""

from __future__ import annotations

import argparse

from attend_jax.cli.common import run_cli  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="configs/walk.yaml")
    ap.add_argument("--world", default=None, help="world file (default: the config's env.world)")
    ap.add_argument("--set", action="append", default=[], metavar="section.key=value")
    ap.add_argument("--png", default="out/world.png")
    ap.add_argument("--gif", default=None)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--policy", default="geometric")
    args = ap.parse_args()

    def go() -> None:
        from attend_jax.config import load_config
        from attend_jax.viz.rollout import render_episode

        cfg = load_config(args.config, args.set)
        summary = render_episode(cfg, world=args.world, png=args.png, gif=args.gif, steps=args.steps,
                                 seed=args.seed, policy=args.policy)
        print(summary)

    run_cli(go)


if __name__ == "__main__":
    main()
