"""DAgger (Ross, Gordon & Bagnell 2011): imitate a privileged non-learned attendant from the observation alone.

The teacher is the env's ``expert_action`` (``train.expert``, default here ``dwa``: :mod:`attend_jax.control.dwa`),
which sees the true people state and the map; the student is the DDPG actor network (same architecture,
same export, so ``scripts/evaluate.py`` and the numpy runtime run it unchanged) and sees only its
observation (e.g. the LDM).  Each iteration:

1. roll out ``n_envs`` training envs (the training world, auto-reset) for ``rollout_steps`` steps; at every
   step each env is driven by the teacher with probability ``beta`` and by the student otherwise
   (``beta = beta0 * beta_decay ** iteration``), and the teacher's action is recorded as the label of the
   visited observation either way: the student's own mistakes get labelled.  With ``teacher_noise`` the
   teacher's command carries a smooth (OU) noise on the steps it drives, while its label stays clean (DART);
2. add the (observation, label) pairs to an aggregated dataset (a device ring of ``dataset_size``
   observations in the replay's compact uint8 form);
3. take ``updates_per_iter`` Adam steps of the mean squared error between the student's action and the label
   on uniform minibatches of ``train.batch_size``;
4. every ``eval_every`` iterations and after the last, evaluate the deterministic student on
   ``eval.train_trials`` cases of the test world from ``eval.first_case`` (the learner's in-training
   evaluation, same cases) and keep the best student.

The result is exported as ``policy.npz`` + ``policy.json`` (``best/`` holds the best evaluated one), and
``log.jsonl`` has one line per iteration.  A DAgger student can also initialise DDPG: inside one
``scripts/train.py`` run as its imitation phase (``train.imitation``, :func:`run_dagger`), or from an exported
run (``train.init_actor``), so that the RL fine-tune starts from a policy that attends.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from attend_jax.agents.ddpg import replay
from attend_jax.agents.ddpg.config import ImitationConfig
from attend_jax.agents.ddpg.learner import TrainError, check_expert, env_keys
from attend_jax.agents.networks import Actor, NetSpec, get_spec
from attend_jax.config import save_config
from attend_jax.eval import rollout as ev
from attend_jax.policy_io.format import export_policy


@dataclass(frozen=True)
class DaggerSettings(ImitationConfig):
    """DAgger knobs for a stand-alone run (``scripts/train_dagger.py``): the fields of ``train.imitation``
    (:class:`attend_jax.agents.ddpg.config.ImitationConfig`); the rest comes from the config's ``train`` section
    (n_envs, batch_size, network, seed, expert) and ``eval.train_trials``."""

    iterations: int = 30  # a stand-alone run has iterations (train.imitation's 0 means "no phase")

    def check(self, where: str = "dagger") -> None:
        if self.iterations < 1:
            raise TrainError(f"{where} iterations must be >= 1, got {self.iterations}")
        super().check(where)


def ou_coefficients(dt: float, std: float, corr_s: float) -> tuple[float, float]:
    """The discrete OU process ``n <- (1 - theta) n + kick * N(0, 1)`` per env step of ``dt`` [s] whose
    stationary std is ``std`` and whose correlation time is ``corr_s`` [s] (lag-k autocorrelation
    ``(1 - theta) ** k``): returns ``(theta, kick)``."""
    theta = min(dt / corr_s, 1.0)
    return theta, std * math.sqrt(theta * (2.0 - theta))


def run_dagger(cfg: Any, env: Any, params: Any, eval_env: Any, eval_params: Any, s: ImitationConfig,
               on_iteration: Callable[[dict[str, Any], Any], None] | None = None,
               progress: bool = True) -> tuple[NetSpec, Any, dict[str, Any]]:
    """The DAgger loop on ``env`` (teacher ``cfg.train.expert``, label ``s.label``), evaluating the student on
    ``cfg.eval.train_trials`` cases of ``eval_env`` from ``cfg.eval.first_case`` every ``s.eval_every``
    iterations and after the last.  ``on_iteration(line, actor_params)`` sees each iteration's log line (with
    ``eval/...`` keys when it evaluated).  Returns (spec, final actor params on the host, the last line)."""
    tc = cfg.train
    check_expert(tc.expert, "train.expert")
    if getattr(env, "expert_action", None) is None or getattr(env, "step_batch", None) is None:
        raise TrainError("train.imitation: this env has no expert_action / step_batch to imitate")
    shape = tuple(env.observation_shape)
    kind = env.obs_kind
    try:
        spec = get_spec(tc.network, shape)
    except ValueError as e:
        raise TrainError(str(e)) from None
    actor = Actor(spec, env.action_size)
    e, t_roll, cap = s.n_envs or tc.n_envs, s.rollout_steps, s.dataset_size
    if e * t_roll > cap:
        raise TrainError(f"dagger dataset_size={cap} is smaller than one iteration's {e * t_roll} samples")
    opt = optax.adam(s.lr)

    key = jax.random.key(tc.seed)
    k_init, k_reset, key = jax.random.split(key, 3)
    actor_p = actor.init(k_init, jnp.zeros((1, *shape), jnp.float32))
    opt_state = opt.init(actor_p)
    obs, st = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(env_keys(jax.random.key_data(k_reset), e), params)
    data_obs = jnp.zeros((cap, *shape), replay.storage_dtype(kind))
    data_lab = jnp.zeros((cap, env.action_size), jnp.float32)

    def expert(st: Any, kind: str = tc.expert) -> jax.Array:
        return jax.vmap(lambda si: env.expert_action(si, params, kind))(st)

    theta, kick = (ou_coefficients(float(params.physics.sim.dt), s.teacher_noise, s.teacher_noise_corr_s)
                   if s.teacher_noise > 0.0 else (0.0, 0.0))

    @jax.jit
    def rollout(actor_p: Any, obs: jax.Array, st: Any, noise: jax.Array, key: jax.Array, beta: jax.Array) -> tuple:
        def body(c: tuple, k: jax.Array) -> tuple:
            obs, st, noise = c
            k_mix, k_env = jax.random.split(k)
            a_exp = expert(st)
            lab = expert(st, s.label) if s.label and s.label != tc.expert else a_exp
            a_stu = actor.apply(actor_p, obs)
            use_exp = jax.random.uniform(k_mix, (e,)) < beta
            if s.teacher_noise > 0.0:  # static; without noise the keys are those of a run before the knob
                noise = (1.0 - theta) * noise + kick * jax.random.normal(jax.random.fold_in(k, 1), noise.shape)
                a_exp = jnp.clip(a_exp + noise, -1.0, 1.0)
            act = jnp.where(use_exp[:, None], a_exp, a_stu)
            nobs, nst, _, term, trunc, info = env.step_batch(env_keys(jax.random.key_data(k_env), e), st, act,
                                                             params)
            rec = {"obs": replay.quantise(obs, kind), "label": lab, "done": term | trunc,
                   **{o: info[o] & (term | trunc) for o in ("success", "collision", "lost")}}
            return (nobs, nst, noise), rec

        (obs, st, noise), rec = jax.lax.scan(body, (obs, st, noise), jax.random.split(key, t_roll))
        return obs, st, noise, rec

    @jax.jit
    def insert(data_obs: jax.Array, data_lab: jax.Array, new_obs: jax.Array, new_lab: jax.Array,
               ptr: jax.Array) -> tuple:
        n = new_obs.shape[0]
        idx = (ptr + jnp.arange(n)) % cap
        return data_obs.at[idx].set(new_obs), data_lab.at[idx].set(new_lab)

    def loss_fn(p: Any, obs: jax.Array, lab: jax.Array) -> jax.Array:
        return jnp.mean(jnp.sum((actor.apply(p, obs) - lab) ** 2, axis=-1))

    @jax.jit
    def fit(actor_p: Any, opt_state: Any, data_obs: jax.Array, data_lab: jax.Array, count: jax.Array,
            key: jax.Array) -> tuple:
        def body(c: tuple, k: jax.Array) -> tuple:
            p, o = c
            idx = jax.random.randint(k, (tc.batch_size,), 0, count)
            obs = replay.dequantise(data_obs[idx], kind)
            loss, g = jax.value_and_grad(loss_fn)(p, obs, data_lab[idx])
            upd, o = opt.update(g, o, p)
            return (optax.apply_updates(p, upd), o), loss

        (actor_p, opt_state), losses = jax.lax.scan(body, (actor_p, opt_state),
                                                    jax.random.split(key, s.updates_per_iter))
        return actor_p, opt_state, jnp.mean(losses)

    trials = cfg.eval.train_trials
    eval_fn = jax.jit(lambda p: ev.rollout_cases(eval_env, eval_params, actor.apply, p,
                                                 ev.training_case_ids(cfg),
                                                 ev.episode_step_limit(eval_env, cfg)))
    ptr, count = 0, 0
    noise = jnp.zeros((e, env.action_size), jnp.float32)
    t0 = time.perf_counter()
    env_steps = 0
    line: dict[str, Any] = {}
    for it in range(s.iterations):
        beta = s.beta0 * s.beta_decay ** it
        key, k_roll, k_fit = jax.random.split(key, 3)
        t_a = time.perf_counter()
        obs, st, noise, rec = rollout(actor_p, obs, st, noise, k_roll, jnp.float32(beta))
        flat_obs = rec["obs"].reshape((-1, *shape))
        flat_lab = rec["label"].reshape((-1, env.action_size))
        data_obs, data_lab = insert(data_obs, data_lab, flat_obs, flat_lab, jnp.int32(ptr))
        n = flat_obs.shape[0]
        ptr, count, env_steps = (ptr + n) % cap, min(count + n, cap), env_steps + n
        t_b = time.perf_counter()
        actor_p, opt_state, loss = fit(actor_p, opt_state, data_obs, data_lab, jnp.int32(count), k_fit)
        loss = float(loss)
        t_c = time.perf_counter()
        last = it == s.iterations - 1
        do_eval = trials > 0 and s.eval_every > 0 and (last or (it + 1) % s.eval_every == 0)
        summ = ev.summarise(jax.device_get(eval_fn(actor_p))) if do_eval else {}
        t_d = time.perf_counter()
        eps = float(np.sum(np.asarray(rec["done"])))
        line = {
            "iteration": it, "beta": beta, "env_steps": env_steps, "dataset": count, "bc_loss": loss,
            "wall_s": t_d - t0, "rollout_s": t_b - t_a, "fit_s": t_c - t_b, "eval_s": t_d - t_c,
            "train/episodes": eps,
            **{f"train/{o}_rate": float(np.sum(np.asarray(rec[o]))) / max(eps, 1.0)
               for o in ("success", "collision", "lost")},
            **{f"eval/{k}": v for k, v in summ.items()},
        }
        if progress:
            ev_txt = (f" eval success {summ['success_rate']:.3f} coll {summ['collision_rate']:.3f} lost "
                      f"{summ['lost_rate']:.3f} return {summ['return']:.1f}" if summ else "")
            print(f"dagger it {it:3d} beta {beta:.2f} steps {env_steps} loss {loss:.4f}{ev_txt} ({t_d - t0:.0f} s)",
                  flush=True)
        if on_iteration is not None:
            on_iteration(line, actor_p)
    return spec, jax.device_get(actor_p), line


def train_dagger(cfg: Any, out_dir: str | Path, settings: DaggerSettings = DaggerSettings(),
                 progress: bool = True) -> dict[str, Any]:
    """Stand-alone DAgger run into ``out_dir`` (see the module docstring); ``best/`` keeps the student with the
    best ``success - 0.5 collision`` among the evaluated iterations."""
    from attend_jax.env.env import make_env

    settings.check()
    check_expert(cfg.train.expert, "train.expert")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    env, params = make_env(cfg)
    eval_env, eval_params = make_env(ev.eval_config(cfg), cfg.env.test_world)
    shape, kind = tuple(env.observation_shape), env.obs_kind
    log = (out / "log.jsonl").open("w")
    # the whole run config (loadable with load_config: obs, robot, ... as trained) and the DAgger knobs
    save_config(cfg, out / "config.yaml")
    (out / "dagger.json").write_text(json.dumps(settings.__dict__, indent=1, default=str))
    try:
        spec = get_spec(cfg.train.network, shape)
    except ValueError as e:
        raise TrainError(str(e)) from None
    best = [-1.0]
    t0 = time.perf_counter()

    def on_iteration(line: dict[str, Any], actor_p: Any) -> None:
        log.write(json.dumps(line) + "\n")
        log.flush()
        if "eval/success_rate" in line:
            score = line["eval/success_rate"] - 0.5 * line["eval/collision_rate"]
            if score > best[0]:
                best[0] = score
                export_policy(out / "best", spec, jax.device_get(actor_p), cfg, shape, kind)

    try:
        spec, actor_p, line = run_dagger(cfg, env, params, eval_env, eval_params, settings, on_iteration, progress)
    finally:
        log.close()
    export_policy(out, spec, actor_p, cfg, shape, kind)
    return {"iterations": settings.iterations, "env_steps": line["env_steps"], "wall_s": time.perf_counter() - t0,
            "final_eval": line, "best_score": best[0], "out_dir": str(out)}
