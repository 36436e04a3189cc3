"""What the user did just before the robot ran into them: replayed protocol cases, their collisions sorted.

    python experiments/collision_context.py --policy policies/dagger14 --trials 150 [--json]

Replays cases 0..trials-1 of the protocol (``--policy``, ``--config``, ``--scenario``, ``--world``, ``--set``
as for ``scripts/evaluate.py``), then counts the collisions with the target by what the target did in the
2 s before: ``turned`` (its heading swung by more than ``--swing-deg``), ``slowed`` (its speed fell below
``--slow-ratio`` of the earlier speed), ``straight``.  Method: experiments/collision.py::collision_context.
Also counts the cases in which the target walked backwards, against the direction to its waypoint, faster
than ``--backward-mps`` for ``--backward-s`` in a row (pushed back by walkers: the social force's
``people.target_backward_max_mps``), and how those cases ended (``backward`` in the JSON; method:
experiments/collision.py::backward_summary).  Prints a summary line per class (or JSON with ``--json``).  Bad input
prints one line and exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from attend_jax.cli.common import add_protocol_args, run_cli  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", required=True, help="exported-policy dir, 'geometric', 'geometric_smooth' or 'dwa'")
    add_protocol_args(ap, trials=150)
    ap.add_argument("--swing-deg", type=float, default=30.0, help="deg, heading swing that counts as a turn")
    ap.add_argument("--slow-ratio", type=float, default=0.5, help="speed fraction that counts as slowing")
    ap.add_argument("--backward-mps", type=float, default=0.2, help="m/s, backward speed that counts")
    ap.add_argument("--backward-s", type=float, default=0.5, help="s, for at least this long in a row")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    def go() -> None:
        from attend_jax.config import ConfigError
        from attend_jax.eval.protocol import protocol_config
        from attend_jax.eval.trajectories import ENDS, protocol_trajectories
        from experiments.collision import backward_summary, collision_context

        if args.trials < 1:
            raise ConfigError(f"--trials {args.trials}: expected at least 1")
        if args.backward_mps < 0.0 or args.backward_s <= 0.0:
            raise ConfigError(f"--backward-mps {args.backward_mps} / --backward-s {args.backward_s}: expected >= 0 "
                              "m/s and > 0 s")
        cfg = protocol_config(args.policy, args.config, args.scenario, tuple(args.set))
        trajs = protocol_trajectories(args.policy, cfg, range(args.trials), args.world, args.max_steps)
        ctx = collision_context(trajs, args.swing_deg, args.slow_ratio)
        ends = {e: sum(t["end"] == e for t in trajs) for e in ENDS}
        back = backward_summary(trajs, args.backward_mps, args.backward_s)
        report = {"policy": args.policy, "trials": args.trials, "ends": ends, **ctx, "backward": back}
        if args.json:
            print(json.dumps(report))
            return
        print(f"{args.policy}: {ends}; collisions {ctx['collisions']}: {ctx['with_target']} with the target, "
              f"{ctx['with_others']} with others or obstacles")
        for kind, rows in ctx["target"].items():
            where = ", ".join(f"{r['case']}@({r['end_xy'][0]:.1f},{r['end_xy'][1]:.1f})" for r in rows if "end_xy" in r)
            print(f"  target {kind}: {len(rows)}  {where}")
        peak = "-" if back["peak_mps_median"] is None else f"{back['peak_mps_median']:.2f}"
        print(f"target walked backwards in {back['cases']} cases (median peak {peak} m/s): ends "
              f"{ {k: v for k, v in back['ends_with'].items() if v} }; the others: "
              f"{ {k: v for k, v in back['ends_without'].items() if v} }")

    run_cli(go)


if __name__ == "__main__":
    main()
