"""Regenerate the paper's Table I, III or IV next to the paper's numbers.

    python scripts/reproduce.py table1 [--out runs/reproduce]
    python scripts/reproduce.py table3 --budget-env-steps N [--trials 500] [--out runs/reproduce]
                                [--set section.key=value ...] [--only ldm,lid]
    python scripts/reproduce.py table4 --budget-env-steps N [--only 25,50] ...

table1: the user-state classifier (the paper's cascade and the HMM filter on the synthetic dataset of
attend_jax/classify/dataset.py); writes <out>/table1.json and <out>/table1.md.

table3 (LID, LM, LDM, OI at 50x50) / table4 (LDM at N = 25, 38, 50, 75, 100): for each row, trains one
policy (the config's train section: DDPG by default; --set train.* chooses TD3 / BC / demonstrations) on env1 (configs/walk.yaml + the row's obs.kind / obs.resolution + --set overrides) for
--budget-env-steps env steps (summed over envs), evaluates it with the protocol on env2 (--trials seeded
cases) and writes <out>/<table>.json (all rows), <out>/<table>.md (our row beside the paper's, with the
budget, this command and the case-list version) and <out>/<table>_curves.png (in-training eval success and
return against env steps and wall time).  The LID row always trains train.network=mlp; the map rows use
the config's network.  --set may not touch obs.kind (table3), obs.resolution (table4) or
train.total_env_steps (that is --budget-env-steps); in table3 it may change obs.resolution.

Resuming: each row trains in <out>/runs/<kind>-n<resolution>.  A run whose directory holds policy.json is
finished and is REUSED, not retrained (its saved config.yaml must equal the row's config, otherwise this
stops with an error naming the keys); a run with checkpoints but no policy.json is resumed from its newest
checkpoint; protocol results are cached in the run's eval.json.  So an interrupted reproduce continues
where it stopped when rerun with the same arguments.  Table III's LDM row and Table IV's 50 row share one
run.  Note that each run's checkpoints hold its replay buffer (train.buffer_bytes, 2 GB by default, times
train.keep_checkpoints).

Bad input (unknown row, config key or value, a forbidden --set, a missing budget) prints one line and
exits with status 2.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from attend_jax.cli.common import run_cli


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("table", choices=["table1", "table3", "table4"])
    ap.add_argument("--budget-env-steps", type=int, default=None,
                    help="table3/4: env steps per row (summed over envs); required")
    ap.add_argument("--trials", type=int, default=500, help="protocol cases per row (case i = seed i)")
    ap.add_argument("--out", default="runs/reproduce", help="output folder (tables, figure, runs/)")
    ap.add_argument("--config", default="configs/walk.yaml", help="base config of every row")
    ap.add_argument("--set", action="append", default=[], metavar="section.key=value",
                    help="config override for every row (repeatable)")
    ap.add_argument("--only", default=None, help="comma-separated rows: lid,lm,ldm,oi (table3) or 25,38,50,75,100")
    ap.add_argument("--max-steps", type=int, default=None,
                    help="cut protocol episodes after this many steps (tests; default: the time limit)")
    ap.add_argument("--no-progress", action="store_true", help="no training progress bar")
    args = ap.parse_args(argv)
    command = "python scripts/reproduce.py " + shlex.join(sys.argv[1:] if argv is None else argv)

    def go() -> None:
        from attend_jax.config import ConfigError
        from attend_jax.eval import reproduce as rp

        out = Path(args.out)
        if args.table == "table1":
            rp.reproduce_table1(out, command=command)
            print((out / "table1.md").read_text())
            return
        if args.budget_env_steps is None:
            raise ConfigError(f"{args.table}: --budget-env-steps is required (env steps per row)")
        only = args.only.split(",") if args.only else None
        rp.reproduce_table(args.table, args.budget_env_steps, trials=args.trials, out=out, overrides=args.set,
                           only=only, config=args.config, max_steps=args.max_steps,
                           progress=not args.no_progress, command=command)
        print((out / f"{args.table}.md").read_text())
        print(f"wrote {out / (args.table + '.json')}, {out / (args.table + '.md')}, "
              f"{out / (args.table + '_curves.png')}", file=sys.stderr)

    run_cli(go)


if __name__ == "__main__":
    main()
