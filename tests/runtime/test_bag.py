"""Bag replay (issue 23): a tiny bag written here with rosbags (ROS 2 MCAP, ROS 2 sqlite3, ROS 1) replayed end to
end; its commands equal the runtime stepped by hand on the same scans, mounts, tracks and stamps.  Skipped
where rosbags is not installed (the [ros] and [dev] extras install it)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

rosbags = pytest.importorskip("rosbags", reason="the bag replay needs the rosbags package (extras [ros], [dev])")

from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from attend_jax.config import ConfigError  # noqa: E402
from attend_jax.runtime import AttendantRuntime, LaserScan, state_name  # noqa: E402
from attend_jax.runtime.bag import main, replay, track_types  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
T0 = 1_700_000_100.0  # s, the bag's clock
FRONT = (0.2, 0.2, math.pi / 4)  # from /tf_static (laser_front in base_link)
REAR = (-0.2, -0.2, -0.75 * math.pi)  # given as a mount (laser_rear is in no transform)
AMIN, AINC, NB = -0.75 * math.pi, math.pi / 360, 541  # 270 deg in 0.5 deg
MISSING_TARGET_STEP = 5


def scan_ranges(k: int, rear: bool) -> np.ndarray:
    r = np.full(NB, 2.5 + 0.1 * k + (0.3 if rear else 0.0))
    r[100:130] = np.inf  # no return
    r[200 + k] = np.nan  # one invalid beam
    return r


def tracks_dict(k: int) -> tuple[dict, int]:
    ids = [9] if k == MISSING_TARGET_STEP else [4, 9]
    pos = [[1.2, -0.8]] if k == MISSING_TARGET_STEP else [[1.0 + 0.06 * k, 0.2], [1.2, -0.8]]
    n = len(ids)
    return ({"ids": np.array(ids), "pos": np.array(pos), "vel": np.array([[0.6, 0.0]] * n),
             "height": np.array([1.65] * n), "yaw": np.zeros(n), "stamp": T0 + 0.1 * k}, 4)


def write_bag(path: Path, fmt: str, tracks_frame: str = "base_link") -> Path:
    """8 steps at 10 Hz: /front (+ a jittered extra scan 30 ms after step 2), /rear 20 ms later, /people."""
    ros1 = fmt == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    store.register(track_types())
    if "tf2_msgs/msg/TFMessage" not in store.types:
        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    T = store.types
    if ros1:
        from rosbags.rosbag1 import Writer as W1

        writer, ser = W1(path), store.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3)
        ser = store.serialize_cdr

    def hdr(t: float, frame: str):
        sec = int(t)
        stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9)))
        return T["std_msgs/msg/Header"](**({"seq": 0} if ros1 else {}), stamp=stamp, frame_id=frame)

    def laser(t: float, frame: str, r: np.ndarray):
        return T["sensor_msgs/msg/LaserScan"](header=hdr(t, frame), angle_min=AMIN, angle_max=AMIN + AINC * (NB - 1),
                                              angle_increment=AINC, time_increment=0.0, scan_time=0.1, range_min=0.06,
                                              range_max=20.0, ranges=r.astype(np.float32),
                                              intensities=np.zeros(0, np.float32))

    with writer:
        c = {t: writer.add_connection(t, m, typestore=store) for t, m in (
            ("/tf_static", "tf2_msgs/msg/TFMessage"), ("/front", "sensor_msgs/msg/LaserScan"),
            ("/rear", "sensor_msgs/msg/LaserScan"), ("/people", "attend_msgs/msg/PersonTracks"))}
        q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(FRONT[2] / 2), w=math.cos(FRONT[2] / 2))
        tf = T["geometry_msgs/msg/TransformStamped"](
            header=hdr(T0, "base_link"), child_frame_id="laser_front", transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=FRONT[0], y=FRONT[1], z=0.25), rotation=q))
        writer.write(c["/tf_static"], int(T0 * 1e9), ser(T["tf2_msgs/msg/TFMessage"](transforms=[tf]),
                                                       "tf2_msgs/msg/TFMessage"))
        for k in range(8):
            t = T0 + 0.1 * k
            trk, tid = tracks_dict(k)
            people = T["attend_msgs/msg/PersonTracks"](header=hdr(t, tracks_frame), target_id=tid, tracks=[
                T["attend_msgs/msg/PersonTrack"](
                    id=int(i), position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=0.0),
                    velocity=T["geometry_msgs/msg/Vector3"](x=v[0], y=v[1], z=0.0), height=h, yaw=y)
                for i, p, v, h, y in zip(trk["ids"], trk["pos"], trk["vel"], trk["height"], trk["yaw"], strict=True)])
            # logged in the order a robot receives them: tracks, rear scan, then the front scan that clocks the step
            writer.write(c["/people"], int((t - 0.05) * 1e9), ser(people, "attend_msgs/msg/PersonTracks"))
            writer.write(c["/rear"], int((t - 0.02) * 1e9), ser(laser(t - 0.02, "laser_rear", scan_ranges(k, True)),
                                                              "sensor_msgs/msg/LaserScan"))
            writer.write(c["/front"], int((t + 0.005) * 1e9), ser(laser(t, "laser_front", scan_ranges(k, False)),
                                                                "sensor_msgs/msg/LaserScan"))
            if k == 2:  # 30 ms later: too soon for a step of its own
                writer.write(c["/front"], int((t + 0.035) * 1e9), ser(laser(t + 0.03, "laser_front", np.ones(NB)),
                                                                    "sensor_msgs/msg/LaserScan"))
    return path


@pytest.mark.parametrize("fmt", ["mcap", "sqlite3", "ros1"])
def test_replay_equals_the_runtime_stepped_by_hand(tmp_path, fmt):
    bag = write_bag(tmp_path / ("bag.bag" if fmt == "ros1" else "bag"), fmt)
    summary = replay(bag, ROOT / "policies", tmp_path / "out", scan_topics=["/front", "/rear"],
                     mounts={"/rear": REAR}, plot=fmt == "mcap")
    assert summary["steps"] == 8 and summary["valid_steps"] == 7
    assert summary["reasons"] == {"target_missing": 1} and summary["tracks_topic"] == "/people"
    np.testing.assert_allclose(summary["mounts"]["/front"]["x_y_yaw"], FRONT, atol=1e-6)  # from /tf_static
    with open(tmp_path / "out" / "commands.csv") as fh:
        rows = list(csv.DictReader(fh))
    rt = AttendantRuntime.load(ROOT / "policies")
    for k, row in enumerate(rows):
        t = T0 + 0.1 * k
        scans = [LaserScan(AMIN, AINC, 0.06, 20.0, scan_ranges(k, False).astype(np.float32), FRONT),
                 LaserScan(AMIN, AINC, 0.06, 20.0, scan_ranges(k, True).astype(np.float32), REAR)]
        trk, tid = tracks_dict(k)
        cmd, state, info = rt.step(scans, trk, tid, t)
        assert float(row["stamp"]) == pytest.approx(t, abs=1e-6) and float(row["t"]) == pytest.approx(0.1 * k, abs=1e-6)
        np.testing.assert_allclose([float(row["v"]), float(row["omega"])], cmd, rtol=1e-5, atol=1e-9)
        assert row["reason"] == (info["reason"] or "") and int(row["scanners"]) == 2
        assert int(row["scan_beams"]) == 2 * NB and int(row["scan_no_return"]) == 60 and int(row["scan_invalid"]) == 2
        assert row["state"] == ("" if state is None else state_name(state)) and row["policy"] == (info["policy"] or "")
    assert rows[MISSING_TARGET_STEP]["reason"] == "target_missing"
    if fmt == "mcap":
        assert (tmp_path / "out" / "replay.png").stat().st_size > 10_000
        assert json.loads((tmp_path / "out" / "summary.json").read_text())["steps"] == 8


def test_replay_refuses_what_it_cannot_place(tmp_path):
    bag = write_bag(tmp_path / "bag", "mcap")
    with pytest.raises(ConfigError, match="--mount /rear=x,y,yaw"):
        replay(bag, ROOT / "policies", tmp_path / "out")
    odom = write_bag(tmp_path / "odom", "mcap", tracks_frame="odom")
    with pytest.raises(ConfigError, match="frame 'odom'"):
        replay(odom, ROOT / "policies", tmp_path / "out", mounts={"/rear": REAR})
    with pytest.raises(ConfigError, match="--scan /people: not a sensor_msgs/msg/LaserScan"):
        replay(bag, ROOT / "policies", tmp_path / "out", scan_topics=["/people"])


def test_cli_demo_bag_and_errors(tmp_path, capsys):
    """The docs' commands: write the demo bag, replay it (walk, stand, sit in turn), and one-line errors."""
    main(["--write-demo", str(tmp_path / "demo")])
    main(["--bag", str(tmp_path / "demo"), "--policies", str(ROOT / "policies"), "--out", str(tmp_path / "out"),
          "--no-plot"])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["steps"] == 160 and set(summary["states"]) == {"walk", "stand", "sit"}
    assert summary["valid_steps"] >= 155 and set(summary["reasons"]) <= {"scan_blind"}
    for argv, msg in ((["--bag", str(tmp_path / "nope")], "no such file"),
                      (["--bag", str(tmp_path / "demo"), "--set", "max_blind_share=lots"], "is not a float"),
                      (["--write-demo", str(tmp_path / "demo")], "exists already")):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2 and msg in capsys.readouterr().err
