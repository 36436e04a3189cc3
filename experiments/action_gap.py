"""A policy's actions against a teacher's, at the states the policy visits (definitions:
experiments/diagnostics.py).

    python scripts/action_gap.py --policy policies/time_to_train/sit --teacher geometric --trials 64 --json
    python scripts/action_gap.py --policy runs/tt_sit --critic runs/tt_sit --world configs/worlds/env1.yaml
    python scripts/action_gap.py --policy runs/tt_sit --driver teacher     # the in-distribution error

The cases are the evaluation protocol's (case i = seed i; the config is built as for scripts/evaluate.py:
``--config``, else configs/<policy's user state>.yaml, with ``--scenario`` and ``--set`` on top).  ``--critic
RUN`` also scores both actions with the first critic of RUN's newest checkpoint.  Prints a table, or JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from attend_jax.cli.common import add_protocol_args, run_cli  # noqa: E402


def _row(name: str, g: dict) -> str:
    if not g.get("steps"):
        return f"{name:<14} {0:>7}"
    q = (f"  {g['q_policy']:8.2f} {g['q_teacher']:8.2f} {g['critic_prefers_policy']:6.2f}"
         if "q_policy" in g else "")
    pm, tm, ga = g["policy_mean"], g["teacher_mean"], g["gap_abs"]
    return (f"{name:<14} {g['steps']:>7} {ga[0]:6.3f} {ga[1]:6.3f} {g['gap_sq']:6.3f}  "
            f"{pm[0]:+6.2f} {pm[1]:+6.2f}  {tm[0]:+6.2f} {tm[1]:+6.2f}{q}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", required=True, help="exported-policy dir, or a baseline name (geometric, dwa, ...)")
    ap.add_argument("--teacher", default="geometric", help="geometric | dwa | dwa_goal (a train.expert kind)")
    ap.add_argument("--driver", default="policy", help="policy | teacher: whose action is executed")
    ap.add_argument("--critic", default=None, metavar="RUN", help="training run dir whose critic scores both actions")
    add_protocol_args(ap, trials=64)
    ap.add_argument("--time-edges", default="0,1,2,5,10", help="episode-time bucket edges [s], from 0")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    def go() -> None:
        from attend_jax.config import ConfigError
        from attend_jax.eval.protocol import protocol_config
        from experiments.diagnostics import action_gap

        try:
            edges = tuple(float(x) for x in args.time_edges.split(","))
        except ValueError:
            raise ConfigError(f"--time-edges: expected comma-separated seconds, got {args.time_edges!r}") from None
        cfg = protocol_config(args.policy, args.config, args.scenario, tuple(args.set))
        rep = action_gap(args.policy, cfg, args.teacher, args.trials, args.world, args.max_steps, edges,
                         args.critic, args.driver)
        if args.json:
            print(json.dumps(rep, indent=2))
            return
        print(f"case list: {rep['case_list_version']}  ({rep['trials']} cases, mean episode "
              f"{rep['mean_episode_s']:.1f} s; policy {rep['policy']}, teacher {rep['teacher']}, "
              f"{rep['driver']} drives)")
        print("outcomes: " + ", ".join(f"{k} {v}" for k, v in rep["outcomes"].items()))
        q = "  Q(pol.)  Q(tea.) pol>tea" if rep["critic_run"] else ""
        print(f"{'steps':<14} {'n':>7} {'|dv|':>6} {'|dw|':>6} {'sq':>6}  {'pol v':>6} {'pol w':>6}  "
              f"{'tea v':>6} {'tea w':>6}{q}")
        print(_row("all", rep["all"]))
        print(_row("first step", rep["first_step"]))
        for name, g in rep["by_user_state"].items():
            print(_row(name, g))
        for b in rep["by_time_s"]:
            to = "" if b["to_s"] is None else f"{b['to_s']:g}"
            print(_row(f"t {b['from_s']:g}-{to} s", b))

    run_cli(go)


if __name__ == "__main__":
    main()
