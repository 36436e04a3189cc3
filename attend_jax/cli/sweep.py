"""Train seeds x a hyperparameter grid and write a results table.

    python scripts/sweep.py --config configs/walk.yaml --seeds 4 \
        --grid train.actor_lr=1.0e-4,3.0e-4 --grid train.tau=0.001,0.005 [--out runs/sweep_walk]
    python scripts/sweep.py --backend ray --config configs/walk.yaml --seeds 2 \
        --grid train.batch_size=128,256 --grid obs.resolution=25,50 [--gpus-per-trial 1]

``--backend local`` (the default) trains every run in ONE vmapped program; its grid keys must be traced:
the ``train`` floats of ``losses.HParams`` (gamma, tau, actor_lr, critic_lr, grad_clip, ou_theta,
ou_sigma, target_noise, target_noise_clip) or float fields of other sections (env params).  With several
devices the runs (or each run's envs) are split over them, and ``--coordinator`` / ``--num-processes`` /
``--process-id`` join a multi-host run (docs/SCALING.md).  ``--backend ray`` (the ``[ray]`` extra) runs
every grid point x seed as its own Ray Tune trial, one ``train()`` each, so any config key may be gridded.
Writes ``results.csv``, ``results.json`` and ``results.md`` into ``--out`` (default: a new folder under
``runs/``) and prints the table.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from attend_jax.cli.common import use_compilation_cache

use_compilation_cache()  # before JAX is imported below

from attend_jax import parallel  # noqa: E402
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
    ap.add_argument("--backend", choices=["local", "ray"], default="local",
                    help="local: one vmapped program (traced keys); ray: one Ray Tune trial per run (any key)")
    g = ap.add_argument_group("--backend ray")
    g.add_argument("--ray-address", default=None, help="a running Ray cluster (default $RAY_ADDRESS, else a local one)")
    g.add_argument("--cpus-per-trial", type=float, default=1.0, help="CPUs each trial holds")
    g.add_argument("--gpus-per-trial", type=float, default=0.0, help="GPUs each trial holds")
    parallel.add_distributed_args(ap)
    a = ap.parse_args(argv)
    try:
        out = a.out or str(Path("runs") / f"sweep_{Path(a.config or 'defaults').stem}_{time.strftime('%Y%m%d-%H%M%S')}")
        if a.backend == "ray":
            from attend_jax.agents.ddpg.ray_sweep import ray_sweep

            rows = ray_sweep(a.config, a.set, a.seeds, a.grid, out, cpus_per_trial=a.cpus_per_trial,
                             gpus_per_trial=a.gpus_per_trial, address=a.ray_address)
        else:
            parallel.initialize_distributed(a.coordinator, a.num_processes, a.process_id)
            cfg = load_config(a.config, a.set)
            rows = sweep(cfg, a.seeds, parse_grid(a.grid), out, progress=not a.no_progress)
        print(f"wrote {out}", file=sys.stderr)
    except (TrainError, ConfigError, parallel.ParallelError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_table(rows), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
