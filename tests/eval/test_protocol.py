"""Evaluation protocol: zone geometry by hand, the report from hand-made per-case arrays, case-list versions,
the exported actor against the numpy forward pass, and short protocol runs (determinism, outcome counts, a
hand-placed collision, metrics against a host-stepped numpy oracle)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from attend_jax.agents.networks import Actor, get_spec
from attend_jax.config import load_config
from attend_jax.eval.cases import case_list_version
from attend_jax.eval.metrics import MetricParams, in_preferred_zone, summarise_protocol
from attend_jax.eval.protocol import Protocol, evaluate, get_protocol, protocol_config
from attend_jax.policy_io.format import export_policy, load_policy, run_policy
from attend_jax.policy_io.load import exported_actor
from attend_jax.user_state import UserState

ROOT = Path(__file__).resolve().parents[2]
ENV2 = "configs/worlds/env2.yaml"
MP = MetricParams()


def _zone(state: int, x: float, y: float, target_yaw: float = 0.0) -> bool:
    """Zone test with the robot at (x, y) in the target's frame; the target at (3, -2) facing target_yaw."""
    c, s = math.cos(target_yaw), math.sin(target_yaw)
    t = np.array([3.0, -2.0])
    world = t + np.array([c * x - s * y, s * x + c * y])
    return bool(in_preferred_zone(jnp.int32(state), jnp.asarray(world, jnp.float32), jnp.asarray(t, jnp.float32),
                                  jnp.float32(target_yaw), MP))


@pytest.mark.parametrize("yaw", [0.0, 2.0])
def test_preferred_zone_hand_points(yaw):
    for st in (UserState.WALKING, UserState.STANDING):
        assert _zone(st, -0.2, 0.7, yaw) and _zone(st, -0.2, -0.7, yaw)
        assert _zone(st, -0.2 + 0.49, 0.7, yaw) and not _zone(st, -0.2 + 0.51, 0.7, yaw)
        assert not _zone(st, 0.0, 0.0, yaw) and not _zone(st, 1.0, 0.0, yaw)  # on / in front of the target
    r = 1.3
    for ang in (45.0, -45.0, 45.0 + 29.0, -45.0 - 29.0):
        a = math.radians(ang)
        assert _zone(UserState.SITTING, r * math.cos(a), r * math.sin(a), yaw)
    a = math.radians(45.0 + 31.0)
    assert not _zone(UserState.SITTING, r * math.cos(a), r * math.sin(a), yaw)
    a = math.radians(45.0)
    assert _zone(UserState.SITTING, 1.59 * math.cos(a), 1.59 * math.sin(a), yaw)
    assert not _zone(UserState.SITTING, 1.61 * math.cos(a), 1.61 * math.sin(a), yaw)
    assert not _zone(UserState.SITTING, -0.2, 0.7, yaw)  # the walking lobe is not the sitting zone
    assert _zone(UserState.TALKING, 0.0, 1.0, yaw) and _zone(UserState.TALKING, 0.0, -0.75, yaw)
    assert not _zone(UserState.TALKING, 0.0, -0.65, yaw) and not _zone(UserState.TALKING, 1.0, 0.0, yaw)
    a = math.radians(-90.0 - 29.0)
    assert _zone(UserState.TALKING, math.cos(a), math.sin(a), yaw)


def _per_case() -> dict:
    f = lambda *v: np.array(v, np.float32)  # noqa: E731
    b = lambda *v: np.array(v, bool)  # noqa: E731
    terms = {"relative_position": f(1, 2, 3, 6), "trans_acc": f(0, -1, 0, -3), "rot_acc": f(0, 0, -4, 0),
             "heading": f(-1, 0, 0, -3), "episode_end": f(0, -10, -10, 0)}
    return {
        "return": f(0, -9, -11, 0), "length": np.array([100, 20, 5, 451], np.int32), "ended": b(1, 1, 1, 0),
        "success": b(1, 0, 0, 0), "collision": b(0, 1, 1, 0), "lost": b(0, 0, 1, 0), "time_limit": b(0, 0, 0, 0),
        "reward_terms": terms, "min_dist_m": f(1.0, 0.5, np.inf, 2.0), "min_clearance_m": f(0.45, -0.05, np.inf, 1.45),
        "intrusions": np.array([1, 2, 0, 0], np.int32), "intrusion_steps": np.array([10, 20, 0, 0], np.int32),
        "zone_steps": np.array([50, 0, 5, 233], np.int32), "jerk_abs": np.tile(f(1.0, 2.0), (4, 1)) * 144,
        "collision_with": np.array([0, 2, 1, 0], np.int32), "lost_outrun": b(0, 0, 1, 0),
        "lost_in_window": b(0, 0, 1, 0), "end_phase": np.array([4, 0, 5, -1], np.int32),
        "target_excess_mps": f(-0.3, -0.05, 0.2, 0.0),
    }


def test_zone_share_per_true_state_from_hand_made_counts():
    pc = {**_per_case(), "zone_steps_by_state": np.array([[40, 10, 0, 0], [0, 0, 0, 0], [5, 0, 0, 0], [100, 0, 133, 0]],
                                                        np.int32),
          "state_steps": np.array([[80, 20, 0, 0], [20, 0, 0, 0], [5, 0, 0, 0], [300, 0, 151, 0]], np.int32)}
    z = summarise_protocol(pc, dt=0.1)["preferred_zone_frac_by_state"]
    assert z == {"walking": pytest.approx(145 / 405), "standing": pytest.approx(0.5),
                 "sitting": pytest.approx(133 / 151), "talking": None}  # no step talking: None, not 0
    assert summarise_protocol(_per_case(), dt=0.1)["preferred_zone_frac_by_state"] == {}  # counts not recorded


def test_summary_from_hand_made_cases():
    r = summarise_protocol(_per_case(), dt=0.1)
    assert (r["trials"], r["goal"], r["collision"], r["lost"], r["collision_and_lost"]) == (4, 1, 2, 1, 1)
    assert (r["time_limit"], r["unfinished"]) == (0, 1)
    assert r["avg_duration_s"] == pytest.approx(10.0)
    assert r["avg_duration_all_s"] == pytest.approx((10.0 + 2.0 + 0.5 + 45.1) / 4)
    assert r["avg_reward"] == pytest.approx({"total": -5.0, "relative_position": 3.0, "trans_acc": -1.0,
                                             "rot_acc": -1.0, "heading": -1.0, "episode_end": -5.0})
    assert r["min_dist_others_m"] == pytest.approx({"mean_of_episode_min": 3.5 / 3, "overall_min": 0.5})
    assert r["min_clearance_others_m"]["overall_min"] == pytest.approx(-0.05)
    assert r["intrusions_per_min"] == pytest.approx(3 / (57.6 / 60.0))
    assert r["intrusion_time_frac"] == pytest.approx(30 / 576)
    assert r["preferred_zone_frac"] == pytest.approx(288 / 576)
    assert r["mean_abs_jerk"] == pytest.approx({"linear_m_s3": 1.0, "angular_rad_s3": 2.0})
    assert r["collision_with"] == {"target": 1, "other": 1, "static": 0}
    assert r["lost_target_faster_than_robot"] == 1 and r["lost_target_in_window"] == 1
    zero = dict.fromkeys(("walk", "turn", "dwell", "stand_up", "done", "walk_on"), 0)
    assert r["failures_by_phase"] == {"collision": {**zero, "walk": 1, "walk_on": 1}, "lost": {**zero, "walk_on": 1}}
    # desired speed - v_max: -0.3 slower; -0.05 and 0.0 (the top of the band counts as near) near; 0.2 faster
    assert r["by_target_speed"] == {"near_band_mps": 0.1, "slower": {"trials": 1, "goal": 1, "collision": 0, "lost": 0},
                                    "near": {"trials": 2, "goal": 0, "collision": 1, "lost": 0},
                                    "faster": {"trials": 1, "goal": 0, "collision": 1, "lost": 1}}
    json.dumps(r, allow_nan=False)


def test_no_goal_gives_null_duration():
    pc = _per_case()
    pc["success"] = np.zeros(4, bool)
    assert summarise_protocol(pc, dt=0.1)["avg_duration_s"] is None


def test_case_list_version_names_what_shapes_the_episodes():
    cfg = load_config(ROOT / "configs/walk.yaml")
    v = case_list_version(cfg, ENV2, 500)
    assert v.startswith("cases-v3-walk-n500-") and v == case_list_version(cfg, ENV2, 500)
    assert v != case_list_version(cfg, ENV2, 499)
    assert v != case_list_version(cfg, "configs/worlds/env1.yaml", 500)
    assert v != case_list_version(load_config(ROOT / "configs/walk.yaml", ["people.radius=0.3"]), ENV2, 500)
    assert case_list_version(load_config(ROOT / "configs/sit.yaml"), ENV2, 500).startswith("cases-v3-sit-")
    # what a policy sees or how it is scored does not change the cases
    assert v == case_list_version(load_config(ROOT / "configs/walk.yaml", ["obs.kind=lid", "reward.w_heading=2.0",
                                                                           "env.world=configs/worlds/env2.yaml"]),
                                  ENV2, 500)


@pytest.mark.parametrize("network, obs_shape", [("mlp", (11,)), ("conv_small", (3, 25, 25))])
def test_exported_actor_matches_numpy_forward(tmp_path, network, obs_shape):
    cfg = load_config(None, [f"train.network={network}"])
    spec = get_spec(network, obs_shape)
    obs = np.random.default_rng(1).uniform(0.0, 1.4, (5, *obs_shape)).astype(np.float32)
    params = Actor(spec).init(jax.random.PRNGKey(2), obs[:1])
    params = jax.tree_util.tree_map_with_path(  # out of tanh's linear range
        lambda p, x: x * 300.0 if "out" in jax.tree_util.keystr(p) else x, params)
    export_policy(tmp_path, spec, jax.device_get(params), cfg, obs_shape, "lid" if len(obs_shape) == 1 else "ldm")
    meta, apply = exported_actor(tmp_path)
    got = np.asarray(jax.jit(apply)(jnp.asarray(obs)))
    assert np.abs(got).max() > 0.05
    np.testing.assert_allclose(got, run_policy(*load_policy(tmp_path), obs), atol=1e-5)


def test_protocol_config_from_policy_json(tmp_path):
    (tmp_path / "policy.json").write_text(json.dumps(
        {"input": {"obs_kind": "lm", "shape": [3, 38, 38], "resolution": 38, "window_m": 2.5}, "user_state": "talk"}))
    cfg = protocol_config(str(tmp_path))
    assert (cfg.env.user_state, cfg.obs.kind, cfg.obs.resolution) == ("talk", "lm", 38)
    assert (cfg.obs.window_m, cfg.obs.t_pred_s) == (2.5, 1.0)
    # the map's window and the capsules' horizon come from the policy (the numpy runtime reads them too)
    (tmp_path / "policy.json").write_text(json.dumps(
        {"input": {"obs_kind": "ldm", "shape": [3, 50, 50], "resolution": 50, "window_m": 4.0, "t_pred_s": 2.0},
         "user_state": "walk"}))
    cfg = protocol_config(str(tmp_path))
    assert (cfg.obs.window_m, cfg.obs.t_pred_s) == (4.0, 2.0)
    (tmp_path / "policy.json").write_text(json.dumps(
        {"input": {"obs_kind": "lm", "shape": [3, 38, 38], "resolution": 38, "window_m": 2.5}, "user_state": "talk"}))
    assert protocol_config(str(tmp_path), scenario="sit").env.user_state == "sit"
    assert protocol_config("geometric").env.user_state == "walk"
    with pytest.raises(FileNotFoundError):
        protocol_config(str(tmp_path / "nowhere"))
    # an ego-motion policy trained behind an acceleration-limited controller is run the same way
    (tmp_path / "policy.json").write_text(json.dumps(
        {"input": {"obs_kind": "ldm", "shape": [4, 50, 50], "resolution": 50, "window_m": 2.5,
                   "ego_motion": {"front_m": 0.3, "mark_m": 0.08, "segments": 4, "t_pred_s": 1.0}},
         "action": {"acc_limits": [1.5, 3.0]}, "user_state": "walk"}))
    cfg = protocol_config(str(tmp_path))
    assert (cfg.obs.ego_motion, cfg.obs.ego_mark_m, cfg.obs.ego_segments) == (True, 0.08, 4)
    assert (cfg.robot.acc_v_max, cfg.robot.acc_w_max) == (1.5, 3.0)
    # a route-channel policy gets the route channel of its length
    (tmp_path / "policy.json").write_text(json.dumps(
        {"input": {"obs_kind": "ldm", "shape": [4, 50, 50], "resolution": 50, "window_m": 2.5,
                   "route_hint": {"length_m": 2.0}}, "user_state": "walk"}))
    cfg = protocol_config(str(tmp_path))
    assert (cfg.obs.route_hint, cfg.obs.route_hint_m, cfg.obs.ego_motion) == (True, 2.0, False)


# -- short protocol runs ---------------------------------------------------------------------------------------
K, STEPS = 3, 40


@pytest.fixture(scope="module")
def proto() -> Protocol:
    return get_protocol("geometric", protocol_config("geometric"), world=ENV2, max_steps=STEPS, chunk=20)


def test_same_seeds_same_numbers(proto):
    a = proto.report(proto.run(*proto.reset(jnp.arange(K))))
    b = proto.report(proto.run(*proto.reset(jnp.arange(K))))
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    keys = {"trials", "goal", "collision", "lost", "avg_duration_s", "avg_reward", "case_list_version"}
    assert keys <= set(a) and set(a["avg_reward"]) == {"total", "relative_position", "trans_acc", "rot_acc",
                                                       "heading", "episode_end"}
    assert a["trials"] == K and a["max_steps"] == STEPS
    # every case is accounted for exactly once (collision and lost may share a case)
    either = a["collision"] + a["lost"] - a["collision_and_lost"]
    assert a["goal"] + a["time_limit"] + either + a["unfinished"] == K
    c = proto.report(proto.run(*proto.reset(jnp.arange(1, K + 1))))
    assert c != a  # other seeds, other episodes


def test_robot_placed_on_a_person_collides_at_once(proto):
    keys, obs, states = proto.reset(jnp.arange(K))
    target = states.people.pos[0, 0]
    pose = states.robot.pose.at[0, :2].set(target + jnp.array([0.1, 0.0]))
    states = states.replace(robot=states.robot.replace(pose=pose))
    pc = jax.device_get(proto.run(keys, obs, states))
    assert bool(pc["collision"][0]) and int(pc["length"][0]) == 1 and bool(pc["ended"][0])
    assert int(pc["collision_with"][0]) == 1  # the target
    assert int(pc["end_phase"][0]) == 0  # walking (no dwell yet)
    # the user's desired speed against the robot's top speed, read from the reset states
    excess = np.asarray(states.people.desired_speed[:, 0]) - float(proto.params.physics.robot.v_max)
    np.testing.assert_allclose(pc["target_excess_mps"], excess, atol=1e-6)
    assert float(proto.params.physics.robot.v_max) == pytest.approx(1.2)
    assert pc["reward_terms"]["episode_end"][0] == pytest.approx(-10.0)
    assert not bool(pc["lost_in_window"][0])
    r = proto.report(pc)
    assert r["collision"] >= 1 and r["goal"] + r["time_limit"] + r["unfinished"] <= K - 1


def test_target_in_window_hand_points():
    # window 2.5 m, person radius 0.25 m: part of the disc is inside while |x|, |y| <= 1.5 m in the robot frame
    from attend_jax.sim.step import target_in_window

    sp = SimpleNamespace(window_m=5.0, lost_window_m=2.5, person_radius=0.25)  # the map's window does not count
    pose = jnp.array([1.0, 2.0, math.pi / 2])  # at (1, 2) facing +y: body x = world +y, body y = world -x
    for xy, want in (((1.0, 3.49), True), ((1.0, 3.51), False), ((1.0, 0.51), True), ((1.0, 0.49), False),
                     ((2.49, 2.0), True), ((-0.51, 2.0), False), ((2.4, 3.4), True), ((2.6, 3.4), False)):
        assert bool(target_in_window(pose, jnp.array(xy), sp)) is want, xy


def _oracle(proto: Protocol, case: int) -> dict:
    """Host loop over the env's jitted step core (one env, no vmap, no scan) and numpy metrics on its states
    with the constants written out: radii 0.30 / 0.25 m, personal space 0.45 m, dt 0.1 s, lobes (-0.2, +-0.7)."""
    env, params = proto.env, proto.params
    from attend_jax.viz.rollout import make_policy

    act = make_policy("geometric", env, params)
    core = jax.jit(env._step_core)  # the env's step before its auto-reset (env.step = this + a select)
    key = jax.random.key(case)
    obs, s = jax.jit(env.reset)(key, params)
    r_robot, r_person, dt = 0.30, 0.25, 0.1
    out = {"return": 0.0, "length": 0, "terms": {}, "min_clear": np.inf, "intrusions": 0, "zone": 0,
           "jerk": np.zeros(2), "flags": set()}

    def inside(st: object) -> np.ndarray:
        d = np.linalg.norm(np.asarray(st.people.pos[1:]) - np.asarray(st.robot.pose[:2]), axis=-1)
        return np.asarray(st.people.active[1:]) & (d - r_robot - r_person < 0.45), d - r_robot - r_person

    prev_in, _ = inside(s)
    prev_a = np.zeros(2)
    for t in range(STEPS):
        a = act(obs, s)
        obs, new, rew, term, trunc, info, _ = core(jax.random.fold_in(key, t + 1), s, a, params)
        out["return"] += float(rew)
        out["length"] += 1
        for n, v in info["reward_terms"].items():
            out["terms"][n] = out["terms"].get(n, 0.0) + float(v)
        now_in, clear = inside(new)
        act_m = np.asarray(new.people.active[1:])
        out["min_clear"] = min(out["min_clear"], float(clear[act_m].min()))
        out["intrusions"] += int(np.sum(now_in & ~prev_in))
        prev_in = now_in
        # zone by hand: the robot in the target's frame
        tp, ty = np.asarray(new.people.pos[0]), float(new.people.yaw[0])
        dxy = np.asarray(new.robot.pose[:2]) - tp
        x, y = math.cos(ty) * dxy[0] + math.sin(ty) * dxy[1], -math.sin(ty) * dxy[0] + math.cos(ty) * dxy[1]
        if int(new.target.user_state) in (UserState.WALKING, UserState.STANDING):
            z = min(math.hypot(x + 0.2, y - 0.7), math.hypot(x + 0.2, y + 0.7)) <= 0.5
        else:
            raise AssertionError("walk scenario: expected a walking/standing target")
        out["zone"] += int(z)
        acc = (np.asarray(new.robot.cmd, np.float64) - np.asarray(new.robot.prev_cmd, np.float64)) / dt
        out["jerk"] += np.abs(acc - prev_a) / dt
        prev_a = acc
        for o in ("success", "collision", "lost", "time_limit"):
            if bool(info[o]):
                out["flags"].add(o)
        if bool(info["lost"]):  # the target's disc in the 2.5 m window, by hand
            rp = np.asarray(new.robot.pose)
            d = np.asarray(new.people.pos[0]) - rp[:2]
            bx = math.cos(rp[2]) * d[0] + math.sin(rp[2]) * d[1]
            by = -math.sin(rp[2]) * d[0] + math.cos(rp[2]) * d[1]
            if max(abs(bx), abs(by)) <= 1.25 + r_person:
                out["flags"].add("lost_in_window")
        if bool(term) or bool(trunc):
            break
        s = new
    return out


@pytest.mark.slow
def test_metrics_match_host_loop_oracle(proto):
    pc = jax.device_get(proto.run(*proto.reset(jnp.arange(K))))
    for i in range(K):
        o = _oracle(proto, i)
        assert int(pc["length"][i]) == o["length"]
        assert {f for f in ("success", "collision", "lost", "time_limit", "lost_in_window") if pc[f][i]} == o["flags"]
        assert float(pc["return"][i]) == pytest.approx(o["return"], rel=1e-4, abs=1e-3)
        for n, v in o["terms"].items():
            assert float(pc["reward_terms"][n][i]) == pytest.approx(v, rel=1e-4, abs=1e-3)
        assert float(pc["min_clearance_m"][i]) == pytest.approx(o["min_clear"], abs=1e-5)
        assert int(pc["intrusions"][i]) == o["intrusions"]
        assert int(pc["zone_steps"][i]) == o["zone"]
        np.testing.assert_allclose(np.asarray(pc["jerk_abs"][i]), o["jerk"], rtol=1e-3, atol=1e-2)


@pytest.mark.slow
def test_script_json_is_reproducible():
    cmd = [sys.executable, str(ROOT / "scripts/evaluate.py"), "--policy", "geometric", "--trials", "2",
           "--max-steps", "15", "--chunk", "5", "--json"]
    outs = [subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600) for _ in range(2)]
    for o in outs:
        assert o.returncode == 0, o.stderr
    assert outs[0].stdout == outs[1].stdout
    rep = json.loads(outs[0].stdout)
    assert rep["trials"] == 2 and rep["case_list_version"].startswith("cases-v3-walk-n2-")
    bad = subprocess.run([sys.executable, str(ROOT / "scripts/evaluate.py"), "--policy", "/nonexistent"],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert bad.returncode == 2 and bad.stderr.startswith("error:")


def test_evaluate_reuses_the_compiled_protocol(proto):
    # compile the fixture's programs for K cases here (other tests may run on another xdist worker)
    ref = proto.report(proto.run(*proto.reset(jnp.arange(K))))
    cfg = protocol_config("geometric")
    r1, t1 = evaluate("geometric", cfg, world=ENV2, trials=K, max_steps=STEPS, chunk=20)
    assert t1["compile_s"] == 0.0  # same program as the fixture's
    assert r1 == ref


def test_collision_kind_hand_placed():
    from attend_jax.env.env import make_env
    from attend_jax.eval.metrics import COLLISION_KINDS
    from attend_jax.sim.step import collision_kind

    cfg = protocol_config("geometric")
    env, params = make_env(cfg, ENV2)
    _, st = jax.jit(env.reset)(jax.random.key(0), params)
    # only the target is active, 2 m from the robot's test spot in the plaza
    st = st.replace(people=st.people.replace(active=jnp.arange(st.people.active.shape[0]) == 0,
                                             pos=st.people.pos.at[0].set(jnp.array([17.0, 20.0]))))
    w, ph = params.physics.world, params.physics
    kind = jax.jit(lambda s: collision_kind(s.robot.pose, s.people, s.discs, ph))

    def at(xy, person=None):
        ppl = st.people
        if person is not None:
            ppl = ppl.replace(pos=ppl.pos.at[person].set(jnp.asarray(xy) + jnp.array([0.5, 0.0])),
                              active=ppl.active.at[person].set(True))
        return st.replace(robot=st.robot.replace(pose=jnp.array([xy[0], xy[1], 0.0], jnp.float32)), people=ppl)

    # far from everything in the plaza, then 0.5 m from the target / from person 1 (radii sum 0.55)
    free = at([17.0, 18.0])
    assert COLLISION_KINDS[int(kind(free))] == "none"
    assert COLLISION_KINDS[int(kind(at([17.0, 18.0], person=0)))] == "target"
    assert COLLISION_KINDS[int(kind(at([17.0, 18.0], person=1)))] == "other"
    # 0.2 m from the world's first wall segment
    a, b = np.asarray(w.walls[0, :2]), np.asarray(w.walls[0, 2:])
    mid = 0.5 * (a + b)
    n = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
    assert COLLISION_KINDS[int(kind(at(list(mid + 0.2 * n))))] == "static"


def test_in_training_eval_cases_are_tuning_seeds_on_the_protocol_route():
    """The trainers' evaluation cases (ev.training_case_ids) start at eval.first_case, none below 10,000, and
    on ev.eval_config's env they reset exactly as the protocol resets the same seeds (designated route); a
    first case below 10,000 is a config error naming the key.  The whole-episode check is the slow test below."""
    from attend_jax.config import ConfigError
    from attend_jax.env.env import make_env
    from attend_jax.eval import rollout as ev

    cfg = load_config("configs/walk.yaml", ["obs.kind=lid", f"eval.train_trials={K}"])
    ids = ev.training_case_ids(cfg)
    assert ids.shape == (K,) and int(ids.min()) >= 10_000 and int(ids[0]) == cfg.eval.first_case
    assert ev.eval_config(cfg).env.designated_route
    _, _, states = get_protocol("geometric", protocol_config("geometric"), world=ENV2, max_steps=STEPS).reset(ids)
    env, ep = make_env(ev.eval_config(cfg), cfg.env.test_world)
    _, st = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(jax.vmap(jax.random.key)(ids), ep)
    np.testing.assert_allclose(np.asarray(st.people.pos[:, 0]), np.asarray(states.people.pos[:, 0]))
    np.testing.assert_allclose(np.asarray(st.robot.pose), np.asarray(states.robot.pose))
    with pytest.raises(ConfigError, match=r"eval\.first_case"):
        ev.training_case_ids(load_config("configs/walk.yaml", ["eval.first_case=0"]))


@pytest.mark.slow
def test_in_training_eval_is_the_protocol_prefix(tmp_path, monkeypatch):
    """In-training evaluation (the trainers' rollout_cases on ev.eval_config's env) runs the protocol's episodes
    of its tuning seeds (>= 10,000).  The exported actor is checked against numpy once, on the first reset."""
    from attend_jax.env.env import make_env
    from attend_jax.eval import protocol as protocol_mod
    from attend_jax.eval import rollout as ev

    checked = []
    real_check = protocol_mod.check_against_numpy
    monkeypatch.setattr(protocol_mod, "check_against_numpy",
                        lambda d, apply, obs: checked.append(obs.shape) or real_check(d, apply, obs))

    cfg = load_config("configs/walk.yaml", ["obs.kind=lid", "train.network=mlp"])
    env, ep = make_env(ev.eval_config(cfg), cfg.env.test_world)
    spec = get_spec("mlp", tuple(env.observation_shape))
    actor = Actor(spec, env.action_size)
    params = actor.init(jax.random.PRNGKey(3), jnp.zeros((1, *env.observation_shape), jnp.float32))
    export_policy(tmp_path, spec, jax.device_get(params), cfg, tuple(env.observation_shape), "lid")
    ids = ev.training_case_ids(cfg, K)
    mine = jax.device_get(ev.rollout_cases(env, ep, actor.apply, params, ids, STEPS))
    proto = get_protocol(str(tmp_path), protocol_config(str(tmp_path)), world=ENV2, max_steps=STEPS, chunk=20)
    keys, obs, states = proto.reset(ids)
    assert checked == [(min(K, 4), *env.observation_shape)]
    proto.reset(ids)
    assert len(checked) == 1
    theirs = jax.device_get(proto.run(keys, obs, states))
    for k in ("length", "success", "collision", "lost", "ended"):
        np.testing.assert_array_equal(mine[k], theirs[k], err_msg=k)
    np.testing.assert_allclose(mine["return"], theirs["return"], rtol=1e-4, atol=1e-3)


def test_training_dynamics_differences_name_the_fields(tmp_path):
    """A policy's saved training config that differs from the protocol's in an episode field is reported
    (what evaluate.py prints as a note); the training-only fields (worlds, route) are not."""
    from attend_jax.config import load_config, save_config
    from attend_jax.eval.protocol import protocol_config, training_dynamics_differences

    save_config(load_config("configs/walk.yaml", ["people.target_backward_max_mps=0.2", "obs.window_m=4.0",
                                                  "env.designated_route=false"]), tmp_path / "config.yaml")
    cfg = protocol_config("geometric")
    assert training_dynamics_differences(str(tmp_path), cfg) == [
        "people.target_backward_max_mps=0.2 (protocol: 0.0)"]
    same = protocol_config("geometric", overrides=("people.target_backward_max_mps=0.2",))
    assert training_dynamics_differences(str(tmp_path), same) == []
    assert training_dynamics_differences("geometric", cfg) == []
    assert training_dynamics_differences(str(tmp_path / "none"), cfg) == []
