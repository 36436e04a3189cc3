"""Replayed real crowds (attend_jax/sim/replay.py): a tiny hand-made obsmat file resampled to dt and replayed by
the env, checked against numpy's linear interpolation of the raw samples; lanes, the open world, errors; the
real ETH/UCY scenes when the data folder is present."""

from __future__ import annotations

import math
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from attend_jax.config import load_config
from attend_jax.data import ethucy
from attend_jax.env.env import make_env
from attend_jax.sim.replay import ReplayConfig, ReplayError, load_crowd

DT = 0.1  # s
STRIDE = 10  # frame numbers per 0.4 s frame in the hand-made file
#: id -> [(time [s], x [m], y [m]), ...] at 0.4 s steps; id 2 changes speed, id 5 misses the frame at 2.0 s
#: (it leaves and comes back), id 7 is a single observation
TRACKS = {
    1: [(0.4 * k, 0.4 * k, 1.0) for k in range(11)],
    2: [(0.8 + 0.4 * k, 6.0, y) for k, y in enumerate([6.0, 5.5, 5.3, 4.6, 4.0, 3.9, 3.9])],
    5: [(1.2, 2.0, 6.0), (1.6, 2.3, 6.2), (2.4, 2.9, 6.6), (2.8, 3.0, 7.0)],
    7: [(3.2, 8.0, 2.0)],
    9: [(2.0 + 0.4 * k, 9.0 - 0.5 * k, 7.0 - 0.2 * k) for k in range(5)],
}


def _write_scene(folder, tracks=TRACKS, frame0=100):
    folder.mkdir(parents=True, exist_ok=True)
    rows = [[frame0 + round(t / 0.4) * STRIDE, pid, x, 0.0, y, 0.0, 0.0, 0.0]
            for pid, tr in tracks.items() for t, x, y in tr]
    rows.sort()
    np.savetxt(folder / "obsmat.txt", np.array(rows), fmt="%.6e")
    return folder


def _runs_oracle(tracks=TRACKS):
    """Per id the runs of consecutive 0.4 s samples (a missing frame splits), as (times, xy) arrays."""
    out = []
    for tr in tracks.values():
        a = np.array(tr)
        cut = np.nonzero(np.diff(a[:, 0]) > 0.6)[0] + 1
        out += [(r[:, 0], r[:, 1:]) for r in np.split(a, cut)]
    return out


def _expected_at(k):
    """{run index: (position (2,), velocity (2,))} of the runs present at control time k * DT (numpy oracle)."""
    t = k * DT
    out = {}
    for i, (ts, xy) in enumerate(_runs_oracle()):
        if ts[0] - 1e-9 <= t <= ts[-1] + 1e-9:
            pos = np.array([np.interp(t, ts, xy[:, 0]), np.interp(t, ts, xy[:, 1])])
            if len(ts) == 1:
                vel = np.zeros(2)
            else:  # the slope of the segment t lies on (the last segment at the last sample)
                j = min(int(np.floor((t - ts[0]) / 0.4 + 1e-9)), len(ts) - 2)
                vel = (xy[j + 1] - xy[j]) / 0.4
            out[i] = (pos, vel)
    return out


def _match(expected, pos, vel, active, atol):
    """Every expected run occupies exactly one active lane at its interpolated position; no other lane is active."""
    got = np.nonzero(active)[0]
    assert len(got) == len(expected), (len(got), len(expected))
    for p_exp, v_exp in expected.values():
        hits = [i for i in got if np.allclose(pos[i], p_exp, atol=atol)]
        assert len(hits) == 1, (p_exp, pos[got])
        np.testing.assert_allclose(vel[hits[0]], v_exp, atol=atol * 10)


def test_lanes_match_linear_interpolation(tmp_path):
    crowd = load_crowd(_write_scene(tmp_path / "tiny"))
    lanes = crowd.lanes(DT)
    assert lanes.active.shape[0] == 41  # 0 .. 4.0 s at 0.1 s
    for k in range(41):
        _match(_expected_at(k), lanes.pos[k], lanes.vel[k], lanes.active[k], atol=1e-9)
    # the single observation at 3.2 s exists at exactly one control time
    assert sum(1 for k in range(41) for p, _ in _expected_at(k).values() if np.allclose(p, [8.0, 2.0])) == 1
    # lanes: never more than the most runs present at once plus those a one-step gap forces apart
    most = max(len(_expected_at(k)) for k in range(41))
    assert most <= lanes.active.shape[1] <= most + 1
    # a lane's consecutive people are separated by at least one empty step (the detector drops the track)
    for lane in lanes.active.T:
        starts = np.nonzero(np.diff(lane.astype(int)) == 1)[0]
        ends = np.nonzero(np.diff(lane.astype(int)) == -1)[0]
        assert all(s >= e + 1 for e in ends for s in starts if s > e)


def test_walkers_face_their_velocity_and_hold_it(tmp_path):
    lanes = load_crowd(_write_scene(tmp_path / "tiny")).lanes(DT)
    for k in range(41):
        for i in np.nonzero(lanes.active[k])[0]:
            v = lanes.vel[k, i]
            if np.linalg.norm(v) > 0.2:
                assert lanes.yaw[k, i] == pytest.approx(math.atan2(v[1], v[0]))
    # id 2 stops at (6.0, 3.9) for its last segment: it keeps facing -y
    k_last = 32  # 3.2 s
    i = [i for i in np.nonzero(lanes.active[k_last])[0] if np.allclose(lanes.pos[k_last, i], [6.0, 3.9])][0]
    assert lanes.yaw[k_last, i] == pytest.approx(-math.pi / 2)


@pytest.fixture(scope="module")
def tiny_env(tmp_path_factory):
    crowd = load_crowd(_write_scene(tmp_path_factory.mktemp("scene") / "tiny"))
    # a 2 s time limit leaves 41 - 20 = 21 start times; 64 beams keep the compile short
    cfg = load_config(None, ["lidar.n_beams=64", "obs.kind=lid", "env.max_people=6", "env.crowd_min=1",
                             "env.crowd_max=5", "env.time_limit_s=2.0"])
    env, params = make_env(cfg, crowd=crowd)
    return env, params


def test_env_replays_the_tracks_at_dt(tiny_env):
    env, params = tiny_env
    assert env.world.name == "tiny-open" and env.static.replay_lanes >= 4
    reset = jax.jit(env.reset)
    core = jax.jit(env._step_core)
    starts = set()
    for seed in (0, 1, 2):
        _, state = reset(jax.random.key(seed), params)
        t0 = int(state.people.replay_t)
        starts.add(t0)
        assert 0 <= t0 < 21
        target0 = np.asarray(state.people.pos[0])
        for k in range(30):
            ppl = state.people
            assert int(ppl.replay_t) == t0 + k
            act = np.asarray(ppl.active)
            assert act[0] and not act[1 + env.static.replay_lanes:].any()
            lanes = slice(1, 1 + env.static.replay_lanes)
            expected = _expected_at(t0 + k) if t0 + k <= 40 else {}  # past the recording's end everybody leaves
            _match(expected, np.asarray(ppl.pos[lanes]), np.asarray(ppl.vel[lanes]), act[lanes], atol=2e-5)
            assert (np.asarray(ppl.mode[lanes]) == 4).all()
            # the robot drives at the people at full speed: the replayed ones do not react
            state = core(jax.random.key(100 + k), state, jnp.array([1.0, 0.3]), params)[1]
        assert np.linalg.norm(np.asarray(state.people.pos[0]) - target0) > 0.5  # the target is simulated
    assert len(starts) > 1  # the start time comes from the case's key


def test_start_keeps_clear_of_robot_and_target(tiny_env):
    env, params = tiny_env
    states = jax.jit(jax.vmap(lambda k: env.reset(k, params)[1]))(jax.vmap(jax.random.key)(jnp.arange(16)))
    ppl, robot = states.people, np.asarray(states.robot.pose[:, :2])
    for i in range(16):
        act = np.asarray(ppl.active[i, 1:])
        pos = np.asarray(ppl.pos[i, 1:])[act]
        t_pos = np.asarray(ppl.pos[i, 0])
        if len(pos):
            d = np.minimum(np.linalg.norm(pos - robot[i], axis=1), np.linalg.norm(pos - t_pos, axis=1))
            # with 16 candidates the tiny scene always has a clear start (the last candidate is the fallback)
            assert d.min() >= 1.0 - 1e-5


def test_default_env_has_no_replay():
    cfg = load_config(None, ["lidar.n_beams=64", "obs.kind=lid"])
    env, params = make_env(cfg)
    assert env.static.replay_lanes == 0 and params.physics.replay is None
    state = jax.eval_shape(lambda k: env.reset(k, params)[1], jax.random.key(0))
    assert state.people.replay_t is None


def test_too_few_slots_names_the_setting(tmp_path):
    crowd = load_crowd(_write_scene(tmp_path / "tiny"))
    need = crowd.slots_needed(DT, "walk")
    cfg = load_config(None, ["lidar.n_beams=64", "obs.kind=lid", f"env.max_people={need - 1}", "env.crowd_min=0",
                             "env.crowd_max=1"])
    with pytest.raises(ReplayError, match=f"env.max_people={need}"):
        make_env(cfg, crowd=crowd)
    assert crowd.slots_needed(DT, "talk") == need + 1  # the talk partner keeps slot 1


def test_world_must_contain_the_recording(tmp_path):
    crowd = load_crowd(_write_scene(tmp_path / "tiny", {1: [(0.0, 30.0, 30.0), (0.4, 30.4, 30.0)]}))
    cfg = load_config(None, ["lidar.n_beams=64", "obs.kind=lid"])
    with pytest.raises(ReplayError, match="outside the bounds"):
        make_env(cfg, world="configs/worlds/env2.yaml", crowd=crowd)


def _seg_dist(p, a, b):
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * (b - a))))


def test_open_world_routes_cross_the_busiest_area(tmp_path):
    # two walkers along x at y = 2 and y = 8 across a 14 m scene, and a group standing at (10, 5)
    tr = {1: [(0.4 * k, 0.5 * k, 2.0) for k in range(29)], 2: [(0.4 * k, 14.0 - 0.5 * k, 8.0) for k in range(29)]}
    for j, (dx, dy) in enumerate([(0.0, 0.0), (0.5, 0.0), (0.0, 0.5)]):
        tr[10 + j] = [(0.4 * k, 10.0 + dx, 5.0 + dy) for k in range(29)]
    crowd = load_crowd(_write_scene(tmp_path / "busy", tr))
    w = crowd.world
    assert w.bounds == pytest.approx((-1.0, 1.0, 15.0, 9.0))  # bounding box (0..14, 2..8) + 1 m
    assert len(w.routes) == 4
    for pts in w.routes.values():
        assert (pts >= np.array([0.0, 2.0]) - 1e-6).all() and (pts <= np.array([14.0, 8.0]) + 1e-6).all()
        assert min(_seg_dist(np.array([10.25, 5.25]), a, b) for a, b in zip(pts[:-1], pts[1:], strict=False)) < 1.0
    # the first route runs along the main walking direction (x)
    first = next(iter(w.routes.values()))
    assert abs(first[-1, 1] - first[0, 1]) < 1e-6
    with pytest.raises(ReplayError, match="margin_m"):
        load_crowd(tmp_path / "busy", ReplayConfig(margin_m=0.3))


def test_malformed_obsmat(tmp_path):
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "obsmat.txt").write_text("1 2 3\n4 5 6\n")
    with pytest.raises(ReplayError, match="expected 8 columns") as e:
        load_crowd(tmp_path / "bad")
    assert "\n" not in str(e.value)
    (tmp_path / "bad" / "obsmat.txt").write_text("1 1 0 0 x 0 0 0\n")
    with pytest.raises(ReplayError, match="not a numeric table"):
        load_crowd(tmp_path / "bad")
    with pytest.raises(FileNotFoundError, match="no obsmat.txt"):
        load_crowd(tmp_path / "nothing")


def _data_root() -> Path | None:
    """The ETH/UCY folder: ``$ATTEND_ETH_UCY``, else ``shared/data/eth_ucy`` beside the repository or beside one of
    its parent folders (a git worktree), else None."""
    env = os.environ.get("ATTEND_ETH_UCY")
    cands = [Path(env)] if env else []
    cands += [p / "shared" / "data" / "eth_ucy" for p in Path(__file__).resolve().parents[2:]]
    return next((c for c in cands if all((c / s / "obsmat.txt").is_file() for s in ethucy.SCENES)), None)


ROOT = _data_root()


@pytest.mark.skipif(ROOT is None, reason="ETH/UCY data absent ($ATTEND_ETH_UCY, or shared/data/eth_ucy beside the repo)")
@pytest.mark.parametrize("scene", ethucy.SCENES)
def test_real_scenes_load(scene):
    crowd = load_crowd(ROOT / scene)
    lanes = crowd.lanes(DT)
    frames, ids, xy = ethucy.read_obsmat(ROOT / scene)
    # at the first control time after a sample, the pedestrian is at the interpolation of its two samples (seq_eth's
    # frame numbers are not all on one grid, so that time need not be the sample's)
    stride = ethucy.frame_stride(frames)
    t = (frames - frames.min()) / stride * 0.4
    for j in np.random.default_rng(0).choice(len(t), 200, replace=False):
        mine = np.nonzero(ids == ids[j])[0]
        mine = mine[np.argsort(t[mine])]
        nxt = mine[np.searchsorted(t[mine], t[j], side="right"):][:1]
        k = math.ceil(t[j] / DT - 1e-6)
        if not len(nxt) or k * DT > t[nxt[0]] or t[nxt[0]] - t[j] > 0.6:  # no next sample in the same run
            continue
        f = (k * DT - t[j]) / (t[nxt[0]] - t[j])
        expected = (1 - f) * xy[j] + f * xy[nxt[0]]
        row = lanes.pos[k][lanes.active[k]]
        assert np.min(np.linalg.norm(row - expected, axis=1)) < 1e-9
    # as many lanes as people present at once (a brute-force count over the annotated frames)
    most = max(np.sum(frames == f) for f in np.unique(frames))
    assert most <= lanes.active.shape[1] <= most + 2
    w = crowd.world
    assert w.name == f"{scene}-open" and len(w.routes) >= 2
