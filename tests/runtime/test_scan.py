"""The LaserScan adapter (issue 23): REP 117 beam meanings, two 270 deg scanners merged onto the simulator's 720
centre rays (against the brute-force raycaster of the same scene), coverage, malformed scans, implausible
tracks, and each policy's own beam count."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from reference import raycast_np

from attend_jax.policy_io.format import export_policy
from attend_jax.runtime import AttendantRuntime, LaserScan, PolicyRunner, RuntimeConfig
from attend_jax.runtime.scan import blind_rays, classify_beams, hit_points, read_scans, resample

ROOT = Path(__file__).resolve().parents[2]
N = 720
# Hokuyo UST-20LX (SPEC "LIDAR"): 270 deg in 0.25 deg steps, 1081 beams, 0.06 .. 20 m
UST_MIN, UST_INC, UST_N = -0.75 * math.pi, math.pi / 720, 1081
# on opposite corners of the robot, each facing out along its diagonal: together they see all round
MOUNTS = ((0.2, 0.2, math.pi / 4), (-0.2, -0.2, -0.75 * math.pi))
ROOM = np.array([[-4, -3, 6, -3], [6, -3, 6, 5], [6, 5, -4, 5], [-4, 5, -4, -3]], float)
INNER_WALL = np.array([[2.0, 1.0, 3.5, 2.2]])
TRACK = {"ids": [1], "pos": [[1.0, 0.2]], "vel": [[0.6, 0.0]], "height": [1.6], "yaw": [0.0]}


def _mount_world(robot: np.ndarray, mount: tuple[float, float, float]) -> tuple[float, float]:
    c, s = math.cos(robot[2]), math.sin(robot[2])
    return robot[0] + c * mount[0] - s * mount[1], robot[1] + s * mount[0] + c * mount[1]


def ust_scan(robot: np.ndarray, mount: tuple[float, float, float], walls: np.ndarray, discs: np.ndarray) -> LaserScan:
    """What a UST-20LX at ``mount`` publishes: the oracle's 0.25 deg beams over its 270 deg, +inf = no return."""
    x, y = _mount_world(robot, mount)
    r, hit = raycast_np(np.array([x, y, robot[2] + mount[2] + UST_MIN]), walls, discs, 1440, 20.0, 0.0)
    r = r[:UST_N].copy()
    r[hit[:UST_N] < 0] = np.inf
    return LaserScan(UST_MIN, UST_INC, 0.06, 20.0, r, mount)


def scene(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A room (with an inner wall on odd seeds), the robot >= 0.6 m from any wall, five persons / pillars."""
    rng = np.random.default_rng(seed)
    walls = np.concatenate([ROOM, INNER_WALL]) if seed % 2 else ROOM

    def wall_dist(p: np.ndarray) -> float:
        a, b = walls[:, :2], walls[:, 2:]
        t = np.clip(((p - a) * (b - a)).sum(1) / ((b - a) ** 2).sum(1), 0.0, 1.0)
        return float(np.hypot(*(a + t[:, None] * (b - a) - p).T).min())

    while True:
        robot = np.array([rng.uniform(-2, 4), rng.uniform(-1.5, 3), rng.uniform(-np.pi, np.pi)])
        if wall_dist(robot[:2]) > 0.6:
            break
    discs = []
    while len(discs) < 5:
        c = rng.uniform([-3.5, -2.5], [5.5, 4.5])
        if np.hypot(*(c - robot[:2])) > 0.8:
            discs.append([*c, rng.choice([0.25, 0.15])])
    return robot, walls, np.array(discs)


def seen_stretch(robot: np.ndarray, walls: np.ndarray, discs: np.ndarray, sim: np.ndarray) -> np.ndarray:
    """(N,) bool: every point of centre ray k from the robot's rim (0.35 m) to 2 cm before its hit is seen free
    by some scanner (inside its 270 deg and short of that scanner's own hit in that direction, looked up in a
    0.025 deg oracle scan from its mount)."""
    fine_n = 14400
    fine = [(m, raycast_np(np.array([*_mount_world(robot, m), robot[2]]), walls, discs, fine_n, 40.0, 0.0)[0])
            for m in MOUNTS]
    th = 2 * np.pi * np.arange(N) / N
    out = np.ones(N, bool)
    for k in range(N):
        s = np.arange(0.35, sim[k] - 0.02, 0.02)
        p = s[:, None] * [math.cos(th[k]), math.sin(th[k])]
        ok = np.zeros(s.shape[0], bool)
        for m, rf in fine:
            d = p - m[:2]
            ang = np.arctan2(d[:, 1], d[:, 0])
            in_view = np.abs(np.remainder(ang - m[2] + np.pi, 2 * np.pi) - np.pi) <= 0.75 * np.pi
            ok |= in_view & (np.hypot(d[:, 0], d[:, 1]) < rf[np.mod(np.rint(ang / (2 * np.pi) * fine_n).astype(int),
                                                                  fine_n)] - 0.005)
        out[k] = ok.all()
    return out


# ---------------------------------------------------------------------------------------------------------
# REP 117


@pytest.mark.parametrize(
    "value, counts, hit_r",
    [
        (math.nan, (1, 0, 0), None),  # invalid
        (0.0, (1, 0, 0), None),  # below range_min: discarded (many drivers' "no echo")
        (-1.0, (1, 0, 0), None),
        (0.03, (1, 0, 0), None),
        (-math.inf, (0, 0, 1), 0.06),  # closer than range_min: a hit at range_min
        (0.06, (0, 0, 0), 0.06),
        (5.0, (0, 0, 0), 5.0),
        (20.0, (0, 1, 0), None),  # at range_max: no return
        (25.0, (0, 1, 0), None),
        (math.inf, (0, 1, 0), None),
    ],
)
def test_rep117_beam_meanings(value, counts, hit_r):
    # beam 1 at angle 0.3 + 0.01 in a scanner at (0.1, -0.2) yawed 0.5 rad: robot-frame direction 0.81 rad
    s = LaserScan(0.3, 0.01, 0.06, 20.0, np.array([1.0, value]), mount=(0.1, -0.2, 0.5))
    b = classify_beams([s])
    assert (b.invalid, b.no_return, b.too_close) == counts and b.n == 2
    want = [[0.1 + math.cos(0.8), -0.2 + math.sin(0.8)]]
    if hit_r is not None:
        want.append([0.1 + hit_r * math.cos(0.81), -0.2 + hit_r * math.sin(0.81)])
    np.testing.assert_allclose(hit_points([s], b), want, atol=1e-12)


def _runtime(**kw) -> AttendantRuntime:
    return AttendantRuntime.load(ROOT / "policies", RuntimeConfig(temporal=False, **kw))


def test_inf_beams_give_a_valid_command_and_are_counted():
    """+inf = no return, exactly as the simulator's max_range; -inf = a hit at min_range; a few NaN or
    negative beams = no return, counted; more than max_invalid_share of them refuses the scan."""
    scan = np.full(N, 3.0)
    scan[100:160] = np.inf
    scan[300] = -np.inf
    as_sim = scan.copy()
    as_sim[100:160] = 20.0
    as_sim[300] = 0.05
    cmd, state, info = _runtime().step(scan, TRACK, 1, 0.0)
    cmd2, _, info2 = _runtime().step(as_sim, TRACK, 1, 0.0)
    assert info["reason"] is None and np.all(np.isfinite(cmd))
    assert (info["scan_beams"], info["scan_no_return"], info["scan_too_close"], info["scan_invalid"]) == (720, 60, 1, 0)
    np.testing.assert_array_equal(info["requested"], info2["requested"])
    np.testing.assert_array_equal(cmd, cmd2)

    bad = np.full(N, 3.0)
    bad[:36] = np.nan  # 5 % of the beams
    bad[36:40] = -0.5
    as_sim = np.full(N, 3.0)
    as_sim[:40] = 20.0
    _, _, info = _runtime().step(bad, TRACK, 1, 0.0)
    _, _, info2 = _runtime().step(as_sim, TRACK, 1, 0.0)
    assert info["reason"] is None and info["scan_invalid"] == 40
    np.testing.assert_array_equal(info["requested"], info2["requested"])
    bad[40:80] = np.nan  # 80 of 720 = 11 % > 10 %
    cmd, _, info = _runtime().step(bad, TRACK, 1, 0.0)
    assert info["reason"] == "scan_invalid_share" and info["scan_invalid"] == 80 and info["stop"]
    np.testing.assert_array_equal(cmd, [0.0, 0.0])
    assert _runtime(max_invalid_share=0.2).step(bad, TRACK, 1, 0.0)[2]["reason"] is None


def test_minus_inf_ahead_stops_forward_motion():
    # a -inf beam straight ahead: a hit at min_range 0.05 m, inside the 0.40 m inflated footprint
    scan = np.full(N, 3.0)
    scan[0] = -np.inf
    cmd, _, info = _runtime().step(scan, TRACK, 1, 0.0)
    assert info["reason"] is None and info["scan_too_close"] == 1 and info["d_fwd"] == 0.0 and cmd[0] <= 0.0
    scan[0] = 3.0
    assert _runtime().step(scan, TRACK, 1, 0.0)[2]["d_fwd"] == pytest.approx(2.6)  # 3.0 - 0.40


# ---------------------------------------------------------------------------------------------------------
# Resampling


@pytest.mark.parametrize("seed", range(6))
def test_two_270_deg_scanners_equal_the_simulators_scan(seed):
    """Two UST-20LX on opposite corners, resampled onto 720 centre rays, against the oracle's 720-beam scan
    from the robot's centre (module docstring of attend_jax.runtime.scan for the bounds)."""
    robot, walls, discs = scene(seed)
    sim, _ = raycast_np(robot, walls, discs, N, 20.0, 0.05)
    scans = [ust_scan(robot, m, walls, discs) for m in MOUNTS]
    cfg = RuntimeConfig()
    out = np.clip(resample(scans, classify_beams(scans), N, 20.0, cfg.scan_edge_m, cfg.scan_shadow_tol_m), 0.05, 20.0)
    seen = seen_stretch(robot, walls, discs, sim)
    change = np.maximum(np.abs(np.roll(sim, 1) - sim), np.abs(np.roll(sim, -1) - sim))  # m, to the neighbours
    smooth = change <= 0.1  # not at an object's silhouette
    err = out - sim
    assert seen.mean() > 0.9 and (seen & smooth).mean() > 0.85  # most rays are checked
    assert np.mean(np.abs(err[seen]) <= 0.01) >= 0.98
    assert np.all(np.abs(err[seen & smooth]) <= cfg.scan_shadow_tol_m + change[seen & smooth])
    # no ray reports farther than the simulator (rays in a shadow report nearer)
    assert np.all(err[smooth] <= cfg.scan_shadow_tol_m + change[smooth])
    assert blind_rays(scans, N).sum() == 0


def test_a_centred_scanner_is_sampled_exactly():
    """A 360 deg scanner at the centre starting behind the robot (angle_min -pi), 1440 beams: every other beam
    is a centre ray; open space (+inf) stays no return."""
    robot, walls, discs = np.array([0.5, 0.0, 0.3]), ROOM[:2], np.array([[1.5, 1.0, 0.25]])
    fine, hit = raycast_np(np.array([0.5, 0.0, 0.3 - math.pi]), walls, discs, 2 * N, 20.0, 0.0)
    fine = np.where(hit < 0, np.inf, fine)
    s = LaserScan(-math.pi, math.pi / N, 0.0, 20.0, fine)
    sim, sim_hit = raycast_np(robot, walls, discs, N, 20.0, 0.0)
    want = np.where(sim_hit < 0, np.inf, sim)
    assert np.isinf(want).sum() > 100
    got = resample([s], classify_beams([s]), N, 20.0, 0.1, 0.05)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_one_scanner_leaves_a_blind_quarter():
    """One UST-20LX at the centre facing forward sees |bearing| <= 135.125 deg (half a beam of margin): centre
    rays 0..270 and 450..719 are seen, the other 179 blind; refused unless max_blind_share allows them."""
    s = LaserScan(UST_MIN, UST_INC, 0.06, 20.0, np.full(UST_N, 3.0))
    blind = blind_rays([s], N)
    assert blind.sum() == 179 and not blind[270] and blind[271] and blind[449] and not blind[450]
    cmd, _, info = _runtime().step(s, TRACK, 1, 0.0)
    assert info["reason"] == "scan_blind" and info["scan_blind"] == 179
    _, _, info = _runtime(max_blind_share=0.25).step(s, TRACK, 1, 0.0)
    assert info["reason"] is None and info["scan_blind"] == 179 and info["scan_beams"] == UST_N


def test_runtime_merges_two_scanners_and_guards_on_their_own_points():
    robot, walls, discs = scene(1)
    scans = [ust_scan(robot, m, walls, discs) for m in MOUNTS]
    cmd, _, info = _runtime().step(scans, TRACK, 1, 0.0)
    assert info["reason"] is None and info["scan_beams"] == 2 * UST_N and info["scan_blind"] == 0
    # scanner 0's beam along the robot's heading (beam 360: -135 + 90 deg = -45 deg from its mount's +45) -inf:
    # a hit 0.06 m ahead of the mount at (0.2, 0.2), inside the inflated footprint's front half -> d_fwd 0
    r = np.asarray(scans[0].ranges).copy()
    r[360] = -np.inf
    close = [LaserScan(UST_MIN, UST_INC, 0.06, 20.0, r, MOUNTS[0]), scans[1]]
    _, _, info = _runtime().step(close, TRACK, 1, 0.0)
    assert info["reason"] is None and info["scan_too_close"] == 1 and info["d_fwd"] == 0.0


@pytest.mark.parametrize(
    "scan, reason",
    [
        (np.ones(719), "scan_length"),
        (np.ones((720, 1)), "scan_length"),
        ("not a scan", "scan_type"),
        (None, "scan_length"),
        (LaserScan(0.0, 0.01, 0.06, 20.0, np.ones(0)), "scan_length"),
        (LaserScan(0.0, 0.0, 0.06, 20.0, np.ones(4)), "scan_malformed"),  # no angle step
        (LaserScan(0.0, 0.01, 0.5, 0.2, np.ones(4)), "scan_malformed"),  # range_min above range_max
        (LaserScan(0.0, 0.01, -0.1, 20.0, np.ones(4)), "scan_malformed"),
        (LaserScan(math.nan, 0.01, 0.06, 20.0, np.ones(4)), "scan_malformed"),
        (LaserScan(0.0, 0.01, 0.06, 20.0, np.ones(4), (0.0, math.inf, 0.0)), "scan_malformed"),
        (LaserScan(0.0, 0.1, 0.06, 20.0, np.ones(64)), "scan_malformed"),  # 6.3 rad: more than one turn
        (LaserScan(0.0, 0.01, 0.06, 20.0, np.array(["a", "b"])), "scan_type"),
        ([LaserScan(0.0, 0.01, 0.06, 20.0, np.ones(4)), "junk"], "scan_type"),
        (np.ones(720), None),
        ([LaserScan(0.0, 0.01, 0.06, 20.0, np.ones(4))] * 2, None),
    ],
)
def test_read_scans_reasons(scan, reason):
    got, why = read_scans(scan, N, 20.0)
    assert why == reason and (got is None) == (reason is not None)


def test_message_objects_and_mappings_are_scans():
    msg = SimpleNamespace(angle_min=-1.0, angle_max=1.0, angle_increment=0.5, time_increment=0.0, scan_time=0.1,
                          range_min=0.1, range_max=10.0, ranges=[1.0, 2.0, np.inf, 3.0, 4.0], intensities=[])
    (s,), why = read_scans(msg, N, 20.0)
    assert why is None and (s.angle_min, s.angle_increment, s.mount) == (-1.0, 0.5, (0.0, 0.0, 0.0))
    flipped = LaserScan.from_msg(msg, (0.3, 0.0, math.pi), upside_down=True)
    assert (flipped.angle_min, flipped.angle_increment, flipped.mount) == (1.0, -0.5, (0.3, 0.0, math.pi))
    (m,), why = read_scans({"angle_min": -1.0, "angle_increment": 0.5, "range_min": 0.1, "range_max": 10.0,
                            "ranges": [1.0, 2.0], "mount": (0.1, 0.0, 0.0)}, N, 20.0)
    assert why is None and m.mount == (0.1, 0.0, 0.0)


# ---------------------------------------------------------------------------------------------------------
# Tracks


def test_implausible_tracks_are_dropped_or_stop_the_robot():
    scan = np.full(N, 3.0)
    base = {"ids": [1, 2, 3, 4], "pos": [[1.0, 0.2], [1e30, 0.0], [0.5, -1.0], [25.0, 0.0]],
            "vel": [[0.6, 0.0], [0.0, 0.0], [50.0, 0.0], [0.0, 0.0]], "height": [1.6] * 4, "yaw": [0.0] * 4}
    _, _, info = _runtime().step(scan, base, 1, 0.0)
    assert info["reason"] is None
    assert (info["dropped_out_of_range"], info["dropped_nonfinite"], info["dropped_tracks"]) == (3, 0, 3)
    for tid in (2, 3, 4):  # the same persons as the target: a position of 1e30 m or 25 m, a speed of 50 m/s
        cmd, _, info = _runtime().step(scan, base, tid, 0.0)
        assert info["reason"] == "target_out_of_range" and info["stop"]
        np.testing.assert_array_equal(cmd, [0.0, 0.0])
    assert _runtime(max_track_range_m=30.0).step(scan, base, 4, 0.0)[2]["reason"] is None


# ---------------------------------------------------------------------------------------------------------
# Each policy's own beam count


def _lid_policy(out: Path, n_beams: int) -> None:
    """A random LID policy (n_beams ranges + target + 4 others) with ``input.n_beams`` in its manifest."""
    n_in = n_beams + 4 + 16
    spec = SimpleNamespace(trunk=({"kind": "dense", "features": 16},), head_hidden=8, map_input=False)
    rng = np.random.default_rng(3)
    params = {"params": {"trunk": {"dense0": {"kernel": rng.normal(0, 0.3, (n_in, 16)), "bias": np.zeros(16)}},
                         "hidden": {"kernel": rng.normal(0, 0.5, (16, 8)), "bias": np.zeros(8)},
                         "out": {"kernel": rng.normal(0, 1.0, (8, 2)), "bias": np.zeros(2)}}}
    cfg = SimpleNamespace(train=SimpleNamespace(network="test"), obs=SimpleNamespace(resolution=0, window_m=2.5),
                          robot=SimpleNamespace(v_max=1.2, w_max=math.pi / 2, radius=0.3),
                          env=SimpleNamespace(user_state="walk"))
    export_policy(out, spec, params, cfg, (n_in,), "lid")
    meta = json.loads((out / "policy.json").read_text())
    meta["input"]["n_beams"] = n_beams
    (out / "policy.json").write_text(json.dumps(meta))


def test_a_policy_gets_the_beam_count_it_was_trained_on(tmp_path):
    """A 360-beam LID policy fed the robot's 720-beam scan sees every other beam (its centre rays), /20 m."""
    _lid_policy(tmp_path / "walk", 360)
    rt = AttendantRuntime.load(tmp_path, RuntimeConfig(temporal=False))
    scan = 2.0 + np.arange(N) * 0.01
    cmd, _, info = rt.step(scan, TRACK, 1, 0.0)
    assert info["reason"] is None
    obs = np.concatenate([scan[::2] / 20.0, [1.0 / 5.0, 0.2 / 5.0, 0.6 / 2.0, 0.0], np.zeros(16)])
    want = PolicyRunner.load(tmp_path / "walk").command(obs.astype(np.float32))
    np.testing.assert_allclose(info["requested"], want, rtol=1e-5, atol=1e-6)


def test_bag_module_imports_no_jax_rosbags_or_matplotlib():
    """The replay's optional packages load only when a bag is read or a plot drawn (works without rosbags)."""
    import subprocess
    import sys

    code = ("import sys\nimport attend_jax.runtime.bag, attend_jax.runtime.bag_demo\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('jax', 'rosbags', 'matplotlib', 'scipy')]\n"
            "assert not bad, bad\nprint('ok')\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert res.returncode == 0 and "ok" in res.stdout, res.stderr
