"""A synthetic robot bag to try the replay on: ``attend-run --write-demo PATH [--format mcap|sqlite3|ros1]``.

What a robot with two Hokuyo UST-20LX on opposite corners (SPEC "LIDAR") and a person tracker would have
recorded in a corridor 2.4 m wide whose far end lies beyond the scanners' 20 m (those beams report +inf): its
user walks ahead at 0.9 m/s for 6 s, stands for 4 s, then sits down (detected height 0.80 m) for 6 s, while
another person walks past in the opposite direction.  The robot drives behind its user (1.3 m back, not what
the policies would do: the bag is open-loop).  16 s at 10 Hz; ranges with 1 cm noise and 0.5 % NaN beams.

Topics: ``/scan_front`` and ``/scan_rear`` (``sensor_msgs/msg/LaserScan``, frames ``laser_front`` at
(0.2, 0.2) m facing +45 deg and ``laser_rear`` at (-0.2, -0.2) m facing -135 deg; the rear one 40 ms after the
front one), ``/tf_static`` (``base_link`` -> both), ``/people`` (``attend_msgs/msg/PersonTracks``, ``base_link``,
the user is track 3).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from attend_jax.runtime.bag import track_types

DURATION_S = 16.0  # s
RATE_HZ = 10.0  # Hz, scans and tracks
WALLS = np.array([[-3.0, 1.2, 30.0, 1.2], [-3.0, -1.2, 30.0, -1.2], [-3.0, -1.2, -3.0, 1.2]])  # m, world
PERSON_R = 0.25  # m, person disc
UST = {"angle_min": -0.75 * math.pi, "angle_increment": math.pi / 720, "n": 1081, "range_min": 0.06,
       "range_max": 20.0}  # Hokuyo UST-20LX
MOUNTS = {"laser_front": (0.2, 0.2, math.pi / 4), "laser_rear": (-0.2, -0.2, -0.75 * math.pi)}


def _people(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World positions (2, 2) m, velocities (2, 2) m/s and detected heights (2,) m of the user and the passer-by."""
    walk = min(t, 6.0)
    user = np.array([1.3 + 0.9 * walk, -0.3])
    user_v = np.array([0.9 if t < 6.0 else 0.0, 0.0])
    other = np.array([14.0 - 1.2 * t, 0.6])
    return np.stack([user, other]), np.stack([user_v, [-1.2, 0.0]]), np.array([1.65 if t < 10.0 else 0.80, 1.72])


def _raycast(origin: np.ndarray, ang: np.ndarray, discs: np.ndarray, max_range: float) -> np.ndarray:
    """Ranges (m) from ``origin`` along world angles ``ang`` to the walls and discs; +inf beyond max_range."""
    d = np.stack([np.cos(ang), np.sin(ang)], -1)  # (B, 2)
    best = np.full(ang.shape[0], np.inf)
    for x1, y1, x2, y2 in WALLS:
        e = np.array([x2 - x1, y2 - y1])
        w = np.array([x1, y1]) - origin
        det = d[:, 0] * e[1] - d[:, 1] * e[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[0] * e[1] - w[1] * e[0]) / det
            u = (w[0] * d[:, 1] - w[1] * d[:, 0]) / det
        best = np.where((np.abs(det) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1), np.minimum(best, t), best)
    for cx, cy in discs:
        f = np.array([cx, cy]) - origin
        m = d @ f
        q2 = f @ f - m * m
        t = m - np.sqrt(np.maximum(PERSON_R**2 - q2, 0.0))
        best = np.where((m > 0) & (q2 <= PERSON_R**2), np.minimum(best, t), best)
    return np.where(best < max_range, best, np.inf)


def _time(store: Any, t: float) -> Any:
    sec = int(math.floor(t))
    return store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9)))


def write_demo_bag(path: str | Path, fmt: str = "mcap", seed: int = 0) -> Path:
    """Write the bag (module docstring) to ``path`` (a folder for ``mcap`` / ``sqlite3``, a ``.bag`` file for
    ``ros1``); returns it.  The path must not exist."""
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        from attend_jax.config import ConfigError

        raise ConfigError("writing a bag needs the rosbags package: pip install 'attend_jax[ros]'") from None
    path = Path(path)
    if path.exists():
        from attend_jax.config import ConfigError

        raise ConfigError(f"--write-demo {path}: exists already")
    ros1 = fmt == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    store.register(track_types())
    if "tf2_msgs/msg/TFMessage" not in store.types:  # the ROS 1 store lacks it
        from rosbags.typesys import get_types_from_msg

        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    T = store.types
    if ros1:
        from rosbags.rosbag1 import Writer as Writer1

        writer: Any = Writer1(path)
        ser = store.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=9, storage_plugin=plugin)
        ser = store.serialize_cdr

    def header(t: float, frame: str) -> Any:
        extra = {"seq": 0} if ros1 else {}
        return T["std_msgs/msg/Header"](**extra, stamp=_time(store, t), frame_id=frame)

    rng = np.random.default_rng(seed)
    t0 = 1_700_000_000.0  # s, a wall-clock epoch like a robot's
    with writer:
        conns = {topic: writer.add_connection(topic, typ, typestore=store) for topic, typ in (
            ("/tf_static", "tf2_msgs/msg/TFMessage"), ("/scan_front", "sensor_msgs/msg/LaserScan"),
            ("/scan_rear", "sensor_msgs/msg/LaserScan"), ("/people", "attend_msgs/msg/PersonTracks"))}
        tfs = []
        for frame, (x, y, yaw) in MOUNTS.items():
            tr = T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.3),
                rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))
            tfs.append(T["geometry_msgs/msg/TransformStamped"](header=header(t0, "base_link"), child_frame_id=frame,
                                                               transform=tr))
        writer.write(conns["/tf_static"], int(t0 * 1e9), ser(T["tf2_msgs/msg/TFMessage"](transforms=tfs),
                                                             "tf2_msgs/msg/TFMessage"))
        for k in range(int(DURATION_S * RATE_HZ)):
            t = k / RATE_HZ
            pos, vel, height = _people(t)
            robot = np.array([max(0.0, pos[0, 0] - 1.3), 0.0])  # heading +x: robot frame = world shifted
            for topic, frame, dt in (("/scan_front", "laser_front", 0.0), ("/scan_rear", "laser_rear", 0.04)):
                mx, my, myaw = MOUNTS[frame]
                ang = myaw + UST["angle_min"] + UST["angle_increment"] * np.arange(UST["n"])
                r = _raycast(robot + [mx, my], ang, pos, UST["range_max"])
                r = r + rng.normal(0.0, 0.01, r.shape)
                r[rng.random(r.shape) < 0.005] = np.nan
                msg = T["sensor_msgs/msg/LaserScan"](
                    header=header(t0 + t + dt, frame), angle_min=UST["angle_min"],
                    angle_max=UST["angle_min"] + UST["angle_increment"] * (UST["n"] - 1),
                    angle_increment=UST["angle_increment"], time_increment=0.0, scan_time=1.0 / RATE_HZ,
                    range_min=UST["range_min"], range_max=UST["range_max"], ranges=r.astype(np.float32),
                    intensities=np.zeros(0, np.float32))
                writer.write(conns[topic], int((t0 + t + dt + 0.005) * 1e9), ser(msg, "sensor_msgs/msg/LaserScan"))
            people = [T["attend_msgs/msg/PersonTrack"](
                id=pid, position=T["geometry_msgs/msg/Point"](x=p[0] - robot[0], y=p[1] - robot[1], z=0.0),
                velocity=T["geometry_msgs/msg/Vector3"](x=v[0], y=v[1], z=0.0), height=h, yaw=0.0 if pid == 3 else math.pi)
                for pid, p, v, h in zip((3, 5), pos, vel, height, strict=True)]
            msg = T["attend_msgs/msg/PersonTracks"](header=header(t0 + t, "base_link"), target_id=3, tracks=people)
            writer.write(conns["/people"], int((t0 + t + 0.03) * 1e9), ser(msg, "attend_msgs/msg/PersonTracks"))
    return path
