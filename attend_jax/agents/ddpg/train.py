"""DDPG training loop: thousands of vmapped envs, jitted chunks (:mod:`.learner`), host-side logging / eval /
checkpoints (:mod:`.checkpoint`).

Output directory: ``config.yaml``, ``log.jsonl``, ``tb/`` (TensorBoard), ``checkpoints/`` (orbax, the whole
TrainState: networks, targets, optimiser states, OU noise, env states, replay, RNG, counters),
``policy.npz`` + ``policy.json`` (see :mod:`attend_jax.policy_io.format`).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax

from attend_jax import parallel
from attend_jax.agents.ddpg import losses, sharding
from attend_jax.agents.ddpg.checkpoint import (
    _checkpoint_manager,
    _config_diff,
    _restore,
    _with_initial_actor,
    load_checkpoint,
    state_to_numpy,
)
from attend_jax.agents.ddpg.learner import (
    TRACE_COUNTS,
    Learner,
    TrainError,
    TrainState,
    _default_factory,
    make_chunk_runner,
    make_learner,
    params_finite,
)
from attend_jax.eval import rollout as ev

_PROGRAMS: dict[Any, tuple] = {}
"""Jitted (init, run_chunk, eval_fn) per (config without bookkeeping fields, env, eval env): a second
``train`` call in the same process (a resume, a test) reuses the compiled programs."""

_MAX_PROGRAMS = 4
_BOOKKEEPING = (
    "total_env_steps",
    "learning_starts",
    "checkpoint_every_chunks",
    "log_every_chunks",
    "keep_checkpoints",
)  # host-side only: they do not change the compiled programs


def _programs(cfg: Any, learner: Learner, eval_env: Any) -> tuple:
    def build() -> tuple:
        init = jax.jit(learner.init)
        eval_fn = jax.jit(
            lambda actor_p, eval_p: learner.evaluate(eval_env, eval_p, actor_p, cfg.eval.train_trials)
        )
        return init, make_chunk_runner(learner), eval_fn

    import dataclasses

    key_cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, **{k: 0 for k in _BOOKKEEPING}))
    key = (key_cfg, learner.env, eval_env)
    try:
        hash(key)
    except TypeError:  # an env that is not hashable: compile afresh
        return build()
    if key not in _PROGRAMS:
        while len(_PROGRAMS) >= _MAX_PROGRAMS:  # envs hashed by identity would otherwise pile up
            _PROGRAMS.pop(next(iter(_PROGRAMS)))
        _PROGRAMS[key] = build()
    return _PROGRAMS[key]


def train(
    cfg: Any,
    out_dir: str | Path,
    resume: bool = False,
    env_factory: Callable | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Train DDPG for ``cfg.train.total_env_steps`` env steps, writing into ``out_dir``.

    env_factory(cfg, world=None) -> (env, params); defaults to ``attend_jax.env.env.make_env``.
    ``resume``: continue exactly from the newest checkpoint in ``out_dir/checkpoints`` (the saved
    ``config.yaml`` must match ``cfg`` except for ``train.total_env_steps``).
    Evaluation (``cfg.eval.train_trials`` deterministic episodes on ``cfg.env.test_world``) runs every
    ``cfg.eval.every_steps`` env steps and at the end if it never ran; ``train_trials = 0`` disables it.
    Returns a summary: env_steps, updates, wall_s, env_steps_per_s, last eval metrics, paths.
    Raises :class:`TrainError` for expected problems (bad budget, missing checkpoint, NaN).
    """
    import orbax.checkpoint as ocp
    import yaml

    from attend_jax.config import config_to_dict, save_config
    from attend_jax.policy_io.format import export_policy

    parallel.initialize_distributed()  # multi-host from $ATTEND_JAX_COORDINATOR etc.; no-op when unset
    TRACE_COUNTS.clear()
    out = Path(out_dir)
    ckpt_dir = out / "checkpoints"
    tc = cfg.train
    factory = env_factory or _default_factory()
    env, env_params = factory(cfg)
    eval_env, eval_params = factory(ev.eval_config(cfg), world=cfg.env.test_world)
    learner = make_learner(cfg, env)
    sharding.check_envs(tc.n_envs)  # the env batch must divide over the devices (one device: always)
    has_ckpt = ckpt_dir.is_dir() and any(p.name.isdigit() for p in ckpt_dir.iterdir())
    if resume and not has_ckpt:
        raise TrainError(f"--resume: no checkpoint in {ckpt_dir}")
    if not resume and has_ckpt:
        raise TrainError(
            f"{out} already holds checkpoints: pass --resume to continue or choose a new directory"
        )
    out.mkdir(parents=True, exist_ok=True)
    if resume and (out / "config.yaml").is_file():
        saved = yaml.safe_load((out / "config.yaml").read_text())
        diff = [k for k in _config_diff(saved, config_to_dict(cfg)) if k != "train.total_env_steps"]
        if diff:
            raise TrainError(f"--resume: config differs from {out / 'config.yaml'} in {', '.join(diff)}")
    primary = parallel.is_primary()  # several processes (multi-host): only process 0 writes the run's files
    if primary:
        save_config(cfg, out / "config.yaml")

    init, run_chunk, eval_fn = _programs(cfg, learner, eval_env)
    hparams = losses.hparams_from_config(tc)
    mgr = _checkpoint_manager(ckpt_dir, tc.keep_checkpoints)
    if resume:
        abstract = jax.eval_shape(init, jax.random.PRNGKey(tc.seed), env_params, hparams)
        ts = _restore(mgr, mgr.latest_step(), sharding.abstract_with_shardings(abstract, tc.n_envs), ckpt_dir)
    else:
        ts = init(jax.random.PRNGKey(tc.seed), env_params, hparams)
        if tc.init_actor:
            ts = _with_initial_actor(ts, tc.init_actor, env, tc.network)
    ts = sharding.shard_train_state(ts, tc.n_envs)  # the env batch split over the devices (no-op on one device)

    e = tc.n_envs
    chunk_steps = tc.steps_per_chunk * e
    env_steps = int(ts.steps) * e
    chunk_idx = int(ts.steps) // tc.steps_per_chunk
    last_good = mgr.latest_step()

    from tensorboardX import SummaryWriter
    from tqdm import tqdm

    writer = SummaryWriter(str(out / "tb"), write_to_disk=primary)
    log_f = (out / "log.jsonl").open("a") if primary else open(os.devnull, "w")
    bar = tqdm(
        total=tc.total_env_steps,
        initial=min(env_steps, tc.total_env_steps),
        disable=not progress,
        unit="step",
        dynamic_ncols=True,
    )
    window: dict[str, float] = {}
    last_eval: dict[str, float] = {}
    t0 = time.perf_counter()
    t_win = t0
    steps_at_start = env_steps

    def log(record: dict[str, Any]) -> None:
        log_f.write(json.dumps(record) + "\n")
        log_f.flush()
        for k, v in record.items():
            if k != "env_steps" and isinstance(v, int | float):
                writer.add_scalar(k, v, record["env_steps"])

    def save(step: int) -> None:
        mgr.save(step, args=ocp.args.StandardSave(ts))
        mgr.wait_until_finished()

    try:
        while env_steps < tc.total_env_steps:
            do_update = env_steps >= tc.learning_starts
            ts, m = run_chunk(ts, do_update)
            m = jax.device_get(m)
            if not bool(m["finite"]):
                where = (
                    f"last good checkpoint: step {last_good} in {ckpt_dir}"
                    if last_good is not None
                    else "no checkpoint was saved"
                )
                raise TrainError(
                    f"non-finite network parameters after env step {env_steps + chunk_steps}; stopped ({where})"
                )
            prev = env_steps
            env_steps += chunk_steps
            chunk_idx += 1
            for k, v in m.items():
                if k != "finite":
                    window[k] = window.get(k, 0.0) + float(v)
            window["chunks"] = window.get("chunks", 0.0) + 1
            window["update_chunks"] = window.get("update_chunks", 0.0) + float(do_update)
            bar.update(chunk_steps)
            if (
                cfg.eval.train_trials > 0
                and cfg.eval.every_steps > 0
                and env_steps // cfg.eval.every_steps > prev // cfg.eval.every_steps
            ):
                last_eval = ev.summarise(jax.device_get(eval_fn(ts.nets.actor, eval_params)))
                log({"env_steps": env_steps, **{f"eval/{k}": v for k, v in last_eval.items()}})
            if chunk_idx % tc.log_every_chunks == 0 or env_steps >= tc.total_env_steps:
                now = time.perf_counter()
                rec = _window_record(
                    window, env_steps, int(ts.updates), (window["chunks"] * chunk_steps) / (now - t_win)
                )
                log(rec)
                bar.set_postfix(
                    {
                        "sps": f"{rec['env_steps_per_s']:.0f}",
                        "ret": f"{rec.get('train/return', float('nan')):.2f}",
                        "succ": f"{rec.get('train/success_rate', float('nan')):.2f}",
                    }
                )
                window, t_win = {}, now
            if chunk_idx % tc.checkpoint_every_chunks == 0 or env_steps >= tc.total_env_steps:
                save(env_steps)
                last_good = env_steps
    finally:
        bar.close()
        log_f.close()
        writer.close()
    if mgr.latest_step() != env_steps:
        save(env_steps)
    mgr.close()
    if not last_eval and cfg.eval.train_trials > 0:
        last_eval = ev.summarise(jax.device_get(eval_fn(ts.nets.actor, eval_params)))
    wall = time.perf_counter() - t0
    if primary:
        export_policy(
            out, learner.spec, jax.device_get(ts.nets.actor), cfg, tuple(env.observation_shape), env.obs_kind
        )
    return {
        "env_steps": env_steps,
        "updates": int(ts.updates),
        "wall_s": wall,
        "env_steps_per_s": (env_steps - steps_at_start) / max(wall, 1e-9),
        "eval": last_eval,
        "out_dir": str(out),
        "policy": str(out / "policy.npz"),
        "replay_rows_per_env": learner.rows,
    }


def _window_record(w: dict[str, float], env_steps: int, updates: int, sps: float) -> dict[str, Any]:
    rec: dict[str, Any] = {"env_steps": env_steps, "updates": updates, "env_steps_per_s": sps}
    if w.get("episodes", 0) > 0:
        rec["train/return"] = w["return_sum"] / w["episodes"]
        for o in ev.OUTCOMES:
            rec[f"train/{o}_rate"] = w[f"{o}_count"] / w["episodes"]
    rec["train/episodes"] = w.get("episodes", 0.0)
    if w.get("update_chunks", 0) > 0:
        for k in ("critic_loss", "actor_loss", "q_mean", "critic_grad_norm", "actor_grad_norm"):
            if k in w:
                rec[f"loss/{k}"] = w[k] / w["update_chunks"]
    return rec


__all__ = [
    "TRACE_COUNTS",
    "Learner",
    "TrainError",
    "TrainState",
    "load_checkpoint",
    "make_chunk_runner",
    "make_learner",
    "params_finite",
    "state_to_numpy",
    "train",
]
