"""Train seeds x a hyperparameter grid in one vmapped program and write a results table.

    python scripts/sweep.py --config configs/walk.yaml --seeds 4 \
        --grid train.actor_lr=1.0e-4,3.0e-4 --grid train.tau=0.001,0.005 [--out runs/sweep_walk]

Grid keys must be traced: the ``train`` floats of ``losses.HParams`` (gamma, tau, actor_lr, critic_lr,
grad_clip, ou_theta, ou_sigma, target_noise, target_noise_clip) or float fields of other sections (env
params).  Writes ``results.csv``, ``results.json`` and ``results.md`` into ``--out`` (default: a new folder
under ``runs/``) and prints the table.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from attend_jax.cli.common import use_compilation_cache

use_compilation_cache()  # before JAX is imported below

from attend_jax.agents.ddpg.sweep import format_table, parse_grid, sweep  # noqa: E402
from attend_jax.agents.ddpg.train import TrainError  # noqa: E402
from attend_jax.config import ConfigError, load_config  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=None, help="YAML config (default: built-in defaults)")
    ap.add_argument("--seeds", type=int, default=1, help="seeds per grid point (train.seed, +1, ...)")
    ap.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2", help="repeatable")
    ap.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="config override, repeatable"
    )
    ap.add_argument("--out", default=None,
                    help="output directory (default runs/sweep_<config name>_<date-time>, never an earlier sweep's)")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    try:
        cfg = load_config(a.config, a.set)
        out = a.out or str(Path("runs") / f"sweep_{Path(a.config or 'defaults').stem}_{time.strftime('%Y%m%d-%H%M%S')}")
        rows = sweep(cfg, a.seeds, parse_grid(a.grid), out, progress=not a.no_progress)
        print(f"wrote {out}", file=sys.stderr)
    except (TrainError, ConfigError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_table(rows), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
