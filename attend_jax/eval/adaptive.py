"""The adaptive run (paper Fig. 16) inside the vmapped protocol: classify the user's state, run that state's policy.

    python scripts/evaluate.py --policy-set policies --state-policy stand=policies/walk --scenario combined \
        --trials 100 --json

A **policy set** is one exported policy per user state, ``DIR/{walk,stand,sit,talk}/policy.json + policy.npz``
(the numpy runtime's layout, :class:`attend_jax.runtime.AttendantRuntime`); ``STATE=DIR`` items name a state's
policy folder explicitly (and replace the set's).  Every state needs one: a missing folder is an error naming
it (the runtime would fall back silently; here the mapping is stated and reported).

**Each step**, for every case, in the jitted, vmapped rollout of :func:`attend_jax.eval.protocol.rollout_from`,
the robot does what :meth:`attend_jax.runtime.AttendantRuntime.step` does on the robot:

1. the tracks of the current state (what the detector reported, ``EnvState.tracks.report``: SPEC noise and the
   tracker of ``perception.tracker``) go to the robot frame as ``attend_jax.viz.attend_demo`` hands them to the
   runtime (:func:`robot_frame_tracks`); tracks farther than ``RuntimeConfig.max_track_range_m`` or faster than
   ``max_track_speed_mps`` are dropped (``attend_jax.runtime.tracks.screen``);
2. if the target has no usable track (not detected this step), the runtime's "target_missing" step: the
   command ramps to zero through the safety layer and the classifier's belief and state are held;
3. otherwise the cascade (:func:`attend_jax.classify.cascade.cascade_evidence`) gives the three test bits, the
   HMM forward filter (:func:`attend_jax.classify.hmm.hmm_step`, ``classifier.temporal``) the state;
4. every distinct actor of the set runs on the env's observation (the set shares one map spec; a policy
   without the ego-motion channel gets the first three), and the classified state's action is taken;
5. the env applies the runtime's safety layer (``robot.safety_layer = true``, the JAX twin of
   :mod:`attend_jax.runtime.safety`) with the tightest acceleration limits any policy of the set was trained
   behind (``action.acc_limits``), as the runtime does.

``tests/eval/test_adaptive.py`` replays these steps through the numpy runtime and checks the classified states
and the commands step by step.

**Report** = the protocol's (:func:`attend_jax.eval.metrics.summarise_protocol`, same keys) plus:

- ``policies``: state -> policy folder;
- ``classification``: confusion matrix (rows: the target's true state, columns: the classified state, plus
  ``none`` for steps before the first classification), counted over every step of every episode (the
  classification of step t is made on the state before step t and compared with that state's true state),
  per-state accuracy (diagonal / row) and the total; ``target_missing_steps`` (step 2 above);
- ``switch_delays``: for each change of the target's true state (between two steps of an episode), the time
  from the first step in the new state until the first step whose classified state equals it, by the new
  state and over all: ``changes``, ``switched``, ``never`` (split into ``never_superseded``: the true state
  changed again first, and ``never_episode_ended``), ``mean_s`` / ``median_s`` / ``max_s`` of the switched ones.  At most
  :data:`MAX_CHANGES` changes per episode are recorded (``overflow`` counts the rest);
- and, as in every protocol report (:func:`attend_jax.eval.metrics.summarise_protocol`),
  ``preferred_zone_frac_by_state``: per true state, steps with the robot in that state's preferred zone
  (:func:`attend_jax.eval.metrics.in_preferred_zone`) / steps in that state.

The case list is tagged ``adaptive`` (:data:`attend_jax.eval.cases.ADAPTIVE_TAG`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from attend_jax.classify.cascade import ClassifierParams, cascade_evidence, state_from_evidence
from attend_jax.classify.hmm import HmmParams, hmm_init, hmm_step
from attend_jax.classify.hmm_np import runtime_tables
from attend_jax.config import Config, ConfigError, load_config
from attend_jax.env.env import AttendEnv, EnvParams
from attend_jax.eval.cases import ADAPTIVE_TAG, case_list_version
from attend_jax.eval.metrics import DEFAULT_METRICS, MetricParams
from attend_jax.eval.protocol import CarryPolicy, Protocol, batch_policy_for
from attend_jax.paths import resolve_path
from attend_jax.policy_io.load import check_against_numpy, exported_actor
from attend_jax.sim.robot import rotate_to_body, to_body_frame
from attend_jax.sim.types import EnvState
from attend_jax.user_state import STATE_NAMES, UserState

#: the policy folders of a set, in UserState order
STATE_DIRS: tuple[str, ...] = tuple(STATE_NAMES[s] for s in UserState)
#: state names of the report (UserState order)
STATE_LABELS: tuple[str, ...] = tuple(s.name.lower() for s in UserState)
#: true-state changes recorded per episode (the combined scenario has 7: W-S-W-S(turn)-Sit-W-T-W)
MAX_CHANGES = 16


# -- the policy set ------------------------------------------------------------------------------------------


def policy_set_dirs(policy_set: str | None, state_policies: Sequence[str] = ()) -> dict[str, Path]:
    """{state: policy folder} for every state: ``policy_set/<state>`` where it holds a policy.json, replaced by
    ``STATE=DIR`` items of ``state_policies``.  A missing state raises FileNotFoundError naming its folder,
    a malformed item ConfigError (one line each, via ``run_cli``)."""
    out: dict[str, Path] = {}
    if policy_set is not None:
        root = Path(policy_set)
        if not root.is_dir():
            raise FileNotFoundError(f"--policy-set {policy_set}: no such folder")
        for name in STATE_DIRS:
            if (root / name / "policy.json").is_file():
                out[name] = root / name
    for item in state_policies:
        name, sep, path = item.partition("=")
        if not sep or name not in STATE_DIRS:
            raise ConfigError(f"--state-policy {item!r}: expected STATE=DIR with STATE one of {', '.join(STATE_DIRS)}")
        if not (Path(path) / "policy.json").is_file():
            raise FileNotFoundError(f"--state-policy {name}: no policy.json in {path}")
        out[name] = Path(path)
    for name in STATE_DIRS:
        if name not in out:
            where = f"{policy_set}/{name}" if policy_set is not None else name
            raise FileNotFoundError(f"policy set: no policy for '{name}' ({where}/policy.json is missing; name one "
                                    f"with --state-policy {name}=DIR)")
    return out


def _spec(meta: dict[str, Any]) -> dict[str, Any]:
    """The map spec of a policy.json that the set must share (everything but the ego-motion channel)."""
    inp = meta["input"]
    ego = inp.get("ego_motion") or {}
    return {"obs_kind": inp["obs_kind"], "resolution": inp.get("resolution"), "window_m": inp.get("window_m"),
            "t_pred_s": inp.get("t_pred_s") or ego.get("t_pred_s"), "route_hint": inp.get("route_hint")}


def adaptive_config(dirs: dict[str, Path], config: str | None = None, scenario: str | None = None,
                    overrides: Sequence[str] = ()) -> Config:
    """The config of an adaptive run: ``config`` (default ``configs/combined.yaml``) with the target on the
    world's designated route, ``scenario`` as ``env.user_state``, the set's map spec (``obs.*``: all
    policies must agree, except that some may have the ego-motion channel), ``robot.safety_layer = true`` and
    the tightest ``action.acc_limits`` of the set as ``robot.acc_v_max`` / ``acc_w_max`` (the runtime's
    safety layer), then ``overrides``."""
    metas = {n: json.loads((d / "policy.json").read_text()) for n, d in dirs.items()}
    specs = {n: _spec(m) for n, m in metas.items()}
    first = next(iter(specs))
    for n, sp in specs.items():
        for key, val in sp.items():
            if val is not None and specs[first][key] is not None and val != specs[first][key]:
                raise ConfigError(f"policy set: {first} and {n} differ in input.{key} ({specs[first][key]} vs {val}); "
                                  "the adaptive run builds one observation (only the ego-motion channel may differ)")
    merged = {k: next((sp[k] for sp in specs.values() if sp[k] is not None), None) for k in specs[first]}
    egos = {json.dumps(m["input"]["ego_motion"], sort_keys=True) for m in metas.values() if m["input"].get("ego_motion")}
    if len(egos) > 1:
        raise ConfigError(f"policy set: the ego-motion channels differ ({' vs '.join(sorted(egos))})")
    if egos and merged["route_hint"]:
        raise ConfigError("policy set: a route-hint set must not mix policies with and without the ego-motion channel")
    sets = ["env.designated_route=true", f"obs.kind={merged['obs_kind']}", "robot.safety_layer=true"]
    if merged["resolution"]:
        sets.append(f"obs.resolution={merged['resolution']}")
    if merged["window_m"]:
        sets.append(f"obs.window_m={float(merged['window_m'])}")
    if merged["t_pred_s"]:
        sets.append(f"obs.t_pred_s={float(merged['t_pred_s'])}")
    if egos:
        ego = json.loads(next(iter(egos)))
        sets += ["obs.ego_motion=true", f"obs.ego_mark_m={float(ego['mark_m'])}", f"obs.ego_segments={int(ego['segments'])}"]
    if merged["route_hint"]:
        sets += ["obs.route_hint=true", f"obs.route_hint_m={float(merged['route_hint']['length_m'])}"]
    # the runtime's safety layer: per component the tightest limit of the policies that record one (0 = none)
    limits = [m["action"].get("acc_limits") for m in metas.values() if m["action"].get("acc_limits")]
    for i, key in enumerate(("acc_v_max", "acc_w_max")):
        vals = [float(a[i]) for a in limits if float(a[i]) > 0.0]
        if vals:
            sets.append(f"robot.{key}={min(vals)}")
    if scenario:
        sets.append(f"env.user_state={scenario}")
    return load_config(resolve_path(config or "configs/combined.yaml"), [*sets, *overrides])


# -- one step of the robot's classifier ----------------------------------------------------------------------


def robot_frame_tracks(report: Any, pose: jax.Array) -> dict[str, jax.Array]:
    """The detector's report (world frame, one env) as the runtime receives it (robot frame), computed as
    ``attend_jax.viz.attend_demo`` computes it: ``pos`` (P, 2) m, ``vel`` (P, 2) m/s, ``height`` (P,) m,
    ``yaw`` (P,) rad (not wrapped), ``valid`` (P,) bool."""
    return {"pos": to_body_frame(report.pos, pose), "vel": rotate_to_body(report.vel, pose[2]),
            "height": report.height, "yaw": report.yaw - pose[2], "valid": report.valid}


@struct.dataclass
class ClassifierState:
    """The classifier's memory and its per-case counts (leading axis K, the cases)."""

    belief: jax.Array  # (K, 4) float32 log belief of the HMM filter
    state: jax.Array  # (K,) int32 last classified UserState, -1 before the first classification
    confusion: jax.Array  # (K, 4, 5) int32 steps by (true state, classified state or 4 = none yet)
    missing: jax.Array  # (K,) int32 steps without a usable target track (the runtime's target_missing)
    bits: jax.Array  # (K, 4, 3) int32 steps with each cascade test bit set, by true state (usable target only)
    bit_steps: jax.Array  # (K, 4) int32 steps with a usable target, by true state
    prev_true: jax.Array  # (K,) int32 true state of the previous step, -1 before the first
    pending: jax.Array  # (K,) bool the last change has not been matched by the classifier yet
    change_step: jax.Array  # (K,) int32 step of the last change
    n_changes: jax.Array  # (K,) int32 changes recorded (may exceed MAX_CHANGES: overflow)
    change_state: jax.Array  # (K, MAX_CHANGES) int32 the new true state of each change (-1 unused)
    delay_steps: jax.Array  # (K, MAX_CHANGES) int32 steps until the classifier matched it, -1 never


class AdaptivePolicy(CarryPolicy):
    """The policy set + the robot's classifier as a :class:`~attend_jax.eval.protocol.CarryPolicy` (module docstring).

    ``actors``: one ``apply(obs (K, C, N, N)) -> (K, 2)`` per distinct policy with the channels it reads;
    ``state_actor`` (4,) the actor index of each UserState."""

    def __init__(self, actors: Sequence[tuple[Any, tuple[int, ...] | None]], state_actor: Sequence[int],
                 cls: ClassifierParams, hmm: HmmParams, temporal: bool, max_range_m: float, max_speed_mps: float,
                 driver: Any = None) -> None:
        self.actors = tuple(actors)
        self.state_actor = jnp.asarray(state_actor, jnp.int32)
        self.cls, self.hmm, self.temporal = cls, hmm, bool(temporal)
        self.max_range_m, self.max_speed_mps = float(max_range_m), float(max_speed_mps)
        #: a BatchPolicy that drives instead of the set (classifier tuning only: ``main --driver dwa`` keeps the
        #: robot with its user through every state while the classifier is measured); None = the set drives
        self.driver = driver

    def init(self, k: int) -> ClassifierState:
        zi = jnp.zeros((k,), jnp.int32)
        return ClassifierState(
            belief=jnp.broadcast_to(hmm_init(), (k, 4)), state=zi - 1, confusion=jnp.zeros((k, 4, 5), jnp.int32),
            missing=zi, bits=jnp.zeros((k, 4, 3), jnp.int32), bit_steps=jnp.zeros((k, 4), jnp.int32),
            prev_true=zi - 1, pending=jnp.zeros((k,), bool), change_step=zi, n_changes=zi,
            change_state=jnp.full((k, MAX_CHANGES), -1, jnp.int32), delay_steps=jnp.full((k, MAX_CHANGES), -1, jnp.int32))

    def classify(self, state: EnvState, belief: jax.Array, prev: jax.Array
                 ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        """One env: (new belief (4,), classified state (), target usable (), evidence (3,) bool)."""
        tr = robot_frame_tracks(state.tracks.report, state.robot.pose)
        pos, vel = tr["pos"], tr["vel"]
        # attend_jax.runtime.tracks.screen: finite, within the range and below the speed of a plausible track
        usable = (tr["valid"] & (jnp.hypot(pos[:, 0], pos[:, 1]) <= self.max_range_m)
                  & (jnp.hypot(vel[:, 0], vel[:, 1]) <= self.max_speed_mps))
        ev = cascade_evidence(pos[0], vel[0], tr["height"][0], tr["yaw"][0], pos[1:], tr["yaw"][1:], usable[1:],
                              self.cls)
        new_belief, filtered = hmm_step(belief, ev, self.hmm)
        cls = filtered if self.temporal else state_from_evidence(ev)
        ok = usable[0]
        return jnp.where(ok, new_belief, belief), jnp.where(ok, cls, prev), ok, ev

    def act(self, obs: jax.Array, states: EnvState, carry: ClassifierState, live: jax.Array
            ) -> tuple[jax.Array, ClassifierState]:
        belief, cls, ok, ev = jax.vmap(self.classify)(states, carry.belief, carry.state)
        outs = jnp.stack([apply(obs if ch is None else obs[:, ch]) for apply, ch in self.actors])  # (A, K, 2)
        k = obs.shape[0]
        pick = self.state_actor[jnp.maximum(cls, 0)]
        action = jnp.where(ok[:, None], outs[pick, jnp.arange(k)], 0.0)  # target missing: a zero request
        if self.driver is not None:
            action = self.driver(obs, states)
        return action, self._count(carry.replace(belief=belief, state=cls), states.target.user_state, ok, live,
                                   states.steps, ev)

    @staticmethod
    def _count(c: ClassifierState, true: jax.Array, ok: jax.Array, live: jax.Array, step: jax.Array,
               ev: jax.Array) -> ClassifierState:
        li = live.astype(jnp.int32)
        seen = (li * ok.astype(jnp.int32))[:, None] * jax.nn.one_hot(true, 4, dtype=jnp.int32)  # (K, 4)
        bits = c.bits + seen[:, :, None] * ev.astype(jnp.int32)[:, None, :]
        col = jnp.where(c.state >= 0, c.state, 4)
        conf = c.confusion + li[:, None, None] * (jax.nn.one_hot(true, 4, dtype=jnp.int32)[:, :, None]
                                                  * jax.nn.one_hot(col, 5, dtype=jnp.int32)[:, None, :])
        changed = live & (c.prev_true >= 0) & (true != c.prev_true)
        slot = jnp.minimum(c.n_changes, MAX_CHANGES - 1)
        room = c.n_changes < MAX_CHANGES
        rows = jnp.arange(true.shape[0])
        change_state = jnp.where((changed & room)[:, None] & (jnp.arange(MAX_CHANGES) == slot[:, None]),
                                 true[:, None], c.change_state)
        n_changes = c.n_changes + changed.astype(jnp.int32)
        pending = jnp.where(changed, room, c.pending)  # an unmatched earlier change stays -1 (never)
        change_step = jnp.where(changed, step, c.change_step)
        hit = live & pending & (c.state == true)
        last = jnp.minimum(n_changes - 1, MAX_CHANGES - 1)
        delay = c.delay_steps.at[rows, last].set(jnp.where(hit, step - change_step, c.delay_steps[rows, last]))
        return c.replace(confusion=conf, missing=c.missing + li * (~ok).astype(jnp.int32), bits=bits,
                         bit_steps=c.bit_steps + seen,
                         prev_true=jnp.where(live, true, c.prev_true), pending=pending & ~hit,
                         change_step=change_step, n_changes=n_changes, change_state=change_state, delay_steps=delay)

    def finish(self, carry: ClassifierState) -> dict[str, Any]:
        return {"confusion": carry.confusion, "missing_steps": carry.missing, "evidence_bits": carry.bits,
                "evidence_steps": carry.bit_steps, "n_changes": carry.n_changes,
                "change_state": carry.change_state, "delay_steps": carry.delay_steps}


def make_adaptive_policy(dirs: dict[str, Path], cfg: Config, driver: str | None = None) -> Any:
    """A factory ``(env, params) -> AdaptivePolicy`` for :class:`~attend_jax.eval.protocol.Protocol`: loads each
    distinct folder of the set once, checks its actor against the numpy forward pass on reset observations
    and the channels it reads against the env's observation.  ``driver``: a baseline name
    (:data:`attend_jax.eval.protocol.BASELINES`) that drives instead of the set, for classifier tuning."""
    from attend_jax.runtime.runtime import RuntimeConfig

    def make(env: AttendEnv, params: EnvParams) -> AdaptivePolicy:
        shape = tuple(env.observation_shape)
        obs0, _ = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(jax.vmap(jax.random.key)(jnp.arange(4)), params)
        obs0 = np.asarray(obs0)
        order: list[Path] = []
        for name in STATE_DIRS:
            if dirs[name].resolve() not in [o.resolve() for o in order]:
                order.append(dirs[name])
        actors = []
        for d in order:
            meta, apply = exported_actor(d)
            want = tuple(meta["input"]["shape"])
            ch = None
            if want != shape:
                # the set's env has the ego-motion channel (index 3, after the three maps); this policy has not
                if not (env.static.ego_motion and not meta["input"].get("ego_motion")
                        and want == (shape[0] - 1, *shape[1:])):
                    raise ConfigError(f"{d}: policy input shape {want} does not match the set's observation {shape}")
                ch = tuple(i for i in range(shape[0]) if i != 3)
            check_against_numpy(d, apply, obs0 if ch is None else obs0[:, list(ch)])
            actors.append((apply, ch))
        res = [o.resolve() for o in order]
        state_actor = [res.index(dirs[name].resolve()) for name in STATE_DIRS]
        rt = RuntimeConfig()
        tables = runtime_tables(cfg.classifier.emission, cfg.classifier.switch_prob)
        return AdaptivePolicy(actors, state_actor, ClassifierParams(),
                              HmmParams.from_tables(tables, float(cfg.env.dt)), cfg.classifier.temporal,
                              rt.max_track_range_m, rt.max_track_speed_mps,
                              None if driver is None else batch_policy_for(driver, env, params))

    return make


# -- the report ----------------------------------------------------------------------------------------------


def _stats(x: np.ndarray) -> dict[str, float | None]:
    if not x.size:
        return {"mean_s": None, "median_s": None, "max_s": None}
    return {"mean_s": float(np.mean(x)), "median_s": float(np.median(x)), "max_s": float(np.max(x))}


def evidence_rates(per_case: dict[str, Any], prior_count: float = 1.0) -> dict[str, list[float]]:
    """Per true state, (n(bit) + prior) / (n + 2 prior) of the cascade's bits [moving, low, talk] over the run's
    steps with a usable target: :func:`attend_jax.classify.hmm_np.fit_emissions` from the run's counts."""
    bits = np.asarray(per_case["evidence_bits"], np.float64).sum(0)  # (4, 3)
    n = np.asarray(per_case["evidence_steps"], np.float64).sum(0)  # (4,)
    p = (bits + prior_count) / (n[:, None] + 2.0 * prior_count)
    return {s: [round(float(x), 4) for x in p[i]] for i, s in enumerate(STATE_LABELS)}


def summarise_adaptive(per_case: dict[str, Any], dt: float) -> dict[str, Any]:
    """The adaptive run's sections of the report (module docstring), from :func:`rollout_from`'s arrays."""
    pc = jax.device_get(per_case)
    conf = np.asarray(pc["confusion"], np.int64).sum(0)  # (4, 5)
    rows = conf.sum(1)
    cols = [*STATE_LABELS, "none"]
    acc = {s: (float(conf[i, i] / rows[i]) if rows[i] else None) for i, s in enumerate(STATE_LABELS)}
    total = int(rows.sum())
    n = np.asarray(pc["n_changes"])
    cs, ds = np.asarray(pc["change_state"]), np.asarray(pc["delay_steps"])
    used = cs >= 0

    # a change that was not the episode's last was superseded by the next one; the last one by the episode's end
    later = np.arange(MAX_CHANGES)[None, :] < (np.minimum(n, MAX_CHANGES) - 1)[:, None]

    def delays(sel: np.ndarray) -> dict[str, Any]:
        d = ds[sel]
        ok = d[d >= 0] * dt
        never = sel & (ds < 0)
        return {"changes": int(sel.sum()), "switched": int(ok.size), "never": int(sel.sum() - ok.size),
                "never_superseded": int((never & later).sum()), "never_episode_ended": int((never & ~later).sum()),
                **_stats(ok)}

    return {
        "classification": {
            "states": cols, "confusion": {s: {c: int(conf[i, j]) for j, c in enumerate(cols)}
                                          for i, s in enumerate(STATE_LABELS)},
            "accuracy_by_state": acc,
            "accuracy_total": float(np.trace(conf[:, :4]) / total) if total else None,
            "steps": total, "target_missing_steps": int(np.asarray(pc["missing_steps"]).sum()),
            # P(test bit | true state) measured in this run (moving, low, talk), the HMM's emission model:
            # attend_jax.classify.hmm_np.fit_emissions' Laplace-smoothed counts over the steps with a target track
            "evidence_rates": evidence_rates(pc),
        },
        "switch_delays": {
            **{s: delays(used & (cs == i)) for i, s in enumerate(STATE_LABELS)},
            "all": delays(used), "overflow": int(np.maximum(n - MAX_CHANGES, 0).sum()),
        },
    }


_ADAPTIVE: dict[tuple, Protocol] = {}


def evaluate_adaptive(dirs: dict[str, Path], cfg: Config, world: str | None = None, trials: int = 100,
                      max_steps: int | None = None, chunk: int = 50, mp: MetricParams = DEFAULT_METRICS,
                      first_case: int = 0, driver: str | None = None) -> tuple[dict[str, Any], dict[str, float]]:
    """Run the adaptive protocol on cases first_case .. first_case + trials - 1 (report, timing [s]), as
    :func:`attend_jax.eval.protocol.evaluate` (``first_case`` >= 10,000: tuning cases, :func:`main`; ``driver``:
    see :func:`make_adaptive_policy`, reported)."""
    label = "set:" + ",".join(f"{n}={dirs[n]}" for n in STATE_DIRS)
    key = (label, cfg, str(world or cfg.env.test_world), max_steps, int(chunk), mp, driver)
    if key not in _ADAPTIVE:
        _ADAPTIVE[key] = Protocol(label, cfg, world, max_steps, chunk, mp,
                                  make_policy=make_adaptive_policy(dirs, cfg, driver))
    proto = _ADAPTIVE[key]
    c0 = proto.compile_s
    t0 = time.perf_counter()
    per_case = proto.run(*proto.reset(first_case + jnp.arange(trials, dtype=jnp.int32)))
    total = time.perf_counter() - t0
    report = adaptive_report(proto, per_case, dirs)
    if first_case:
        report["first_case"] = int(first_case)
    if driver:
        report["driver"] = driver
    return report, {"compile_s": proto.compile_s - c0, "run_s": total - (proto.compile_s - c0)}


def adaptive_report(proto: Protocol, per_case: dict[str, Any], dirs: dict[str, Path]) -> dict[str, Any]:
    """The protocol's report of ``proto`` with the adaptive case-list tag and the adaptive sections."""
    from attend_jax.eval.metrics import summarise_protocol

    dt = float(proto.cfg.env.dt)
    trials = int(np.asarray(per_case["length"]).size)
    return {
        "policy": "policy-set", "policies": {n: str(dirs[n]) for n in STATE_DIRS},
        "scenario": proto.cfg.env.user_state, "world": proto.env.world.name, "stress": None, "crowd_replay": None,
        "case_list_version": case_list_version(proto.cfg, proto.world_path, trials, tag=ADAPTIVE_TAG),
        "backend": proto.cfg.sim.backend, "max_steps": proto.max_steps,
        **summarise_protocol(per_case, dt), **summarise_adaptive(per_case, dt),
    }


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m attend_jax.eval.adaptive --fit``: the adaptive run on tuning cases (>= 10,000, never the
    protocol's) with the given set, printing the classification sections and the measured emission table
    (``classification.evidence_rates``, the source of :data:`attend_jax.classify.hmm_np.SIM_P_BITS`)."""
    import argparse

    from attend_jax.cli.common import run_cli
    from attend_jax.eval.rollout import FIRST_TUNING_CASE

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--fit", action="store_true", required=True)
    ap.add_argument("--policy-set", default="policies")
    ap.add_argument("--state-policy", action="append", default=[])
    ap.add_argument("--trials", type=int, default=64)
    ap.add_argument("--first-case", type=int, default=FIRST_TUNING_CASE)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--driver", default=None, choices=["dwa", "geometric"],
                    help="a baseline drives the robot while the classifier is measured (else the set drives)")
    args = ap.parse_args(argv)

    def go() -> None:
        if args.first_case < FIRST_TUNING_CASE:
            raise ConfigError(f"--first-case: tuning uses cases >= {FIRST_TUNING_CASE}, got {args.first_case}")
        dirs = policy_set_dirs(args.policy_set, args.state_policy)
        cfg = adaptive_config(dirs, None, "combined", args.set)
        report, _ = evaluate_adaptive(dirs, cfg, trials=args.trials, first_case=args.first_case, driver=args.driver)
        keep = ("goal", "collision", "lost", "time_limit", "classification", "switch_delays",
                "preferred_zone_frac_by_state")
        print(json.dumps({k: report[k] for k in keep}, indent=1))

    run_cli(go)


if __name__ == "__main__":
    main()
