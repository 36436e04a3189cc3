"""Train one user state's DDPG policy.

    python scripts/train.py --config configs/talk.yaml [--out DIR] [--set section.key=value ...] [--resume]

Writes into DIR (default runs/<config name>): config.yaml, log.jsonl, tb/ (TensorBoard), checkpoints/ (orbax,
the whole training state), and at the end policy.npz + policy.json (the actor for the numpy runtime).
Bad input (unknown config key, wrong type, missing world file, --resume without a checkpoint) prints one
line and exits with status 2.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from attend_jax.cli.common import run_cli


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", required=True, help="YAML config, e.g. configs/walk.yaml")
    ap.add_argument("--out", default=None, help="output directory (default runs/<config stem>)")
    ap.add_argument("--set", action="append", default=[], metavar="section.key=value",
                    help="override a config value (repeatable)")
    ap.add_argument("--resume", action="store_true", help="continue from the latest checkpoint in --out")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar (log lines only)")
    args = ap.parse_args(argv)

    def go() -> None:
        from attend_jax.agents.ddpg.train import train
        from attend_jax.config import load_config

        cfg = load_config(args.config, args.set)
        out = args.out or str(Path("runs") / Path(args.config).stem)
        summary = train(cfg, out, resume=args.resume, progress=not args.no_progress)
        print(json.dumps(summary, default=str))

    run_cli(go)


if __name__ == "__main__":
    main()
