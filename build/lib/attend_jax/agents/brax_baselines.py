"""brax's own SAC and PPO trained on the attendant env, exported in our policy format.

``train_brax(algo, cfg, out_dir, num_timesteps, seed)`` trains ``brax.training.agents.{sac,ppo}.train`` on
:class:`attend_jax.env.brax_env.BraxAttendEnv` (the config's training world ``env.world`` and scenario
``env.user_state``) through our :func:`attend_jax.env.brax_env.wrap_for_brax_training` (fresh auto-reset; brax's
``episode_length`` = the env's time limit in steps, so time limits reach brax as ``truncation``), then writes
``policy.npz`` + ``policy.json`` (:mod:`attend_jax.policy_io.format`), so ``scripts/evaluate.py --policy OUT_DIR`` and
the numpy runtime run it like a DDPG policy.

**Observation.** brax's networks are MLPs over a vector, so the observation must be ``obs.kind=lid`` (the
flat LID vector, ``(n_beams + 4 + 4 k_others,)``); any other kind is a :class:`ConfigError`.

**Network.** The exported format rebuilds an actor by name (``policy.json`` ``network``); the one vector
architecture it has is ``mlp`` (:mod:`attend_jax.agents.networks`): ``dense(256) relu -> dense(256)
relu -> dense(2) tanh``.  So brax's policy network is built as ``hidden_layer_sizes=(256, 256)`` with ReLU
(brax SAC's default; PPO's default, 4 x 32 swish, is replaced), with brax's default ``tanh_normal``
distribution: the MLP's last layer outputs ``(loc (2,), scale (2,))`` and the DETERMINISTIC action is
``tanh(loc)`` (brax's ``mode``), for SAC and PPO alike.  The export keeps the ``loc`` half of the last layer
(columns ``0:2``) and puts the tanh after it, which is exactly the ``mlp`` actor.  The critics (SAC's twin Q,
PPO's value) are not exported; PPO's value MLP is ``(256, 256)`` ReLU too (brax's default is 5 x 256 swish,
slower on this CPU).

**Observation normalisation** (``normalize_observations``, on by default): brax computes
``(obs - mean) / std`` with its running statistics (no clipping: ``running_statistics.normalize`` without
``max_abs_value``) before the first layer.  The export FOLDS it into that layer, in float64, then stores
float32: ``W' = W / std[:, None]``, ``b' = b - (mean / std) @ W``; the exported network then takes the raw
LID vector.  ``policy.json`` records this under ``trainer.obs_normalisation``.  The fold is exact in real
arithmetic; in float32 the first layer then sums terms of size ``|x| |W| / std``, so its rounding error grows
with ``|mean| / std`` of a feature (about 2e-5 in the action for a feature of std 1e-3 and mean 0.3; below
1e-5 for LID-like stds >= 0.05, tests/test_brax_baselines.py).  Set ``normalize_observations=false`` for an
export that is bit-for-bit brax's layer (the LID vector is already O(1)).

**Time limits.** brax does not bootstrap them here either way: SAC zeroes the critic error of a
``truncation`` transition, PPO (``bootstrap_on_timeout=False``) zeroes its GAE delta; both only need the
``truncation`` flag our adapter delivers (the auto-reset's next observation is the new episode's).

**Discount** = ``cfg.train.gamma`` (the DDPG learner's discount, so the baselines optimise the same
objective).  The other settings are brax's and live in :class:`SACSettings` / :class:`PPOSettings`
(``scripts/train_brax.py --hp key=value``).

Outputs in ``out_dir``: ``policy.npz``, ``policy.json``, ``config.yaml`` (the config as trained, with
``obs.kind=lid`` and ``train.network=mlp``), ``brax.json`` (algorithm, settings, brax version, summary) and
``log.jsonl``, one line per brax ``progress_fn`` call: ``step`` (env steps), ``wall_s`` (s since the start of
``train_brax``) and brax's metrics (``eval/episode_reward``, ``eval/episode_success`` /
``eval/episode_collision`` / ``eval/episode_lost`` = fraction of the eval episodes that ended that way, on
the TRAINING world, deterministic policy; ``training/sps``; losses).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np
import yaml

from attend_jax.config import Config, ConfigError, save_config

ALGOS = ("sac", "ppo")
#: the exported ``mlp`` layout (attend_jax/agents/networks.py NETWORKS["mlp"])
HIDDEN = (256, 256)
ACTION_SIZE = 2


@dataclass(frozen=True)
class SACSettings:
    """brax SAC (``brax.training.agents.sac.train``) settings; the discount is ``cfg.train.gamma``."""

    num_envs: int = 64  # vmapped training envs; one actor step = num_envs env steps
    batch_size: int = 256  # transitions per gradient update
    # gradient updates per actor step (update-to-data ratio = this / num_envs = 1/16).  On this 2-core CPU an
    # update (batch 256) costs ~26 ms, 64 env steps ~15 ms: measured 306 env steps/s at 8 (shared cores)
    grad_updates_per_step: int = 4
    learning_rate: float = 3.0e-4  # Adam, policy and Q
    tau: float = 0.005  # Polyak rate of the target Q
    reward_scaling: float = 1.0  # rewards are multiplied by this in the Q target
    min_replay_size: int = 8192  # transitions collected (random-init policy) before the first update
    max_replay_size: int = 300_000  # replay capacity in transitions (744-float LID obs: ~6 kB each)
    normalize_observations: bool = True  # brax running mean/std; folded into the exported first layer
    num_evals: int = 8  # brax in-training evaluations (the first at step 0)
    num_eval_envs: int = 16  # episodes per brax evaluation (full episode_length steps each)


@dataclass(frozen=True)
class PPOSettings:
    """brax PPO (``brax.training.agents.ppo.train``) settings; the discount is ``cfg.train.gamma``.
    One training step collects ``batch_size * num_minibatches`` unrolls of ``unroll_length`` steps."""

    num_envs: int = 128  # vmapped training envs (must divide batch_size * num_minibatches)
    unroll_length: int = 20  # env steps per unroll
    batch_size: int = 64  # unrolls per minibatch
    num_minibatches: int = 8  # minibatches per epoch over the collected batch
    num_updates_per_batch: int = 2  # epochs over each collected batch (brax's default; 4 measured 1.5k env steps/s)
    learning_rate: float = 3.0e-4  # Adam
    entropy_cost: float = 1.0e-3  # weight of the entropy bonus
    clipping_epsilon: float = 0.2  # PPO ratio clip
    gae_lambda: float = 0.95  # GAE lambda
    max_grad_norm: float = 1.0  # global-norm gradient clip
    reward_scaling: float = 1.0  # rewards are multiplied by this
    normalize_observations: bool = True  # brax running mean/std; folded into the exported first layer
    num_evals: int = 8  # brax in-training evaluations (the first at step 0)
    num_eval_envs: int = 16  # episodes per brax evaluation (full episode_length steps each)


SETTINGS: dict[str, type] = {"sac": SACSettings, "ppo": PPOSettings}


def parse_settings(algo: str, items: Sequence[str] = ()) -> SACSettings | PPOSettings:
    """The algorithm's settings with ``key=value`` overrides (values read as YAML); ConfigError (one line)
    for an unknown algorithm, key or a wrong type."""
    if algo not in SETTINGS:
        raise ConfigError(f"--algo: {algo!r} is not one of {', '.join(ALGOS)}")
    cls = SETTINGS[algo]
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values: dict[str, Any] = {}
    for text in items:
        if "=" not in text:
            raise ConfigError(f"--hp {text!r}: expected key=value")
        key, raw = (s.strip() for s in text.split("=", 1))
        if key not in fields:
            raise ConfigError(f"--hp {key}: unknown {algo} setting (known: {', '.join(fields)})")
        want = type(cls.__dataclass_fields__[key].default)
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            raise ConfigError(f"--hp {text!r}: value is not valid YAML") from None
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not want:
            raise ConfigError(f"--hp {key}: expected {want.__name__}, got {raw!r}")
        values[key] = value
    s = cls(**values)
    for name in ("num_envs", "batch_size", "num_evals", "num_eval_envs"):
        if getattr(s, name) < 1:
            raise ConfigError(f"--hp {name}: must be >= 1, got {getattr(s, name)}")
    if isinstance(s, PPOSettings) and (s.batch_size * s.num_minibatches) % s.num_envs:
        raise ConfigError(f"--hp num_envs: {s.num_envs} must divide batch_size * num_minibatches = "
                          f"{s.batch_size * s.num_minibatches} (brax PPO)")
    return s


def brax_config(cfg: Config) -> Config:
    """``cfg`` as the brax baselines train it: ``obs.kind`` must be ``lid`` (ConfigError otherwise);
    ``train.network`` is set to ``mlp``, the exported layout of brax's policy MLP."""
    if cfg.obs.kind != "lid":
        raise ConfigError(f"obs.kind: the brax baselines use MLPs over the flat LID vector, got "
                          f"{cfg.obs.kind!r} (set obs.kind=lid)")
    if cfg.sim.backend != "kinematic":
        raise ConfigError(f"sim.backend: the brax baselines train on the kinematic backend, got {cfg.sim.backend!r}")
    return dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, network="mlp"))


# -- conversion ------------------------------------------------------------------------------------------------
def _dense_layers(policy_params: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """brax MLP params ``{"params": {"hidden_0": {kernel, bias}, ...}}`` -> [(kernel, bias)] in order."""
    p = policy_params["params"] if "params" in policy_params else policy_params
    names = sorted(p, key=lambda n: int(str(n).rsplit("_", 1)[-1]) if str(n).startswith("hidden_") else -1)
    if not names or any(not str(n).startswith("hidden_") for n in names):
        raise ConfigError(f"brax policy params: expected an MLP of hidden_<i> dense layers, got {list(p)}")
    return [(np.asarray(p[n]["kernel"], np.float64), np.asarray(p[n]["bias"], np.float64)) for n in names]


def brax_to_actor_params(policy_params: Any, normalizer: Any | None, obs_size: int) -> dict[str, Any]:
    """Our ``mlp`` actor's variables (``{"params": {"trunk": {"dense0"}, "hidden", "out"}}``, float32) from a
    brax tanh-normal policy MLP of hidden sizes (256, 256) and, if given, brax's running ``normalizer``
    (``.mean``, ``.std``, each (obs_size,)) folded into the first layer (float64 arithmetic)."""
    layers = _dense_layers(policy_params)
    sizes = tuple(k.shape[1] for k, _ in layers[:-1])
    if sizes != HIDDEN or layers[0][0].shape[0] != obs_size or layers[-1][0].shape[1] != 2 * ACTION_SIZE:
        raise ConfigError(f"brax policy MLP: layers {[k.shape for k, _ in layers]} are not the exported 'mlp' "
                          f"layout ({obs_size} -> 256 -> 256 -> 2 x {ACTION_SIZE} tanh-normal)")
    (w0, b0), (w1, b1), (w2, b2) = layers
    if normalizer is not None:
        mean = np.asarray(normalizer.mean, np.float64).reshape(-1)
        std = np.asarray(normalizer.std, np.float64).reshape(-1)
        b0 = b0 - (mean / std) @ w0
        w0 = w0 / std[:, None]
    f = np.float32

    def dense(k: np.ndarray, b: np.ndarray) -> dict[str, np.ndarray]:
        return {"kernel": k.astype(f), "bias": b.astype(f)}

    # tanh_normal: the last layer's outputs are (loc, scale); the deterministic action is tanh(loc)
    return {"params": {"trunk": {"dense0": dense(w0, b0)}, "hidden": dense(w1, b1),
                       "out": dense(w2[:, :ACTION_SIZE], b2[:ACTION_SIZE])}}


def export_brax_policy(out_dir: str | Path, algo: str, params: Sequence[Any], cfg: Config,
                       normalize_observations: bool) -> tuple[Path, Path]:
    """Write ``policy.npz`` + ``policy.json`` for brax's returned ``params`` (``(normalizer, policy, ...)``)."""
    import brax

    from attend_jax.agents.networks import NETWORKS
    from attend_jax.env.env import make_env
    from attend_jax.policy_io.format import export_policy

    cfg = brax_config(cfg)
    env, _ = make_env(cfg)
    obs_shape = tuple(env.observation_shape)
    normalizer = params[0] if normalize_observations else None
    actor = brax_to_actor_params(params[1], normalizer, int(np.prod(obs_shape)))
    npz, js = export_policy(out_dir, NETWORKS["mlp"], actor, cfg, obs_shape, "lid")
    meta = json.loads(js.read_text())
    meta["trainer"] = {
        "name": f"brax_{algo}", "brax_version": brax.__version__,
        "obs_normalisation": ("folded into params/trunk/dense0 (W / std, b - mean / std @ W)"
                              if normalize_observations else "off"),
        "action": "deterministic tanh(loc) of brax's tanh-normal policy",
    }
    js.write_text(json.dumps(meta, indent=2))
    return npz, js


# -- training --------------------------------------------------------------------------------------------------
@contextmanager
def _compile_clock() -> Iterator[list[float]]:
    """Accumulates jax's compile-phase durations (trace + lowering + XLA compile) [s] into ``out[0]``."""
    events = ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/jaxpr_to_mlir_module_duration",
              "/jax/core/compile/backend_compile_duration")
    out = [0.0]

    def listener(event: str, duration: float, **_: Any) -> None:
        if event in events:
            out[0] += duration

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield out
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


def _scalar(v: Any) -> float | None:
    try:
        x = float(np.asarray(v))
    except (TypeError, ValueError):
        return None
    return x if np.isfinite(x) else None


@dataclass
class BraxRun:
    """What :func:`train_brax` returns: the summary (also in ``brax.json``), brax's ``make_policy`` and
    ``params`` (for checks against brax's own inference) and the output paths."""

    summary: dict[str, Any]
    make_policy: Callable[..., Any]
    params: Any
    out_dir: Path


def train_brax(algo: Literal["sac", "ppo"], cfg: Config, out_dir: str | Path, num_timesteps: int, seed: int = 0,
               settings: SACSettings | PPOSettings | None = None) -> BraxRun:
    """Train brax SAC or PPO on ``cfg``'s training world and scenario (``obs.kind`` must be ``lid``) for
    ``num_timesteps`` env steps (brax rounds up to whole epochs) and export the deterministic policy."""
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as sac
    from flax import linen

    from attend_jax.env.brax_env import BraxAttendEnv, wrap_for_brax_training
    from attend_jax.env.env import make_env

    if algo not in ALGOS:
        raise ConfigError(f"--algo: {algo!r} is not one of {', '.join(ALGOS)}")
    settings = settings or parse_settings(algo)
    if not isinstance(settings, SETTINGS[algo]):
        raise ConfigError(f"train_brax: settings {type(settings).__name__} do not belong to algo {algo!r}")
    if num_timesteps < 1:
        raise ConfigError(f"--timesteps: must be >= 1, got {num_timesteps}")
    cfg = brax_config(cfg)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    save_config(cfg, out / "config.yaml")
    env, params = make_env(cfg)
    benv = BraxAttendEnv(env, params)
    s = dataclasses.asdict(settings)
    if algo == "sac":  # brax allocates the whole replay buffer up front; more than the run fills is waste
        s["max_replay_size"] = min(s["max_replay_size"], int(num_timesteps))
    common = dict(environment=benv, num_timesteps=int(num_timesteps), episode_length=benv.episode_length,
                  wrap_env_fn=wrap_for_brax_training, discounting=float(cfg.train.gamma), seed=int(seed),
                  deterministic_eval=True, normalize_observations=s.pop("normalize_observations"))

    t0 = time.perf_counter()
    log_path = out / "log.jsonl"
    log_f = log_path.open("w")
    last: dict[str, Any] = {}

    def progress(step: int, metrics: dict[str, Any]) -> None:
        row = {"step": int(step), "wall_s": round(time.perf_counter() - t0, 3)}
        row.update({k: _scalar(v) for k, v in sorted(metrics.items())})
        log_f.write(json.dumps(row) + "\n")
        log_f.flush()
        last.clear()
        last.update(row)

    with _compile_clock() as compile_s:
        try:
            if algo == "sac":
                factory = functools.partial(sac_networks.make_sac_networks, hidden_layer_sizes=HIDDEN,
                                            activation=linen.relu)
                make_policy, brax_params, _ = sac.train(**common, **s, network_factory=factory,
                                                        progress_fn=progress)
            else:
                factory = functools.partial(ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=HIDDEN,
                                            value_hidden_layer_sizes=HIDDEN, activation=linen.relu)
                make_policy, brax_params, _ = ppo.train(**common, **s, network_factory=factory,
                                                        progress_fn=progress)
        finally:
            log_f.close()
    wall = time.perf_counter() - t0
    export_brax_policy(out, algo, brax_params, cfg, common["normalize_observations"])
    summary = {
        "algo": algo, "timesteps_requested": int(num_timesteps), "timesteps": last.get("step"),
        "seed": int(seed), "wall_s": round(wall, 1), "compile_s": round(compile_s[0], 1),
        "train_sps_last_epoch": last.get("training/sps"),
        "final_eval_reward": last.get("eval/episode_reward"),
        "final_eval": {**{k: last.get(f"eval/episode_{k}") for k in ("success", "collision", "lost")},
                       "avg_episode_length": last.get("eval/avg_episode_length")},
        "eval_world": cfg.env.world, "scenario": cfg.env.user_state, "discounting": float(cfg.train.gamma),
        "settings": dataclasses.asdict(settings), "out_dir": str(out),
    }
    import brax

    (out / "brax.json").write_text(json.dumps({**summary, "brax_version": brax.__version__}, indent=2))
    return BraxRun(summary, make_policy, brax_params, out)


def brax_deterministic_actions(run: BraxRun, obs: jax.Array) -> np.ndarray:
    """brax's own deterministic inference (``make_policy(params, deterministic=True)``) on obs (K, n)."""
    policy = run.make_policy(run.params, deterministic=True)
    act, _ = policy(jnp.asarray(obs, jnp.float32), jax.random.PRNGKey(0))
    return np.asarray(act)
