"""A few protocol cases drawn on the test world: the robot's and the target's paths and how each ended.

    python scripts/plot_trajectories.py --policy dwa --cases 0,1,2,3 --out docs/figures/trajectories_walk_dwa.png

``--policy``, ``--config``, ``--scenario``, ``--world`` and ``--set`` mean what they mean for
``scripts/evaluate.py``: case i is the same episode as the protocol's case i.  Prints a JSON line per case
(its end and length).  Bad input prints one line and exits with status 2.
"""

from __future__ import annotations

import argparse
import json

from attend_jax.cli.common import run_cli  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", required=True, help="exported-policy dir, 'geometric', 'geometric_smooth' or 'dwa'")
    ap.add_argument("--cases", default="0,1,2,3", help="comma-separated case numbers")
    ap.add_argument("--config")
    ap.add_argument("--scenario", choices=["walk", "stand", "sit", "talk", "combined"])
    ap.add_argument("--world", help="world file (default: the config's env.test_world)")
    ap.add_argument("--set", action="append", default=[], metavar="section.key=value")
    ap.add_argument("--max-steps", type=int)
    ap.add_argument("--out", required=True, help="PNG path")
    args = ap.parse_args()

    def go() -> None:
        from attend_jax.config import ConfigError
        from attend_jax.eval.protocol import get_protocol, protocol_config
        from attend_jax.eval.trajectories import plot_trajectories, protocol_trajectories

        try:
            cases = [int(c) for c in args.cases.split(",") if c.strip()]
        except ValueError:
            raise ConfigError(f"--cases {args.cases!r}: expected comma-separated integers") from None
        if not cases or min(cases) < 0:
            raise ConfigError(f"--cases {args.cases!r}: expected one or more case numbers >= 0")
        cfg = protocol_config(args.policy, args.config, args.scenario, tuple(args.set))
        trajs = protocol_trajectories(args.policy, cfg, cases, args.world, args.max_steps)
        world = get_protocol(args.policy, cfg, args.world, args.max_steps).env.world
        plot_trajectories(world, trajs, args.out, title=f"{args.policy} on {world.name}")
        for tr in trajs:
            print(json.dumps({"case": tr["case"], "end": tr["end"], "duration_s": round(tr["steps"] * tr["dt"], 1)}))

    run_cli(go)


if __name__ == "__main__":
    main()
