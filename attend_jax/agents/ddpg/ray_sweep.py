"""Grids of any config key as Ray Tune trials: ``scripts/sweep.py --backend ray`` (the ``[ray]`` extra).

The local sweep (:mod:`.sweep`) trains runs that differ only in traced values as one vmapped program, on
one process.  Keys that set shapes or program structure (``train.batch_size``, ``train.n_envs``,
``train.network``, ``obs.resolution``, ``obs.kind``, ...) need a program per value: here every grid point
x seed is one Ray Tune trial, one :func:`.train.train` run of its own config in its own worker process,
holding ``cpus_per_trial`` CPUs and ``gpus_per_trial`` GPUs of whatever Ray cluster ``ray.init`` reaches
(``address``, ``$RAY_ADDRESS``, or a new local one sized to this machine).  Every trial config is built
and validated on the driver before Ray starts, so a bad key or value is a one-line error, not a failed
trial.

Output: trial ``i`` trains into ``OUT/trials/<i>/`` (config.yaml, log.jsonl, tb/, checkpoints/,
policy.npz + policy.json); Ray's own records go to ``OUT/ray/``; the driver writes ``results.csv``,
``results.json`` and ``results.md`` like the local sweep, one row per trial (labels, final evaluation,
last logged losses, throughput, and ``error``: empty, or the first line of what stopped the trial).
"""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from attend_jax.agents.ddpg.learner import TrainError
from attend_jax.agents.ddpg.sweep import _write_tables, parse_grid

EXTRA_HINT = "pip install 'attend_jax[ray]' (or: pip install 'ray[tune]')"


def build_trials(config: str | None, sets: Sequence[str], seeds: int, grid_items: Sequence[str]
                 ) -> list[tuple[Any, dict[str, Any]]]:
    """(config, labels) of every trial: the grid's cartesian product times seeds ``train.seed`` + 0..K-1.

    ``grid_items``: ``section.key=v1,v2`` strings; any config key may be gridded (values are applied as
    ``--set`` overrides after ``sets``, so they are validated like them: ConfigError naming the key)."""
    from attend_jax.config import load_config

    if seeds < 1:
        raise TrainError(f"--seeds must be >= 1, got {seeds}")
    labels_grid = parse_grid(grid_items)  # values read as YAML, for the table
    raw = {item.split("=", 1)[0].strip(): [v.strip() for v in item.split("=", 1)[1].split(",") if v.strip()]
           for item in grid_items}
    keys = list(labels_grid)
    base_seed = load_config(config, sets).train.seed
    trials = []
    for combo in itertools.product(*(range(len(raw[k])) for k in keys)):
        for s in range(seeds):
            over = [f"{k}={raw[k][j]}" for k, j in zip(keys, combo, strict=True)]
            cfg = load_config(config, [*sets, *over, f"train.seed={base_seed + s}"])
            labels = {"seed": base_seed + s, **{k: labels_grid[k][j] for k, j in zip(keys, combo, strict=True)}}
            trials.append((cfg, labels))
    return trials


def _trial(space: dict[str, Any], configs: list[Any], out: str, cwd: str, env_factory: Callable | None) -> None:
    """One Tune trial: ``train`` the config ``configs[space["trial"]]`` and report its summary."""
    from ray import tune

    from attend_jax.agents.ddpg.train import train

    os.chdir(cwd)  # Tune starts a trial in its own folder; relative world paths mean the driver's directory
    i = int(space["trial"])
    run_dir = Path(out) / "trials" / f"{i:03d}"
    summary = train(configs[i], run_dir, env_factory=env_factory, progress=False)
    tune.report(_metrics(summary, run_dir / "log.jsonl"))


def _metrics(summary: dict[str, Any], log: Path) -> dict[str, Any]:
    """The table's columns of one finished run: final eval, last logged losses, steps and throughput."""
    import json

    row: dict[str, Any] = {f"eval/{k}": v for k, v in summary["eval"].items() if isinstance(v, int | float)}
    losses = [r for r in (json.loads(x) for x in log.read_text().splitlines()) if "loss/critic_loss" in r]
    if losses:
        row.update({k: losses[-1][k] for k in ("loss/critic_loss", "loss/actor_loss", "loss/q_mean")
                    if k in losses[-1]})
    row.update(env_steps=summary["env_steps"], updates=summary["updates"],
               env_steps_per_s=summary["env_steps_per_s"], wall_s=summary["wall_s"])
    return row


def ray_sweep(config: str | None, sets: Sequence[str], seeds: int, grid_items: Sequence[str], out_dir: str | Path,
              cpus_per_trial: float = 1.0, gpus_per_trial: float = 0.0, address: str | None = None,
              env_factory: Callable | None = None) -> list[dict[str, Any]]:
    """Run every trial of :func:`build_trials` on Ray Tune; write and return the results table rows.

    ``cpus_per_trial`` / ``gpus_per_trial``: what each trial holds (Ray runs as many at once as fit; a
    trial with GPUs sees only its own through ``CUDA_VISIBLE_DEVICES``).  ``address``: a running cluster
    (``ray start --head`` prints it; default ``$RAY_ADDRESS``, else a new local cluster).  A Ray connection
    the caller opened is used as it is and left open.  ``env_factory``: as in :func:`.train.train` (it
    must pickle).  TrainError when ray is not installed."""
    try:
        import ray
        from ray import tune
    except ImportError:
        raise TrainError(f"--backend ray: ray[tune] is not installed; {EXTRA_HINT}") from None

    trials = build_trials(config, sets, seeds, grid_items)
    out = Path(out_dir).absolute()
    out.mkdir(parents=True, exist_ok=True)
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    t0 = time.perf_counter()
    try:
        fn = tune.with_parameters(_trial, configs=[c for c, _ in trials], out=str(out), cwd=os.getcwd(),
                                  env_factory=env_factory)
        tuner = tune.Tuner(
            tune.with_resources(fn, {"cpu": cpus_per_trial, "gpu": gpus_per_trial}),
            param_space={"trial": tune.grid_search(list(range(len(trials))))},
            tune_config=tune.TuneConfig(reuse_actors=False),
            run_config=tune.RunConfig(name="ray", storage_path=str(out), verbose=0),  # records in OUT/ray
        )
        results = tuner.fit()
    finally:
        if started:
            ray.shutdown()
    by_trial = {int(r.config["trial"]): r for r in results}
    rows = []
    for i, (_, labels) in enumerate(trials):
        r = by_trial.get(i)
        err = "" if r is not None and r.error is None else str(getattr(r, "error", "not run")).strip()
        rows.append({"run": i, **labels, **((r.metrics or {}) if r is not None and not err else {}),
                     "error": err.splitlines()[-1][:200] if err else ""})
    cols = list(dict.fromkeys(k for row in rows for k in row if not _tune_key(k)))
    rows = [{c: row.get(c, "") for c in cols} for row in rows]
    _write_tables(out, rows, {"backend": "ray", "trials": len(rows), "wall_s": time.perf_counter() - t0})
    return rows


def _tune_key(k: str) -> bool:
    """Columns Tune adds to every report (ids, timestamps, host names): not part of the table."""
    return k in {"timestamp", "checkpoint_dir_name", "done", "training_iteration", "trial_id", "date",
                 "time_this_iter_s", "time_total_s", "pid", "hostname", "node_ip", "config",
                 "time_since_restore", "iterations_since_restore", "experiment_tag"}
