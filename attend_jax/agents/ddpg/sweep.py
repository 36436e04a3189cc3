"""Seeds x hyperparameter grids trained as ONE vmapped program, with a results table.

Every run of a sweep shares the static config (shapes, network, loop, counts); what differs is traced:
the seed (init and env keys), the ``train`` floats of :class:`losses.HParams`, and float fields of other
sections, which land in the env's traced params pytree (``make_env`` is called per run and the params are
stacked; runs whose env or params structure differ are refused with a one-line error).  The replay
budget ``train.buffer_bytes`` is split evenly across runs, so the whole sweep stays within it.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import time
import typing
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from attend_jax import parallel
from attend_jax.agents.ddpg import losses, sharding
from attend_jax.agents.ddpg.learner import TrainError, _default_factory, make_chunk_runner, make_learner
from attend_jax.eval import rollout as ev

STATIC_FLOAT_TRAIN = ("updates_per_step",)  # train floats that set program structure, not traced


def parse_grid(items: Sequence[str]) -> dict[str, list[Any]]:
    """``["train.actor_lr=1.0e-4,3.0e-4", ...]`` -> {"train.actor_lr": [1e-4, 3e-4]} (values read as YAML)."""
    import yaml

    grid: dict[str, list[Any]] = {}
    for item in items:
        if "=" not in item:
            raise TrainError(f"--grid {item!r}: expected section.key=v1,v2")
        key, raw = item.split("=", 1)
        vals = [yaml.safe_load(v) for v in raw.split(",") if v.strip()]
        if "." not in key or not vals:
            raise TrainError(f"--grid {item!r}: expected section.key=v1,v2")
        grid[key.strip()] = vals
    return grid


def _check_traced(cfg: Any, key: str) -> None:
    section, _, field = key.partition(".")
    sec = getattr(cfg, section, None)
    if sec is None or field not in {f.name for f in dataclasses.fields(sec)}:
        raise TrainError(f"--grid {key}: unknown config key")
    tp = typing.get_type_hints(type(sec))[field]
    if section == "train":
        if field not in losses.HPARAM_FIELDS:
            raise TrainError(
                f"--grid {key}: not a traced hyperparameter (traced: {', '.join(losses.HPARAM_FIELDS)});"
                " run it as separate sweeps"
            )
    elif tp is not float:
        raise TrainError(f"--grid {key}: only float fields are traced; {key} sets shapes or structure")


def build_runs(cfg: Any, seeds: int, grid: dict[str, list[Any]]) -> list[tuple[Any, dict[str, Any]]]:
    """All (config, labels) of the sweep: the grid's cartesian product times seeds 0..K-1 (offset by train.seed)."""
    for key in grid:
        _check_traced(cfg, key)
    runs = []
    keys = list(grid)
    for combo in itertools.product(*(grid[k] for k in keys)):
        for s in range(seeds):
            c = cfg
            for k, v in zip(keys, combo, strict=True):
                section, _, field = k.partition(".")
                try:
                    val = float(v)
                except (TypeError, ValueError):
                    raise TrainError(f"--grid {k}: {v!r} is not a number") from None
                c = dataclasses.replace(
                    c, **{section: dataclasses.replace(getattr(c, section), **{field: val})}
                )
            c = dataclasses.replace(c, train=dataclasses.replace(c.train, seed=cfg.train.seed + s))
            runs.append((c, {"seed": cfg.train.seed + s, **dict(zip(keys, combo, strict=True))}))
    return runs


def _stack(trees: list[Any], what: str) -> Any:
    s0 = jax.tree.structure(trees[0])
    shapes0 = [np.shape(x) for x in jax.tree.leaves(trees[0])]
    for t in trees[1:]:
        if jax.tree.structure(t) != s0 or [np.shape(x) for x in jax.tree.leaves(t)] != shapes0:
            raise TrainError(
                f"sweep: the runs' {what} differ in structure or shapes; sweep those keys separately"
            )
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *trees)


def sweep(
    cfg: Any,
    seeds: int,
    grid: dict[str, list[Any]],
    out_dir: str | Path,
    env_factory: Callable | None = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Train all runs vmapped for ``cfg.train.total_env_steps`` env steps each; write ``results.csv``,
    ``results.json`` and ``results.md`` into ``out_dir``; return one row dict per run (labels + final
    deterministic eval on the test world + the last chunk's train metrics)."""
    from tqdm import tqdm

    parallel.initialize_distributed()  # multi-host from $ATTEND_JAX_COORDINATOR etc.; no-op when unset
    if seeds < 1:
        raise TrainError(f"--seeds must be >= 1, got {seeds}")
    runs = build_runs(cfg, seeds, grid)
    n = len(runs)
    factory = env_factory or _default_factory()
    envs = [factory(c) for c, _ in runs]
    eval_envs = [factory(ev.eval_config(c), world=c.env.test_world) for c, _ in runs]
    env, eval_env = envs[0][0], eval_envs[0][0]
    learner = make_learner(cfg, env, n_runs=n)
    env_params = _stack([p for _, p in envs], "env params")
    eval_params = _stack([p for _, p in eval_envs], "test-world env params")
    hparams = _stack([losses.hparams_from_config(c.train) for c, _ in runs], "hyperparameters")
    keys = jnp.stack([jax.random.PRNGKey(c.train.seed) for c, _ in runs])
    ts = jax.jit(jax.vmap(learner.init))(keys, env_params, hparams)
    ts = sharding.shard_sweep_state(ts, n, cfg.train.n_envs)  # runs (or envs) over the devices; 1 device: no-op
    run_chunk = make_chunk_runner(learner, vmapped=True)
    trials = max(cfg.eval.train_trials, 1)
    eval_fn = jax.jit(jax.vmap(lambda a, p: learner.evaluate(eval_env, p, a, trials)))

    tc = cfg.train
    chunk_steps = tc.steps_per_chunk * tc.n_envs
    env_steps = 0
    last: dict[str, np.ndarray] = {}
    t0 = time.perf_counter()
    bar = tqdm(total=tc.total_env_steps, disable=not progress, unit="step", desc=f"sweep x{n}")
    while env_steps < tc.total_env_steps:
        ts, m = run_chunk(ts, env_steps >= tc.learning_starts)
        m = jax.device_get(parallel.host_local(m))
        env_steps += chunk_steps
        bar.update(chunk_steps)
        last = {k: np.asarray(v) for k, v in m.items()}
    bar.close()
    wall = time.perf_counter() - t0
    per_case = jax.device_get(parallel.host_local(eval_fn(ts.nets.actor, eval_params)))
    rows = []
    for i, (_, labels) in enumerate(runs):
        one = jax.tree.map(lambda x, i=i: x[i], per_case)
        row = {"run": i, **labels, **{f"eval/{k}": v for k, v in ev.summarise(one).items()}}
        row["finite"] = bool(last["finite"][i])
        for k in ("critic_loss", "actor_loss", "q_mean"):
            if k in last:
                row[f"loss/{k}"] = float(last[k][i])
        rows.append(row)
    if parallel.is_primary():  # several processes: process 0 writes the tables
        _write_tables(Path(out_dir), rows, {"env_steps": env_steps, "runs": n, "wall_s": wall})
    return rows


def _write_tables(out: Path, rows: list[dict[str, Any]], meta: dict[str, Any]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    cols = list(rows[0])
    with (out / "results.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    (out / "results.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    (out / "results.md").write_text(format_table(rows))


def format_table(rows: list[dict[str, Any]]) -> str:
    """Markdown table of the rows (floats with 4 significant digits)."""
    cols = list(rows[0])
    fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)  # noqa: E731
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(r[c]) for c in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n"
