"""The adaptive run (issue 21, item 5): the JAX classifier + policy switch of ``attend_jax.eval.adaptive`` against the
numpy robot runtime (``attend_jax.runtime.AttendantRuntime``, as ``scripts/attend.py`` drives it), step by step;
its counts against the traced classifications; the policy-set errors; the report's sections.

Oracle: the runtime is separate code (numpy cascade, float64 HMM, numpy observations and actor, the numpy
safety layer).  Both get the same inputs, the detector's report of each step (``attend_demo.runtime_tracks``)
and the scan, and must make the same choices: the same classified state on every step and the same command.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from attend_jax.agents.networks import Actor, get_spec
from attend_jax.config import ConfigError
from attend_jax.eval import adaptive
from attend_jax.eval.adaptive import MAX_CHANGES, adaptive_config, policy_set_dirs
from attend_jax.eval.protocol import Protocol
from attend_jax.eval.rollout import case_step_keys
from attend_jax.policy_io.format import export_policy
from attend_jax.runtime import AttendantRuntime, PolicyRunner, RuntimeConfig
from attend_jax.user_state import UserState
from attend_jax.viz.attend_demo import runtime_tracks

RES = 25  # cells: small maps keep the test fast


def _export(out: Path, state: str, seed: int, ego: bool, acc: tuple[float, float] | None = None) -> None:
    """A random ``pool_mlp`` actor (flax init, last layer scaled up so that it steers), exported for ``state``."""
    shape = (4 if ego else 3, RES, RES)
    spec = get_spec("pool_mlp", shape)
    params = Actor(spec).init(jax.random.key(seed), jnp.zeros((1, *shape)))
    params = jax.tree_util.tree_map_with_path(
        lambda path, x: x * 200.0 if "out" in jax.tree_util.keystr(path) else x, params)
    cfg = SimpleNamespace(
        train=SimpleNamespace(network="pool_mlp"),
        obs=SimpleNamespace(resolution=RES, window_m=2.5, ego_mark_m=0.1, ego_segments=5, t_pred_s=1.0,
                            route_hint=False, route_hint_m=0.0),
        robot=SimpleNamespace(v_max=1.2, w_max=math.pi / 2, radius=0.3, acc_v_max=acc[0] if acc else 0.0,
                              acc_w_max=acc[1] if acc else 0.0),
        env=SimpleNamespace(user_state=state))
    export_policy(out, spec, jax.device_get(params), cfg, shape, "ldm")


@pytest.fixture(scope="module")
def policy_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("set")
    _export(root / "walk", "walk", 0, ego=False)
    _export(root / "stand", "stand", 1, ego=False)
    _export(root / "sit", "sit", 2, ego=True, acc=(1.5, 3.0))
    _export(root / "talk", "talk", 3, ego=True, acc=(2.0, 2.5))
    return root


def test_policy_set_errors_name_the_missing_folder(tmp_path: Path, policy_set: Path) -> None:
    part = tmp_path / "part"
    for name in ("walk", "sit"):
        (part / name).mkdir(parents=True)
        for f in ("policy.json", "policy.npz"):
            (part / name / f).write_bytes((policy_set / name / f).read_bytes())
    with pytest.raises(FileNotFoundError, match=r"no policy for 'stand' \(.*part/stand/policy.json is missing"):
        policy_set_dirs(str(part))
    with pytest.raises(ConfigError, match="--state-policy 'jog=x'"):
        policy_set_dirs(str(part), ["jog=x"])
    dirs = policy_set_dirs(str(part), [f"stand={part / 'walk'}", f"talk={part / 'sit'}"])
    assert dirs["stand"] == part / "walk" and dirs["talk"] == part / "sit"


def test_config_takes_the_sets_map_spec_and_tightest_limits(policy_set: Path) -> None:
    cfg = adaptive_config(policy_set_dirs(str(policy_set)))
    assert cfg.env.user_state == "combined" and cfg.env.designated_route and cfg.robot.safety_layer
    assert (cfg.obs.resolution, cfg.obs.ego_motion) == (RES, True)
    assert (cfg.robot.acc_v_max, cfg.robot.acc_w_max) == (1.5, 2.5)  # per component, as the runtime takes them
    assert cfg.perception.tracker == "kalman"  # configs/combined.yaml: the tracker the classifier needs


#: talk-scenario seeds whose user reaches its partner early (the talking starts at steps 65-72)
CASES = (12, 30, 26)
STEPS = 100


@pytest.fixture(scope="module")
def traced(policy_set: Path) -> dict:
    """The adaptive policy of the protocol stepped on CASES for STEPS steps, recording each step's inputs and
    choices; episode ends are ignored (the inputs stay valid), so every step is compared."""
    dirs = policy_set_dirs(str(policy_set))
    # the talk scenario with a short talk: walking, stopping, talking and walking on within STEPS at these seeds
    cfg = adaptive_config(dirs, scenario="talk", overrides=("env.crowd_min=3", "env.crowd_max=5", "env.max_people=6",
                                                            "scenario.talk_min_s=2.0", "scenario.talk_max_s=3.0"))
    proto = Protocol("set", cfg, max_steps=STEPS, make_policy=adaptive.make_adaptive_policy(dirs, cfg))
    pol, env, params = proto.batch_policy, proto.env, proto.params
    keys, obs, states = proto.reset(jnp.asarray(CASES, jnp.int32))
    core = jax.vmap(env._step_core, in_axes=(0, 0, 0, None))

    @jax.jit
    def step(t: jax.Array, obs: jax.Array, states: object, carry: object) -> tuple:
        live = jnp.ones((len(CASES),), bool)
        action, carry = pol.act(obs, states, carry, live)
        obs, new, *_ = core(case_step_keys(keys, t), states, action, params)
        return obs, new, carry

    carry = pol.init(len(CASES))
    rec = []
    for t in range(STEPS):
        before = jax.device_get(states)
        obs, states, carry = step(jnp.int32(t), obs, states, carry)
        rec.append((before, np.asarray(carry.state), np.asarray(states.robot.cmd)))
    per_case = proto.run(*proto.reset(jnp.asarray(CASES, jnp.int32)))
    return {"rec": rec, "dirs": dirs, "cfg": cfg, "per_case": jax.device_get(per_case), "carry": carry}


def test_classified_states_and_commands_equal_the_numpy_runtime(traced: dict) -> None:
    dirs, dt = traced["dirs"], float(traced["cfg"].env.dt)
    seen_states, policies_used = set(), set()
    for i in range(len(CASES)):
        # the runtime with its defaults: the classifier settings must be the adaptive run's by default
        rt = AttendantRuntime({n: PolicyRunner.load(d) for n, d in dirs.items()}, RuntimeConfig())
        for t, (st, cls, cmd) in enumerate(traced["rec"]):
            s = jax.tree.map(lambda x, i=i: x[i], st)
            got_cmd, got_state, info = rt.step(np.asarray(s.ranges), runtime_tracks(s.tracks.report, s.robot.pose), 0,
                                               t * dt)
            want = None if cls[i] < 0 else UserState(int(cls[i]))
            assert got_state == want, (CASES[i], t, got_state, want, info)
            np.testing.assert_allclose(got_cmd, cmd[i], atol=2e-4, err_msg=f"case {CASES[i]} step {t} {info}")
            seen_states.add(want)
            policies_used.add(info["policy"])
    # the comparison exercised the switch: more than one state and policy, with and without the ego channel
    assert len(seen_states - {None}) >= 2, seen_states
    assert {"walk", "talk"} <= policies_used, policies_used


def _counts(true: np.ndarray, cls: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """The confusion matrix (4, 5) and [(new state, delay in steps or -1)] per change, by their definitions."""
    conf = np.zeros((4, 5), int)
    np.add.at(conf, (true, np.where(cls >= 0, cls, 4)), 1)
    changes = [t for t in range(1, true.size) if true[t] != true[t - 1]]
    out = []
    for j, t0 in enumerate(changes):
        end = changes[j + 1] if j + 1 < len(changes) else true.size
        hit = next((t for t in range(t0, end) if cls[t] == true[t0]), None)
        out.append((int(true[t0]), -1 if hit is None else hit - t0))
    return conf, out


def test_counts_follow_their_definitions(traced: dict) -> None:
    """The classifier's counts over the traced steps (all live) and the protocol rollout's (masked, chunked, up to
    each episode's end) against the definitions applied to the traced classifications."""
    pc, rec, carry = traced["per_case"], traced["rec"], jax.device_get(traced["carry"])
    true = np.array([np.asarray(r[0].target.user_state) for r in rec])  # (T, K)
    cls = np.array([r[1] for r in rec])
    n_changes = 0
    for i in range(len(CASES)):
        conf, changes = _counts(true[:, i], cls[:, i])
        np.testing.assert_array_equal(carry.confusion[i], conf)
        assert int(carry.n_changes[i]) == len(changes) <= MAX_CHANGES
        for j, (state, delay) in enumerate(changes):
            assert (int(carry.change_state[i, j]), int(carry.delay_steps[i, j])) == (state, delay)
        n_changes += len(changes)
        n = int(pc["length"][i])
        conf, changes = _counts(true[:n, i], cls[:n, i])
        np.testing.assert_array_equal(pc["confusion"][i], conf)
        assert [(int(a), int(b)) for a, b in zip(pc["change_state"][i], pc["delay_steps"][i], strict=True)
                if a >= 0] == changes
    assert n_changes >= 3  # walking -> standing / talking -> walking happened within the traced steps


def test_report_has_the_protocol_columns_and_the_adaptive_sections(traced: dict, policy_set: Path) -> None:
    from attend_jax.eval.metrics import summarise_protocol

    pc = traced["per_case"]
    sec = adaptive.summarise_adaptive(pc, 0.1)
    conf = sec["classification"]["confusion"]
    assert sum(sum(r.values()) for r in conf.values()) == int(np.sum(pc["length"])) == sec["classification"]["steps"]
    assert set(sec["switch_delays"]) == {"walking", "standing", "sitting", "talking", "all", "overflow"}
    d = sec["switch_delays"]["all"]
    assert d["changes"] == d["switched"] + d["never"] and d["never"] == d["never_superseded"] + d["never_episode_ended"]
    assert d["changes"] == int(np.sum(pc["n_changes"]))
    base = summarise_protocol(pc, 0.1)
    assert set(base["preferred_zone_frac_by_state"]) == {"walking", "standing", "sitting", "talking"}
    assert base["preferred_zone_frac"] == pytest.approx(
        np.sum(pc["zone_steps_by_state"]) / max(np.sum(pc["state_steps"]), 1))
    rates = sec["classification"]["evidence_rates"]
    assert all(0.0 < p < 1.0 for r in rates.values() for p in r)


def test_cli_missing_state_is_one_line_exit_2(tmp_path: Path, policy_set: Path, capsys: pytest.CaptureFixture) -> None:
    from attend_jax.cli.evaluate import main

    part = tmp_path / "part"
    (part / "walk").mkdir(parents=True)
    for f in ("policy.json", "policy.npz"):
        (part / "walk" / f).write_bytes((policy_set / "walk" / f).read_bytes())
    with pytest.raises(SystemExit) as e:
        main(["--policy-set", str(part), "--trials", "2"])
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and "\n" not in err and "no policy for 'stand'" in err, err
