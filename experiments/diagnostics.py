"""On-policy diagnostics: a policy's actions against a teacher's, at the states the policy itself visits.

A student trained on a teacher's states (behaviour cloning, TD3+BC on demonstrations) is judged on its own
states, where its small errors have moved it off the teacher's distribution.  :func:`action_gap` replays the
evaluation protocol's cases (:mod:`attend_jax.eval.protocol`: case i = seed i, one episode each) with the
policy in control, and at every step asks the teacher (:meth:`attend_jax.env.env.AttendEnv.expert_action`, which
attends the target's true state) what it would command there.  It reports, over the steps of all episodes:

- ``gap_abs``: mean |a_policy - a_teacher| per action dimension (normalised actions in [-1, 1]; times
  ``robot.v_max`` / ``robot.w_max`` for m/s, rad/s), and ``gap_sq``: the mean squared error summed over
  both dimensions (the BC loss of ``attend_jax/agents/ddpg/losses.py``);
- ``policy_mean`` / ``teacher_mean``: the mean actions, so that a student that drives slower than its
  teacher shows as a lower first component;
- with ``critic_run`` (a training run directory with ``checkpoints/``, trained on the same observation),
  the run's first critic at both actions: ``q_policy``, ``q_teacher`` and ``critic_prefers_policy``, the
  fraction of steps where Q(s, a_policy) > Q(s, a_teacher).  Under TD3+BC the actor climbs the critic, so a
  critic that prefers the student's action to the teacher's pulls the student away from the teacher;

With ``driver="teacher"`` the teacher drives instead and the policy is only asked: the gap at the teacher's
own states is the policy's in-distribution imitation error (for a student trained on demonstrations), and
the difference to the gap with ``driver="policy"`` is what the student's drift off those states costs.

Everything is reported in total, on the first step of each episode (the reset states, which are the same for student and teacher),
per true user state of the target, and per bucket of episode time (``time_edges_s``, seconds since the
reset), with the episodes' ``outcomes`` (goal / collision / lost / time limit / unfinished: how the
driver did).  A step counts if the episode had not ended before it; the step that ends an episode counts, so the
steps of a case are its protocol episode length.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from attend_jax.config import Config, ConfigError, load_config
from attend_jax.eval.cases import case_list_version
from attend_jax.eval.protocol import get_protocol
from attend_jax.eval.rollout import case_step_keys
from attend_jax.eval.trajectories import ENDS  # how an episode ends (collision and lost may share a step)
from attend_jax.user_state import UserState

#: who drives in :func:`action_gap`
DRIVERS = ("policy", "teacher")

#: default episode-time buckets [s]: the first second, the next, then 2-5 s, 5-10 s and the rest
DEFAULT_TIME_EDGES_S = (0.0, 1.0, 2.0, 5.0, 10.0)


def _critic_fn(critic_run: str | Path, env: Any) -> Any:
    """``q(obs (B, ...), action (B, 2)) -> (B,)``: the first critic of the newest checkpoint of ``critic_run``."""
    from attend_jax.agents.ddpg.train import TrainError, load_checkpoint
    from attend_jax.agents.networks import Critic, get_spec

    run = Path(critic_run)
    if not (run / "config.yaml").is_file():
        raise FileNotFoundError(f"{run}: no config.yaml here (critic_run must be a training run directory)")
    rcfg = load_config(run / "config.yaml")
    try:
        critic = Critic(get_spec(rcfg.train.network, tuple(env.observation_shape)))
    except ValueError as e:  # the run's network does not take this observation
        raise TrainError(f"{run}: {e}") from None
    cp = load_checkpoint(rcfg, run).nets.critic
    if rcfg.train.twin_critics:
        cp = jax.tree.map(lambda x: x[0], cp)
    return lambda obs, act: critic.apply(cp, obs, act)


def _group(a: np.ndarray, e: np.ndarray, qa: np.ndarray | None, qe: np.ndarray | None,
           mask: np.ndarray) -> dict[str, Any]:
    n = int(mask.sum())
    out: dict[str, Any] = {"steps": n}
    if n == 0:
        return out
    d = a[mask] - e[mask]
    out["gap_abs"] = [float(x) for x in np.abs(d).mean(0)]
    out["gap_sq"] = float((d ** 2).sum(-1).mean())
    out["policy_mean"] = [float(x) for x in a[mask].mean(0)]
    out["teacher_mean"] = [float(x) for x in e[mask].mean(0)]
    if qa is not None and qe is not None:
        out["q_policy"] = float(qa[mask].mean())
        out["q_teacher"] = float(qe[mask].mean())
        out["critic_prefers_policy"] = float((qa[mask] > qe[mask]).mean())
    return out


def action_gap(policy: str, cfg: Config, teacher: str = "geometric", trials: int = 64, world: str | None = None,
               max_steps: int | None = None, time_edges_s: Sequence[float] = DEFAULT_TIME_EDGES_S,
               critic_run: str | Path | None = None, driver: str = "policy") -> dict[str, Any]:
    """The report of the module docstring for ``policy`` (an exported-policy directory or a baseline name, as
    for :func:`attend_jax.eval.protocol.evaluate`) on protocol cases 0..trials-1 of ``cfg`` (build it with
    :func:`attend_jax.eval.protocol.protocol_config`).  ``teacher``: a ``train.expert`` kind; ``driver``:
    ``policy`` or ``teacher``, whose action is executed."""
    from attend_jax.control.geometric import EXPERT_KINDS

    if teacher not in EXPERT_KINDS:
        raise ConfigError(f"teacher: unknown {teacher!r} ({' | '.join(EXPERT_KINDS)})")
    if driver not in DRIVERS:
        raise ConfigError(f"driver: unknown {driver!r} ({' | '.join(DRIVERS)})")
    if trials < 1:
        raise ConfigError(f"trials: must be >= 1, got {trials}")
    edges = np.asarray(time_edges_s, np.float64)
    if edges.size < 1 or edges[0] != 0.0 or np.any(np.diff(edges) <= 0):
        raise ConfigError(f"time_edges_s: must start at 0 and increase, got {list(time_edges_s)}")
    proto = get_protocol(policy, cfg, world, max_steps)
    env, params, act = proto.env, proto.params, proto.batch_policy
    critic = _critic_fn(critic_run, env) if critic_run is not None else None
    keys, obs, states = proto.reset(jnp.arange(trials, dtype=jnp.int32))
    core = jax.vmap(env._step_core, in_axes=(0, 0, 0, None))
    expert = jax.vmap(lambda s: env.expert_action(s, params, teacher))

    @jax.jit
    def step(t: jax.Array, obs: jax.Array, states: Any) -> tuple:
        a = act(obs, states)
        e = expert(states)
        qa, qe = (critic(obs, a), critic(obs, e)) if critic is not None else (jnp.zeros(()), jnp.zeros(()))
        nobs, new, _, term, trunc, info, _ = core(case_step_keys(keys, t), states, e if driver == "teacher" else a, params)
        ends = jnp.stack([info["success"], info["collision"], info["lost"], trunc], -1)
        return nobs, new, a, e, qa, qe, term | trunc, states.t, states.target.user_state, ends

    rec: dict[str, list[np.ndarray]] = {k: [] for k in ("a", "e", "qa", "qe", "t", "us", "first")}
    done = np.zeros(trials, bool)
    outcomes = dict.fromkeys(ENDS, 0)
    for t in range(proto.max_steps):
        obs, states, a, e, qa, qe, d, ts, us, ends = step(jnp.int32(t), obs, states)
        live = ~done
        ending = np.asarray(d) & live
        for name, col in zip(ENDS, np.asarray(ends)[ending].T, strict=True):
            outcomes[name] += int(col.sum())
        rec["a"].append(np.asarray(a)[live])
        rec["e"].append(np.asarray(e)[live])
        if critic is not None:
            rec["qa"].append(np.asarray(qa)[live])
            rec["qe"].append(np.asarray(qe)[live])
        rec["t"].append(np.asarray(ts)[live])
        rec["us"].append(np.asarray(us)[live])
        rec["first"].append(np.full(int(live.sum()), t == 0))
        done |= np.asarray(d)
        if done.all():
            break
    a, e = np.concatenate(rec["a"]), np.concatenate(rec["e"])
    qa = np.concatenate(rec["qa"]) if critic is not None else None
    qe = np.concatenate(rec["qe"]) if critic is not None else None
    t_s, us, first = np.concatenate(rec["t"]), np.concatenate(rec["us"]), np.concatenate(rec["first"])
    everything = np.ones(len(a), bool)
    by_state = {s.name.lower(): _group(a, e, qa, qe, us == int(s)) for s in UserState}
    hi = np.append(edges[1:], np.inf)
    by_time = [{"from_s": float(lo), "to_s": None if np.isinf(h) else float(h),
                **_group(a, e, qa, qe, (t_s >= lo - 1e-6) & (t_s < h - 1e-6))} for lo, h in zip(edges, hi, strict=True)]
    return {
        "policy": policy, "teacher": teacher, "driver": driver, "critic_run": None if critic_run is None else str(critic_run),
        "scenario": cfg.env.user_state, "world": env.world.name,
        "case_list_version": case_list_version(cfg, proto.world_path, trials),
        "trials": trials, "outcomes": {**outcomes, "unfinished": int((~done).sum())},
        "mean_episode_s": float(len(a) * float(cfg.env.dt) / trials),
        "action_scale": [float(cfg.robot.v_max), float(cfg.robot.w_max)],
        "all": _group(a, e, qa, qe, everything), "first_step": _group(a, e, qa, qe, first),
        "by_user_state": by_state, "by_time_s": by_time,
    }
