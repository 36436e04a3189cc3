"""DDPG training loop: thousands of vmapped envs, jitted chunks, host-side logging / eval / checkpoints.

One chunk = ``steps_per_chunk`` vmapped env steps (actor + per-env, per-dimension OU noise, replay insert)
followed by ``n_updates = round(steps_per_chunk * updates_per_step)`` gradient updates (skipped until
``learning_starts`` transitions are stored).  Between chunks the host logs, evaluates and checkpoints.

``train.loop`` picks how a chunk runs: ``"scan"`` is one jitted program (``lax.scan`` over env steps, then
over updates); ``"host"`` calls a jitted env step and a jitted update from Python.  Both donate the whole
:class:`TrainState` (the replay buffer included), otherwise every call copies the buffer; inside the
update scan the buffer is a loop constant, not carry.  Measured on this 2-core CPU at N = 50, batch 256
(``scripts/bench_learner.py --compare-loops``): with the default ``conv_small`` (pool + patch matmul) the
scan ran 1.25-2x faster than host-driven steps (19.1k against 9.8k samples/s in the final run), while the
XLA-convolution nets got ~4x slower inside ``lax.scan`` (conv_strided: 1.1k scan against 3.9k host).  So
``"scan"`` is the default and ``"host"`` remains for XLA-conv architectures.

Output directory: ``config.yaml``, ``log.jsonl``, ``tb/`` (TensorBoard), ``checkpoints/`` (orbax, the whole
TrainState: networks, targets, optimiser states, OU noise, env states, replay, RNG, counters),
``policy.npz`` + ``policy.json`` (see :mod:`attend_jax.policy_io.format`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from attend_jax.agents.ddpg import losses, replay
from attend_jax.agents.networks import Actor, Critic, NetSpec, get_spec
from attend_jax.eval import rollout as ev

TRACE_COUNTS: dict[str, int] = {}
"""Number of times each jitted body was traced in this process (the retrace guard in tests reads it)."""


def _traced(name: str) -> None:
    TRACE_COUNTS[name] = TRACE_COUNTS.get(name, 0) + 1


class TrainError(ValueError):
    """An expected, user-facing training error; the message is one line."""


@flax.struct.dataclass
class TrainState:
    nets: losses.Nets  # actor/critic params, targets, Adam states
    hparams: losses.HParams  # traced hyperparameters (() float32 each)
    env_params: Any  # the env's traced params pytree
    env_state: Any  # (E, ...) env states
    obs: jax.Array  # (E, *obs_shape) float32, current observations
    noise: jax.Array  # (E, A) float32, OU noise state
    ep_return: jax.Array  # (E,) float32, return of the running episodes
    buffer: replay.Replay  # device replay ring
    rng: jax.Array  # (2,) uint32 PRNG key
    steps: jax.Array  # () int32, vmapped env steps taken (env steps = steps * E)
    updates: jax.Array  # () int32, gradient updates taken


@dataclass(frozen=True)
class Learner:
    """Static machinery for one config: env, networks and the pure step functions (not jitted)."""

    cfg: Any
    env: Any
    spec: NetSpec
    actor: Actor
    critic: Critic
    rows: int  # replay rows per env slot
    n_updates: int  # gradient updates per chunk
    obs_kind: str

    # ---------------------------------------------------------------- init
    def init(self, key: jax.Array, env_params: Any, hparams: losses.HParams) -> TrainState:
        tc = self.cfg.train
        k_actor, k_critic, k_reset, k_run = jax.random.split(key, 4)
        obs1 = jnp.zeros((1, *self.env.observation_shape), jnp.float32)
        a1 = jnp.zeros((1, self.env.action_size), jnp.float32)
        actor_p = self.actor.init(k_actor, obs1)
        if tc.twin_critics:
            critic_p = jax.vmap(lambda k: self.critic.init(k, obs1, a1))(jax.random.split(k_critic, 2))
        else:
            critic_p = self.critic.init(k_critic, obs1, a1)
        copy = lambda t: jax.tree.map(jnp.array, t)  # noqa: E731 - distinct buffers for donation
        nets = losses.Nets(
            actor=actor_p,
            critic=critic_p,
            actor_target=copy(actor_p),
            critic_target=copy(critic_p),
            actor_opt=losses.ADAM.init(actor_p),
            critic_opt=losses.ADAM.init(critic_p),
        )
        e = tc.n_envs
        obs, env_state = jax.vmap(self.env.reset, in_axes=(0, None))(env_keys(k_reset, e), env_params)
        return TrainState(
            nets=nets,
            hparams=hparams,
            env_params=env_params,
            env_state=env_state,
            obs=obs.astype(jnp.float32),
            noise=jnp.zeros((e, self.env.action_size), jnp.float32),
            ep_return=jnp.zeros((e,), jnp.float32),
            buffer=replay.init(self.rows, obs, self.obs_kind, self.env.action_size),
            rng=k_run,
            steps=jnp.int32(0),
            updates=jnp.int32(0),
        )

    # ---------------------------------------------------------------- one vmapped env step
    def collect(self, ts: TrainState) -> tuple[TrainState, dict[str, jax.Array]]:
        """One env step in every env with actor + OU noise; stats are sums over episodes that ended."""
        _traced("collect")
        hp = ts.hparams
        rng, k_noise, k_env = jax.random.split(ts.rng, 3)
        e, a_dim = ts.noise.shape
        # Ornstein-Uhlenbeck with dt = 1 step, independent per env and per action dimension.
        noise = ts.noise - hp.ou_theta * ts.noise + hp.ou_sigma * jax.random.normal(k_noise, (e, a_dim))
        mean = self.actor.apply(ts.nets.actor, ts.obs)
        tc = self.cfg.train
        expert = getattr(self.env, "expert_action", None)
        label = None
        if expert is not None and (tc.expert_steps > 0 or tc.expert_labels):
            a_exp = jax.vmap(lambda s, p: expert(s, p, tc.expert), in_axes=(0, None))(ts.env_state, ts.env_params)
            # demonstration warm-up: the env's non-learned expert (plus the same OU noise) drives the first
            # expert_steps env steps, so the replay starts with transitions that attend the target
            mean = jnp.where(ts.steps * e < tc.expert_steps, a_exp, mean)
            # DAgger-style labels: what the expert would do here, also in states the actor drove into
            label = a_exp if tc.expert_labels else None
        action = jnp.clip(mean + noise, -1.0, 1.0)
        # the real env's step_batch resets only the envs that are done (vmap(step) resets every env)
        batch_step = getattr(self.env, "step_batch", None) or jax.vmap(self.env.step, in_axes=(0, 0, 0, None))
        obs, env_state, reward, term, trunc, info = batch_step(env_keys(k_env, e), ts.env_state, action,
                                                               ts.env_params)
        done = term | trunc
        next_obs = jnp.where(
            done.reshape((e,) + (1,) * (obs.ndim - 1)), info["final_observation"], obs
        )  # the transition's s' is the pre-reset observation
        buffer = replay.add(ts.buffer, action, reward, term, done, next_obs, obs, self.obs_kind, label)
        ep_ret = ts.ep_return + reward
        donef = done.astype(jnp.float32)
        stats = {
            "episodes": jnp.sum(donef),
            "return_sum": jnp.sum(donef * ep_ret),
            **{f"{o}_count": jnp.sum((done & info[o]).astype(jnp.float32)) for o in ev.OUTCOMES},
        }
        ts = ts.replace(
            env_state=env_state,
            obs=obs.astype(jnp.float32),
            noise=jnp.where(done[:, None], 0.0, noise),
            ep_return=jnp.where(done, 0.0, ep_ret),
            buffer=buffer,
            rng=rng,
            steps=ts.steps + 1,
        )
        return ts, stats

    # ---------------------------------------------------------------- one gradient update
    def update(self, ts: TrainState) -> tuple[TrainState, dict[str, jax.Array]]:
        _traced("update")
        (nets, rng, updates), metrics = self._update_carry(
            (ts.nets, ts.rng, ts.updates), ts.hparams, ts.buffer
        )
        return ts.replace(nets=nets, rng=rng, updates=updates), metrics

    def _update_carry(self, carry: tuple, hp: losses.HParams, buffer: replay.Replay) -> tuple[tuple, dict]:
        _traced("update_step")
        nets, rng, updates = carry
        rng, k_sample, k_upd = jax.random.split(rng, 3)
        batch = replay.sample(buffer, k_sample, self.cfg.train.batch_size, self.obs_kind)
        nets, metrics = self._update_fn(nets, hp, batch, k_upd, updates)
        return (nets, rng, updates + 1), metrics

    @property
    def _update_fn(self) -> Callable:
        tc = self.cfg.train
        return losses.make_update(self.actor.apply, self.critic.apply, tc.twin_critics, tc.policy_delay)

    # ---------------------------------------------------------------- a chunk as lax.scan programs
    def collect_chunk(self, ts: TrainState) -> tuple[TrainState, dict[str, jax.Array]]:
        """``steps_per_chunk`` env steps in one lax.scan; stats summed over the chunk."""
        _traced("collect_chunk")
        ts, stats = jax.lax.scan(
            lambda s, _: self.collect(s), ts, None, length=self.cfg.train.steps_per_chunk
        )
        return ts, {k: jnp.sum(v) for k, v in stats.items()}

    def update_chunk(self, ts: TrainState) -> tuple[TrainState, dict[str, jax.Array]]:
        """``n_updates`` gradient updates in one lax.scan; metrics averaged, plus ``finite`` () bool.

        Only (nets, rng, counter) are the scan carry; the replay buffer is a loop constant, so XLA never
        has to carry (and possibly copy) hundreds of MB through the loop."""
        _traced("update_chunk")
        carry, m = jax.lax.scan(
            lambda c, _: self._update_carry(c, ts.hparams, ts.buffer),
            (ts.nets, ts.rng, ts.updates),
            None,
            length=self.n_updates,
        )
        nets, rng, updates = carry
        out = {k: jnp.mean(v) for k, v in m.items()}
        out["finite"] = params_finite(nets)
        return ts.replace(nets=nets, rng=rng, updates=updates), out

    # ---------------------------------------------------------------- evaluation
    def evaluate(self, eval_env: Any, eval_params: Any, actor_params: Any, n_trials: int) -> dict[str, Any]:
        _traced("evaluate")
        return ev.rollout_cases(
            eval_env,
            eval_params,
            self.actor.apply,
            actor_params,
            ev.training_case_ids(self.cfg, n_trials),
            ev.episode_step_limit(eval_env, self.cfg),
        )


def env_keys(key: jax.Array, n: int) -> jax.Array:
    """(n,) typed PRNG keys for the envs, split from a raw (2,) uint32 key.

    The TrainState keeps raw uint32 keys (plain arrays that orbax saves as is); envs get typed keys
    (``jax.random.key``-style), the form the real env is written for."""
    return jax.random.wrap_key_data(jax.random.split(key, n))


def params_finite(nets: losses.Nets) -> jax.Array:
    """() bool: every network parameter and optimiser moment is finite."""
    leaves = [x for x in jax.tree.leaves(nets) if jnp.issubdtype(x.dtype, jnp.floating)]
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves]))


def check_expert(kind: str, key: str) -> None:
    """Raise :class:`TrainError` naming ``key`` unless ``kind`` is one of the env's expert kinds."""
    from attend_jax.control.geometric import EXPERT_KINDS

    if kind not in EXPERT_KINDS:
        raise TrainError(f"{key}: unknown {kind!r} ({' | '.join(EXPERT_KINDS)})")


def make_learner(cfg: Any, env: Any, n_runs: int = 1) -> Learner:
    """Validate the train config against the env and size the replay (``buffer_bytes`` / ``n_runs``)."""
    tc = cfg.train
    try:
        spec = get_spec(tc.network, tuple(env.observation_shape))
    except ValueError as e:
        raise TrainError(str(e)) from None
    if tc.n_envs < 1 or tc.batch_size < 1 or tc.steps_per_chunk < 1:
        raise TrainError("train.n_envs, train.batch_size and train.steps_per_chunk must be >= 1")
    if tc.policy_delay < 1:
        raise TrainError(f"train.policy_delay must be >= 1, got {tc.policy_delay}")
    check_expert(tc.expert, "train.expert")
    if tc.expert_labels and tc.bc_alpha <= 0:
        raise TrainError("train.expert_labels needs train.bc_alpha > 0 (the labels only enter the BC term)")
    if (tc.expert_labels or tc.expert_steps > 0) and getattr(env, "expert_action", None) is None:
        raise TrainError("train.expert_steps / train.expert_labels: this env has no expert_action")
    if tc.updates_per_step < 0:
        raise TrainError(f"train.updates_per_step must be >= 0, got {tc.updates_per_step}")
    kind = env.obs_kind
    shape = tuple(env.observation_shape)
    rows = replay.rows_per_env(tc.buffer_bytes // n_runs, tc.n_envs, shape, kind, env.action_size)
    rb = replay.row_bytes(shape, kind, env.action_size)
    if rows < 3 or rows * tc.n_envs < tc.batch_size:
        need = max(3 * tc.n_envs, tc.batch_size) * rb * n_runs
        raise TrainError(
            f"train.buffer_bytes={tc.buffer_bytes} is too small: {tc.n_envs} envs x {rb} B/row need at least {need} B"
            f" (3 rows per env and one batch of {tc.batch_size}{f', for {n_runs} runs' if n_runs > 1 else ''})"
        )
    if tc.learning_starts > rows * tc.n_envs:
        raise TrainError(
            f"train.learning_starts={tc.learning_starts} exceeds the replay capacity of {rows * tc.n_envs} transitions"
        )
    return Learner(
        cfg=cfg,
        env=env,
        spec=spec,
        actor=Actor(spec, env.action_size),
        critic=Critic(spec),
        rows=rows,
        n_updates=int(round(tc.steps_per_chunk * tc.updates_per_step)),
        obs_kind=kind,
    )


def make_chunk_runner(learner: Learner, vmapped: bool = False) -> Callable[[TrainState, bool], tuple]:
    """``run(ts, do_update) -> (ts, metrics)`` for one chunk, following ``train.loop``; donates ``ts``.

    ``"scan"``: the chunk's env steps are one jitted lax.scan and its updates another (two programs,
    so the collection is compiled once whether or not updates run).  ``"host"``: Python loops over a
    jitted single env step and a jitted single update.  ``vmapped``: ``ts`` has a leading run axis
    (sweeps) and metrics come back per run.
    """
    tc = learner.cfg.train
    vm = jax.vmap if vmapped else (lambda f: f)
    finite = jax.jit(vm(lambda ts: params_finite(ts.nets)))
    if tc.loop == "scan":
        collect_chunk = jax.jit(vm(learner.collect_chunk), donate_argnums=0)
        update_chunk = jax.jit(vm(learner.update_chunk), donate_argnums=0)

        def run_scan(ts: TrainState, do_update: bool) -> tuple[TrainState, dict[str, jax.Array]]:
            ts, out = collect_chunk(ts)
            if do_update and learner.n_updates > 0:
                ts, m = update_chunk(ts)
                return ts, {**out, **m}
            return ts, {**out, "finite": finite(ts)}

        return run_scan

    collect = jax.jit(vm(learner.collect), donate_argnums=0)
    update = jax.jit(vm(learner.update), donate_argnums=0)

    def run(ts: TrainState, do_update: bool) -> tuple[TrainState, dict[str, jax.Array]]:
        stats = []
        for _ in range(tc.steps_per_chunk):
            ts, s = collect(ts)
            stats.append(s)
        out = {k: jnp.sum(jnp.stack([s[k] for s in stats]), axis=0) for k in stats[0]}
        if do_update and learner.n_updates > 0:
            ms = []
            for _ in range(learner.n_updates):
                ts, m = update(ts)
                ms.append(m)
            out.update({k: jnp.mean(jnp.stack([m[k] for m in ms]), axis=0) for k in ms[0]})
        out["finite"] = finite(ts)
        return ts, out

    return run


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


def _default_factory() -> Callable:
    from attend_jax.env.env import make_env  # lazy: the real env module may not exist yet

    return make_env


def _config_diff(a: dict, b: dict, prefix: str = "") -> list[str]:
    keys = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            keys += _config_diff(va, vb, f"{prefix}{k}.")
        elif va != vb:
            keys.append(f"{prefix}{k}")
    return keys


def _checkpoint_manager(ckpt_dir: Path, keep: int) -> Any:
    import orbax.checkpoint as ocp

    return ocp.CheckpointManager(
        ckpt_dir.absolute(), options=ocp.CheckpointManagerOptions(max_to_keep=max(1, keep), create=True)
    )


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

    TRACE_COUNTS.clear()
    out = Path(out_dir)
    ckpt_dir = out / "checkpoints"
    tc = cfg.train
    factory = env_factory or _default_factory()
    env, env_params = factory(cfg)
    eval_env, eval_params = factory(ev.eval_config(cfg), world=cfg.env.test_world)
    learner = make_learner(cfg, env)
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
    save_config(cfg, out / "config.yaml")

    init, run_chunk, eval_fn = _programs(cfg, learner, eval_env)
    hparams = losses.hparams_from_config(tc)
    mgr = _checkpoint_manager(ckpt_dir, tc.keep_checkpoints)
    if resume:
        abstract = jax.eval_shape(init, jax.random.PRNGKey(tc.seed), env_params, hparams)
        ts = _restore(mgr, mgr.latest_step(), abstract, ckpt_dir)
    else:
        ts = init(jax.random.PRNGKey(tc.seed), env_params, hparams)
        if tc.init_actor:
            ts = _with_initial_actor(ts, tc.init_actor, env, tc.network)

    e = tc.n_envs
    chunk_steps = tc.steps_per_chunk * e
    env_steps = int(ts.steps) * e
    chunk_idx = int(ts.steps) // tc.steps_per_chunk
    last_good = mgr.latest_step()

    from tensorboardX import SummaryWriter
    from tqdm import tqdm

    writer = SummaryWriter(str(out / "tb"))
    log_f = (out / "log.jsonl").open("a")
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


def _with_initial_actor(ts: TrainState, policy_dir: str, env: Any, network: str) -> TrainState:
    """``ts`` with the actor, its target and a fresh actor optimiser state from an exported policy."""
    from attend_jax.policy_io.format import load_policy
    from attend_jax.policy_io.load import unflatten

    p = Path(policy_dir)
    if not (p / "policy.json").is_file():
        raise TrainError(f"train.init_actor: {p} has no policy.json")
    meta, arrays = load_policy(p)
    if meta.get("network") != network or tuple(meta["input"]["shape"]) != tuple(env.observation_shape):
        raise TrainError(f"train.init_actor: {p} is a {meta.get('network')} actor for input "
                         f"{tuple(meta['input']['shape'])}, this run needs {network} for {tuple(env.observation_shape)}")
    loaded = unflatten(arrays)
    if jax.tree.structure(loaded) != jax.tree.structure(ts.nets.actor) or any(
            a.shape != b.shape for a, b in zip(jax.tree.leaves(loaded), jax.tree.leaves(ts.nets.actor), strict=True)):
        raise TrainError(f"train.init_actor: {p}/policy.npz does not match the actor's parameter shapes")
    actor = jax.tree.map(lambda a: jnp.asarray(a, jnp.float32), loaded)
    nets = ts.nets.replace(actor=actor, actor_target=jax.tree.map(jnp.array, actor),
                           actor_opt=losses.ADAM.init(actor))
    return ts.replace(nets=nets)


def load_checkpoint(
    cfg: Any, out_dir: str | Path, env_factory: Callable | None = None, step: int | None = None
) -> TrainState:
    """Restore the TrainState saved at ``step`` (default: the newest) in ``out_dir/checkpoints``."""

    ckpt_dir = Path(out_dir) / "checkpoints"
    if not ckpt_dir.is_dir():
        raise TrainError(f"no checkpoint in {ckpt_dir}")
    env, env_params = (env_factory or _default_factory())(cfg)
    learner = make_learner(cfg, env)
    abstract = jax.eval_shape(
        lambda k, p, h: learner.init(k, p, h),
        jax.random.PRNGKey(cfg.train.seed),
        env_params,
        losses.hparams_from_config(cfg.train),
    )
    mgr = _checkpoint_manager(ckpt_dir, cfg.train.keep_checkpoints)
    step = mgr.latest_step() if step is None else step
    if step is None:
        raise TrainError(f"no checkpoint in {ckpt_dir}")
    ts = _restore(mgr, step, abstract, ckpt_dir)
    mgr.close()
    return ts


def _restore(mgr: Any, step: int, abstract: Any, ckpt_dir: Path) -> TrainState:
    """``mgr.restore`` into ``abstract``; a checkpoint whose tree differs from this version's TrainState (one
    written before a state or params field was added) is a one-line TrainError naming the first difference."""
    import orbax.checkpoint as ocp

    try:
        return mgr.restore(step, args=ocp.args.StandardRestore(abstract))
    except ValueError as e:
        first = str(e).split(". Expected")[0].splitlines()[0]
        raise TrainError(f"{ckpt_dir}/{step}: does not fit this version's training state ({first[:200]}); "
                         "resume or inspect it with the version that wrote it") from None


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


def state_to_numpy(ts: TrainState) -> Any:
    """Host copy of a TrainState (for comparisons in tests and tools)."""
    return jax.tree.map(np.asarray, jax.device_get(ts))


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
