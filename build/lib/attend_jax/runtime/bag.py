"""Offline replay of recorded robot data through the runtime: ``attend-run --bag FILE`` / ``scripts/run_bag.py``.

Reads a ROS 1 bag (``.bag``), a ROS 2 bag (its folder, sqlite3 or MCAP storage) or a single ``.mcap`` file with
the ``rosbags`` package (pure Python; the ``[ros]`` extra), and feeds it to :class:`AttendantRuntime` as the
robot would have:

* **scans**: every ``sensor_msgs/msg/LaserScan`` topic (or those given with ``--scan``; the first is the
  clock).  Each scanner's mounting pose comes from ``/tf_static`` (its ``header.frame_id`` to ``--base-frame``,
  level or upside down) or from ``--mount TOPIC=x,y,yaw``.
* **tracks**: the ``attend_msgs/msg/PersonTracks`` topic (or ``--tracks``), defined in this package's
  ``msg/PersonTracks.msg`` and ``msg/PersonTrack.msg``: robot (base) frame, the header stamp the detection
  time, ``target_id`` the attended person (``--target-id`` overrides it).
* **the clock**: one :meth:`~AttendantRuntime.step` per message of the first scan topic whose header stamp is at
  least ``(1 - tick_slack) dt`` after the previous step (``dt`` = the safety layer's control period, 0.1 s), with
  the latest message of every other scanner (if its stamp is within ``max_scan_age_s``) and the latest tracks
  message logged before it: what had arrived when the robot decided.

Writes into ``--out DIR``: ``commands.csv`` (one row per step: time, command, state, reason, counts),
``summary.json`` (counts of reasons, states and policies; also printed) and ``replay.png`` (the command and
the classified state over time; skip with ``--no-plot``).  ``--write-demo PATH`` writes a synthetic bag to
try it on (:mod:`attend_jax.runtime.bag_demo`).  Open-loop: the robot in the bag did not execute these
commands, so the replay shows what the runtime decides on that data, not what would have happened.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections import Counter
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from attend_jax.runtime.runtime import AttendantRuntime, RuntimeConfig, state_name
from attend_jax.runtime.scan import LaserScan

MSG_DIR = Path(__file__).resolve().parent / "msg"
TRACKS_TYPE = "attend_msgs/msg/PersonTracks"
SCAN_TYPE = "sensor_msgs/msg/LaserScan"
TF_TYPE = "tf2_msgs/msg/TFMessage"
COLUMNS = ("t", "stamp", "v", "omega", "v_req", "omega_req", "state", "state_raw", "policy", "reason", "stop",
           "scanners", "scan_beams", "scan_invalid", "scan_no_return", "scan_too_close", "scan_blind",
           "tracks", "dropped_tracks", "target_id", "d_fwd")
SCAN_COUNTS = ("scan_beams", "scan_invalid", "scan_no_return", "scan_too_close", "scan_blind")


@dataclass(frozen=True)
class ReplayConfig:
    """How the replay clocks the runtime."""

    tick_slack: float = 0.25  # fraction of dt: a scan this much early still starts a step (stamp jitter)
    max_scan_age_s: float = 0.15  # s, another scanner's latest scan joins a step when its stamp is this close
    level_tol_deg: float = 10.0  # deg, a scanner whose z axis is tilted more from the vertical is refused


def _config_error(msg: str) -> Exception:
    from attend_jax.config import ConfigError

    return ConfigError(msg)


def track_types() -> dict[str, Any]:
    """The rosbags type definitions of ``attend_msgs/msg/PersonTracks`` and ``PersonTrack`` (from msg/)."""
    from rosbags.typesys import get_types_from_msg

    types: dict[str, Any] = {}
    for name in ("PersonTrack", "PersonTracks"):
        types.update(get_types_from_msg((MSG_DIR / f"{name}.msg").read_text(), f"attend_msgs/msg/{name}"))
    return types


def _stamp(msg: Any, fallback_ns: int) -> float:
    """s, a message's header stamp (its log time when the stamp is zero)."""
    st = msg.header.stamp
    s = float(st.sec) + 1e-9 * float(st.nanosec)
    return s if s > 0.0 else 1e-9 * fallback_ns


def _rotation(q: Any) -> np.ndarray:
    x, y, z, w = q.x, q.y, q.z, q.w
    n = math.sqrt(x * x + y * y + z * z + w * w) or 1.0
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def mount_from_tf(tf: dict[str, tuple[str, np.ndarray]], frame: str, base: str, level_tol_deg: float
                  ) -> tuple[tuple[float, float, float], bool] | None:
    """Planar mount ``(x, y, yaw)`` and ``upside_down`` of ``frame`` in ``base`` from static transforms
    ``{child: (parent, 4x4)}``; None when no chain leads to ``base``.  Raises ConfigError for a tilted scanner."""
    m, f, seen = np.eye(4), frame, set()
    while f != base:
        if f not in tf or f in seen:
            return None
        seen.add(f)
        parent, t = tf[f]
        m, f = t @ m, parent
    z = m[2, 2]  # the scanner's z axis, vertical component in the base frame
    if abs(z) < math.cos(math.radians(level_tol_deg)):
        raise _config_error(f"scanner frame {frame!r} is tilted {math.degrees(math.acos(min(abs(z), 1.0))):.0f} deg "
                            f"from level in {base!r}; the runtime needs level scanners")
    return (float(m[0, 3]), float(m[1, 3]), math.atan2(m[1, 0], m[0, 0])), bool(z < 0.0)


def _parse_mounts(items: list[str]) -> dict[str, tuple[float, float, float]]:
    out = {}
    for item in items:
        topic, sep, vals = item.partition("=")
        try:
            xyz = tuple(float(v) for v in vals.split(","))
        except ValueError:
            xyz = ()
        if not sep or len(xyz) != 3 or not all(math.isfinite(v) for v in xyz):
            raise _config_error(f"--mount {item!r}: expected TOPIC=x,y,yaw (m, m, rad)")
        out[topic] = xyz
    return out


def runtime_config(items: list[str]) -> RuntimeConfig:
    """RuntimeConfig with ``key=value`` overrides of its number and bool fields (``--set``)."""
    cfg, kinds = RuntimeConfig(), {f.name: type(getattr(RuntimeConfig(), f.name)) for f in fields(RuntimeConfig)}
    for item in items:
        key, sep, val = item.partition("=")
        kind = kinds.get(key)
        if not sep or kind not in (int, float, bool):
            raise _config_error(f"--set {item!r}: expected KEY=VALUE with KEY one of "
                                f"{', '.join(k for k, t in kinds.items() if t in (int, float, bool))}")
        try:
            v: Any = {"true": True, "false": False}[val.lower()] if kind is bool else kind(val)
        except (KeyError, ValueError):
            raise _config_error(f"--set {key}: {val!r} is not a {kind.__name__}") from None
        cfg = replace(cfg, **{key: v})
    return cfg


def tracks_of(msg: Any, stamp: float) -> dict[str, Any]:
    """A PersonTracks message as the runtime's tracks mapping (robot frame; the stamp in s)."""
    tr = list(msg.tracks)
    return {"ids": np.array([t.id for t in tr], np.int64),
            "pos": np.array([[t.position.x, t.position.y] for t in tr], np.float64).reshape(-1, 2),
            "vel": np.array([[t.velocity.x, t.velocity.y] for t in tr], np.float64).reshape(-1, 2),
            "height": np.array([t.height for t in tr], np.float64),
            "yaw": np.array([t.yaw for t in tr], np.float64), "stamp": stamp}


def _open(bag: Path):
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise _config_error("replaying a bag needs the rosbags package: pip install 'attend_jax[ros]'") from None
    if not bag.exists():
        raise FileNotFoundError(f"--bag {bag}: no such file or folder")
    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(track_types())
    try:
        reader = AnyReader([bag], default_typestore=store)
        reader.open()
    except Exception as e:  # rosbags raises its own errors for a file it cannot read
        raise _config_error(f"--bag {bag}: cannot read it as a ROS bag ({type(e).__name__}: {e})") from None
    if TRACKS_TYPE not in reader.typestore.fielddefs:  # a bag that embeds the definitions of other types only
        reader.typestore.register(track_types())
    return reader


def _topics(reader: Any, bag: Path, scans: list[str] | None, tracks: str | None) -> tuple[list[str], str]:
    by_topic = {c.topic: c.msgtype for c in reader.connections}
    scan_topics = scans or sorted(t for t, m in by_topic.items() if m == SCAN_TYPE)
    for t in scan_topics:
        if by_topic.get(t) != SCAN_TYPE:
            raise _config_error(f"--scan {t}: not a {SCAN_TYPE} topic in {bag} (its topics: {sorted(by_topic)})")
    if not scan_topics:
        raise _config_error(f"{bag}: no {SCAN_TYPE} topic")
    cands = [tracks] if tracks else sorted(t for t, m in by_topic.items() if m == TRACKS_TYPE)
    if len(cands) != 1 or by_topic.get(cands[0]) != TRACKS_TYPE:
        raise _config_error(f"{bag}: {'--tracks ' + tracks + ' is not' if tracks else 'no single'} {TRACKS_TYPE} "
                            f"topic (found {sorted(t for t, m in by_topic.items() if m == TRACKS_TYPE)}; "
                            f"pick one with --tracks)")
    return scan_topics, cands[0]


def _static_tf(reader: Any) -> dict[str, tuple[str, np.ndarray]]:
    """``{child frame: (parent frame, 4x4 transform)}`` from the bag's /tf_static."""
    tf: dict[str, tuple[str, np.ndarray]] = {}
    conns = [c for c in reader.connections if c.topic == "/tf_static" and c.msgtype == TF_TYPE]
    for conn, _, raw in reader.messages(connections=conns):
        for tr in reader.deserialize(raw, conn.msgtype).transforms:
            m = np.eye(4)
            m[:3, :3] = _rotation(tr.transform.rotation)
            m[:3, 3] = [tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z]
            tf[tr.child_frame_id] = (tr.header.frame_id, m)
    return tf


def _no_tracks() -> dict[str, Any]:
    return {"ids": np.zeros(0, np.int64), "pos": np.zeros((0, 2)), "vel": np.zeros((0, 2)), "height": np.zeros(0),
            "yaw": np.zeros(0)}


def replay(bag: str | Path, policies: str | Path, out: str | Path, scan_topics: list[str] | None = None,
           tracks_topic: str | None = None, mounts: dict[str, tuple[float, float, float]] | None = None,
           base_frame: str = "base_link", target_id: int | None = None,
           config: RuntimeConfig | None = None, replay_config: ReplayConfig = ReplayConfig(),
           plot: bool = True) -> dict[str, Any]:
    """Replay ``bag`` through the policies in ``policies`` (module docstring); returns the summary.

    ``mounts``: ``{scan topic: (x m, y m, yaw rad)}`` in the base frame, for scanners /tf_static does not place;
    ``config``: the runtime's settings (default ``RuntimeConfig()``).
    """
    bag, out, rc = Path(bag), Path(out), replay_config
    if not Path(policies).is_dir():
        raise FileNotFoundError(f"--policies {policies}: no such folder")
    rt = AttendantRuntime.load(policies, config or RuntimeConfig())
    period = rt.safety.params.dt  # s, one step per control period
    reader = _open(bag)
    rows: list[dict[str, Any]] = []
    try:
        scans, tracks_topic = _topics(reader, bag, scan_topics, tracks_topic)
        tf = _static_tf(reader)
        geometry = {t: (m, False) for t, m in (mounts or {}).items()}  # topic -> (mount, upside_down)
        latest: dict[str, tuple[float, Any]] = {}  # topic -> (stamp s, message) of the last scan
        tracks, tracks_target = _no_tracks(), -1
        last_tick = -math.inf
        conns = [c for c in reader.connections if c.topic in (*scans, tracks_topic)]
        for conn, log_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = _stamp(msg, log_ns)
            if conn.topic == tracks_topic:
                if msg.header.frame_id not in ("", base_frame):
                    raise _config_error(f"--tracks {tracks_topic}: tracks in frame {msg.header.frame_id!r}; the "
                                        f"runtime needs them in the base frame {base_frame!r} (--base-frame)")
                tracks, tracks_target = tracks_of(msg, stamp), int(msg.target_id)
                continue
            if conn.topic not in geometry:
                frame = msg.header.frame_id
                got = (((0.0, 0.0, 0.0), False) if frame == base_frame
                       else mount_from_tf(tf, frame, base_frame, rc.level_tol_deg))
                if got is None:
                    raise _config_error(f"--scan {conn.topic}: no /tf_static chain from frame {frame!r} to "
                                        f"{base_frame!r}; give --mount {conn.topic}=x,y,yaw")
                geometry[conn.topic] = got
            latest[conn.topic] = (stamp, msg)
            if conn.topic != scans[0] or stamp - last_tick < (1.0 - rc.tick_slack) * period:
                continue
            last_tick = stamp
            use = []
            for topic in scans:  # every scanner whose latest scan is recent enough
                if topic in latest and abs(stamp - latest[topic][0]) <= rc.max_scan_age_s:
                    use.append(LaserScan.from_msg(latest[topic][1], *geometry[topic]))
            tid = tracks_target if target_id is None else target_id
            cmd, state, info = rt.step(use, tracks, tid, stamp)
            rows.append(_row(rows, stamp, cmd, state, info, len(use), len(tracks["ids"]), tid))
    finally:
        reader.close()
    if not rows:
        raise _config_error(f"{bag}: no message on the scan topic {scans[0]}")
    return _write(out, bag, rows, scans, tracks_topic, geometry, plot)


def _row(rows: list[dict[str, Any]], stamp: float, cmd: np.ndarray, state: Any, info: dict[str, Any],
         scanners: int, n_tracks: int, tid: int) -> dict[str, Any]:
    req = info["requested"] if info["requested"] is not None else (math.nan, math.nan)
    return {"t": stamp - (rows[0]["stamp"] if rows else stamp), "stamp": stamp, "v": float(cmd[0]),
            "omega": float(cmd[1]), "v_req": float(req[0]), "omega_req": float(req[1]),
            "state": "" if state is None else state_name(state),
            "state_raw": "" if info["state_raw"] is None else state_name(info["state_raw"]),
            "policy": info["policy"] or "", "reason": info["reason"] or "", "stop": bool(info["stop"]),
            "scanners": scanners, **{k: int(info[k]) for k in SCAN_COUNTS}, "tracks": n_tracks,
            "dropped_tracks": int(info["dropped_tracks"]), "target_id": tid, "d_fwd": float(info["d_fwd"])}


def _write(out: Path, bag: Path, rows: list[dict[str, Any]], scans: list[str], tracks_topic: str,
           geometry: dict[str, tuple[tuple[float, float, float], bool]], plot: bool) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "commands.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.9f}" if k == "stamp" else f"{v:.6g}" if isinstance(v, float) else v)
                        for k, v in r.items()})
    summary: dict[str, Any] = {
        "bag": str(bag), "steps": len(rows), "duration_s": rows[-1]["t"],
        "valid_steps": sum(1 for r in rows if not r["reason"]),
        "reasons": dict(Counter(r["reason"] for r in rows if r["reason"])),
        "states": dict(Counter(r["state"] for r in rows if not r["reason"])),
        "policies": dict(Counter(r["policy"] for r in rows if not r["reason"])),
        "scan_topics": scans, "tracks_topic": tracks_topic,
        "mounts": {t: {"x_y_yaw": list(g[0]), "upside_down": g[1]} for t, g in geometry.items()},
        "outputs": {"csv": str(out / "commands.csv"), "summary": str(out / "summary.json")},
    }
    if plot:
        summary["outputs"]["plot"] = str(plot_replay(rows, out / "replay.png"))
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def plot_replay(rows: list[dict[str, Any]], path: Path) -> Path:
    """The command (v, omega; the policy's request dashed) and the classified state over time, steps that
    stopped for a reason marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([r["t"] for r in rows])
    fig, ax = plt.subplots(3, 1, figsize=(9, 6.5), sharex=True, gridspec_kw={"height_ratios": [2, 2, 1.3]})
    for a, key, unit in ((ax[0], "v", "m/s"), (ax[1], "omega", "rad/s")):
        a.plot(t, [r[key] for r in rows], label="command")
        a.plot(t, [r[key + "_req"] for r in rows], "--", lw=0.8, label="policy request")
        a.set_ylabel(f"{key} [{unit}]")
        a.grid(alpha=0.3)
    names = ["walk", "stand", "sit", "talk"]
    y = [names.index(r["state"]) if r["state"] in names else np.nan for r in rows]
    ax[2].step(t, y, where="post", label="state")
    bad = [i for i, r in enumerate(rows) if r["reason"]]
    for reason in sorted({rows[i]["reason"] for i in bad}):
        idx = [i for i in bad if rows[i]["reason"] == reason]
        ax[0].plot(t[idx], [rows[i]["v"] for i in idx], "x", ms=5, label=f"stop: {reason}")
    ax[2].set_yticks(range(4), names)
    ax[2].set_ylim(-0.5, 3.5)
    ax[2].set_xlabel("time since the first step [s]")
    ax[2].grid(alpha=0.3)
    ax[0].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> None:
    """``attend-run --bag FILE --policies DIR --out DIR`` (``--help`` for the options)."""
    from attend_jax.cli.common import run_cli

    ap = argparse.ArgumentParser(prog="attend-run", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--bag", help="ROS 1 .bag, ROS 2 bag folder or .mcap file")
    what.add_argument("--write-demo", metavar="PATH", help="write a synthetic bag to PATH and exit")
    ap.add_argument("--format", default="mcap", choices=["mcap", "sqlite3", "ros1"], help="of --write-demo")
    ap.add_argument("--policies", default="policies", help="exported per-state policies (DIR/walk, ...)")
    ap.add_argument("--out", default="runs/bag_replay", help="folder for commands.csv, summary.json, replay.png")
    ap.add_argument("--scan", action="append", default=None, metavar="TOPIC", help="scan topic (repeat; first = clock)")
    ap.add_argument("--tracks", default=None, metavar="TOPIC", help="the attend_msgs/msg/PersonTracks topic")
    ap.add_argument("--mount", action="append", default=[], metavar="TOPIC=x,y,yaw",
                    help="a scanner's pose in the base frame (m, m, rad), instead of /tf_static")
    ap.add_argument("--base-frame", default="base_link")
    ap.add_argument("--target-id", type=int, default=None, help="attend this track id (default: the message's)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a RuntimeConfig field")
    ap.add_argument("--no-plot", action="store_true")
    args = ap.parse_args(argv)

    def go() -> None:
        if args.write_demo:
            from attend_jax.runtime.bag_demo import write_demo_bag

            print(json.dumps({"demo_bag": str(write_demo_bag(args.write_demo, args.format))}))
            return
        summary = replay(args.bag, args.policies, args.out, args.scan, args.tracks, _parse_mounts(args.mount),
                         args.base_frame, args.target_id, runtime_config(args.set), plot=not args.no_plot)
        print(json.dumps(summary))

    run_cli(go)


if __name__ == "__main__":
    main()
