"""A robot's laser scans -> the scan a policy was trained on: ROS ``LaserScan`` fields, REP 117, any geometry.

The simulator's scan (SPEC "LIDAR") is one 360 deg sweep of ``n`` beams from the robot's centre, beam k at
bearing ``2 pi k / n`` counter-clockwise from the heading, ranges clipped to ``[min_range, max_range]`` with
``max_range`` meaning "no return".  A robot has one or more scanners, each publishing a ``sensor_msgs/LaserScan``
in its own frame: beam i at ``angle_min + i * angle_increment`` (rad, counter-clockwise about the scanner's z
axis) from a scanner whose planar pose in the robot frame (x forward, y left) is ``mount = (x m, y m, yaw rad)``.
:class:`LaserScan` holds those fields; :func:`read_scans` accepts one, several, a message object with the same
attributes (a ``rosbags`` message), or a plain array of ``n_beams`` ranges in the simulator's own convention.

Beam values (REP 117; the message's own comment says values outside ``[range_min, range_max]`` are discarded):

=========================================  ============================  ===================================
value                                      REP 117 meaning               here
=========================================  ============================  ===================================
NaN                                        erroneous measurement         invalid
finite ``< range_min`` (0 and negatives)   outside the valid range       invalid
``-inf``                                   an object closer than range   a hit at ``range_min``
``[range_min, range_max)``                 a hit                         a hit
``>= range_max``, ``+inf``                 nothing within range          no return
=========================================  ============================  ===================================

Invalid beams are counted; the runtime refuses a scan whose invalid share (of all beams of all its scanners)
exceeds ``RuntimeConfig.max_invalid_share`` and otherwise treats them as no return.  A plain array uses
``range_min = 0`` and ``range_max = max_range`` (ranges below ``min_range`` are then clipped up to it, as the
simulator does).

Resampling onto the ``n`` centre rays (:func:`resample`)
--------------------------------------------------------
The scanners do not sit at the centre, so a centre ray passes through space that one scanner saw, another
saw, or neither (behind an object, as seen from the mount).  Each scanner's observation is its free-space
polygon: from the mount, each beam reaches its vertex (the hit; a beam without a hit, no return or invalid,
reaches ``max(range_max, max_range)``).  Between two neighbouring beams the polygon edge is

* the chord joining their vertices where both end on one surface (ranges within ``scan_edge_m``): exact on
  walls; on a person's disc (radius 0.25 m) seen from 1 m by 0.25 deg beams it lies 0.004 mm inside the rim;
* at a depth edge (ranges further apart, or one beam without a hit): the nearer beam continued out to the
  farther range (the nearer object's side, as if the object ended at that beam), then across to the farther
  vertex;
* nothing where neither beam hit (open space).

A centre ray's range is its nearest crossing of these edges, leaving out crossings where another scanner saw
more than ``scan_shadow_tol_m`` past the same point (that edge was the first scanner's shadow, not a
surface); no crossing = no return.  Where no scanner saw a stretch of the ray (a shadow), the ray stops at the
shadow's edge: apart from the one-beam wedge beside a depth edge, the resampled scan reports no space as free
that no scanner saw.  The error against the simulator's own 360 deg scan of the same scene, measured by
``tests/runtime/test_scan.py`` for two UST-20LX (270 deg, 0.25 deg) on opposite corners in random rooms: at
least 98 % of the rays whose whole stretch some scanner saw are within 1 cm; every such ray away from an
object's silhouette (its neighbours' ranges within 0.1 m of its own) is within ``scan_shadow_tol_m`` plus the
change to its neighbours; and no ray away from a silhouette reports farther than that (rays in a shadow report
nearer).  At a silhouette, a ray passing within about one scanner beam of the object's rim may see either
side, as a real 360 deg scanner would.

Coverage: a centre ray whose bearing lies outside every scanner's field of view (its beams' directions, far
field) is **blind**; it is reported as no return and counted, and the runtime refuses a scan whose blind share
exceeds ``RuntimeConfig.max_blind_share`` (0 by default: a robot with one 270 deg scanner states its blind
quarter by setting 0.25).  Everything here is numpy and never raises on bad data: problems are reason codes.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

F32 = np.float32
TWO_PI = 2.0 * math.pi
_FIELDS = ("angle_min", "angle_increment", "range_min", "range_max", "ranges")


@dataclass(frozen=True)
class LaserScan:
    """The fields of one ``sensor_msgs/LaserScan`` the runtime reads, and where its scanner sits."""

    angle_min: float  # rad, angle of ranges[0] in the scanner frame (counter-clockwise from its x axis)
    angle_increment: float  # rad, angle from one beam to the next (negative: a clockwise scanner)
    range_min: float  # m, below this a finite value is discarded (invalid); -inf = a hit at range_min
    range_max: float  # m, at or beyond this (and +inf) = no return
    ranges: np.ndarray  # (N,) float m, REP 117 values
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x m, y m, yaw rad of the scanner in the robot frame

    @classmethod
    def from_msg(cls, msg: object, mount: Sequence[float] = (0.0, 0.0, 0.0), upside_down: bool = False
                 ) -> LaserScan:
        """From any object with the LaserScan attributes (a ``rosbags`` message).  ``upside_down``: the scanner's
        z axis points down, so its angles turn clockwise in the robot frame (the angles are negated)."""
        s = -1.0 if upside_down else 1.0
        m: Any = msg
        x, y, yaw = (float(v) for v in mount)
        return cls(s * float(m.angle_min), s * float(m.angle_increment), float(m.range_min), float(m.range_max),
                   np.asarray(m.ranges), (x, y, yaw))


def plain_scan(ranges: np.ndarray, max_range: float) -> LaserScan:
    """The simulator's convention as a LaserScan: 360 deg from the robot's centre, beam k at ``2 pi k / n``."""
    n = ranges.shape[0]
    return LaserScan(0.0, TWO_PI / n, 0.0, float(max_range), ranges)


def _one(obj: object) -> LaserScan | None:
    """``obj`` as a LaserScan if it is one, has the message's attributes, or is a mapping with those keys."""
    if isinstance(obj, LaserScan):
        return obj
    if isinstance(obj, Mapping) and all(f in obj for f in _FIELDS):
        return LaserScan(obj["angle_min"], obj["angle_increment"], obj["range_min"], obj["range_max"], obj["ranges"],
                         obj.get("mount", (0.0, 0.0, 0.0)))
    if not isinstance(obj, (Mapping, np.ndarray)) and all(hasattr(obj, f) for f in _FIELDS):
        return LaserScan.from_msg(obj, getattr(obj, "mount", (0.0, 0.0, 0.0)))
    return None


def _well_formed(s: LaserScan) -> tuple[LaserScan | None, str | None]:
    try:
        r = np.asarray(s.ranges, np.float64)
        a0, da, lo, hi = (float(v) for v in (s.angle_min, s.angle_increment, s.range_min, s.range_max))
        mount = tuple(float(v) for v in s.mount)
    except (TypeError, ValueError):
        return None, "scan_type"
    if r.ndim != 1 or r.shape[0] == 0:
        return None, "scan_length"
    n = r.shape[0]
    ok = (all(math.isfinite(v) for v in (a0, da, lo, hi, *mount)) and len(mount) == 3 and da != 0.0
          and 0.0 <= lo < hi and (n - 1) * abs(da) <= TWO_PI + 1e-6)  # at most one turn
    if not ok:
        return None, "scan_malformed"
    return LaserScan(a0, da, lo, hi, r, mount), None  # type: ignore[arg-type]


def read_scans(obj: object, n_beams: int, max_range: float) -> tuple[tuple[LaserScan, ...] | None, str | None]:
    """What ``AttendantRuntime.step`` accepts as a scan -> ``(scanners, None)`` or ``(None, reason code)``.

    ``obj``: a :class:`LaserScan` or message-like object, a sequence of them (one per scanner), or a plain
    (n_beams,) array in the simulator's convention (:func:`plain_scan`).  Reason codes: ``scan_type`` (none of
    these), ``scan_length`` (a plain array of another length, an empty scan), ``scan_malformed`` (a LaserScan
    field outside its domain: non-finite, ``angle_increment`` 0, ``range_min`` negative or not below
    ``range_max``, more than one turn, a mount that is not 3 finite numbers).
    """
    one = _one(obj)
    if one is not None:
        items: list[LaserScan] = [one]
    elif isinstance(obj, (list, tuple)) and obj and all(_one(o) is not None for o in obj):
        items = [_one(o) for o in obj]  # type: ignore[misc]
    else:
        try:
            r = np.asarray(obj, dtype=np.float64)
        except (TypeError, ValueError):
            return None, "scan_type"
        if r.ndim != 1 or r.shape[0] != n_beams:
            return None, "scan_length"
        items = [plain_scan(r, max_range)]
    out = []
    for s in items:
        checked, reason = _well_formed(s)
        if reason:
            return None, reason
        out.append(checked)
    return tuple(out), None  # type: ignore[arg-type]


@dataclass(frozen=True)
class Beams:
    """The beams of all scanners, classified (REP 117)."""

    n: int  # beams in all scanners
    invalid: int  # NaN or finite below range_min
    no_return: int  # +inf or at / beyond range_max
    too_close: int  # -inf (a hit at range_min)
    hit_r: tuple[np.ndarray, ...]  # per scanner (N_s,) float64 m from the scanner, NaN where the beam did not hit


@functools.lru_cache(maxsize=16)
def _unit(angle0: float, step: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(cos, sin) (n,) float64 of the robot-frame directions ``angle0 + step * i`` (one scanner geometry)."""
    a = angle0 + step * np.arange(n)
    c, s = np.cos(a), np.sin(a)
    c.flags.writeable = s.flags.writeable = False  # shared by every scan of this geometry
    return c, s


def _dirs(s: LaserScan) -> tuple[np.ndarray, np.ndarray]:
    return _unit(s.mount[2] + s.angle_min, s.angle_increment, np.asarray(s.ranges).shape[0])


def classify_beams(scans: Sequence[LaserScan]) -> Beams:
    """Count the beam kinds and keep the hits' ranges (the table in the module docstring)."""
    n = invalid = no_return = too_close = 0
    rs = []
    for s in scans:
        r = np.asarray(s.ranges, np.float64)
        with np.errstate(invalid="ignore"):
            bad = np.isnan(r) | (np.isfinite(r) & (r < s.range_min))
            far = r >= s.range_max
        close = r == -np.inf
        rs.append(np.where(bad | far, np.nan, np.where(close, s.range_min, r)))
        n += r.shape[0]
        invalid += int(bad.sum())
        no_return += int(far.sum())
        too_close += int(close.sum())
    return Beams(n, invalid, no_return, too_close, tuple(rs))


def hit_points(scans: Sequence[LaserScan], beams: Beams) -> np.ndarray:
    """(M, 2) float64 m: the hits of all scanners as robot-frame points."""
    pts = []
    for s, rr in zip(scans, beams.hit_r, strict=True):
        c, sn = _dirs(s)
        hit = ~np.isnan(rr)
        pts.append(np.stack([s.mount[0] + rr[hit] * c[hit], s.mount[1] + rr[hit] * sn[hit]], -1))
    return np.concatenate(pts).reshape(-1, 2)


def is_plain(s: LaserScan, n_beams: int) -> bool:
    """The scan already is the ``n_beams`` centre rays (mount at the origin, beam k at 2 pi k / n)."""
    n = np.asarray(s.ranges).shape[0]
    return (n == n_beams and s.mount == (0.0, 0.0, 0.0) and abs(s.angle_increment - TWO_PI / n) < 1e-9
            and abs(math.remainder(s.angle_min, TWO_PI)) < 1e-9)


def blind_rays(scans: Sequence[LaserScan], n_beams: int) -> np.ndarray:
    """(n_beams,) bool: centre rays outside every scanner's field of view (far field, half a beam of margin)."""
    theta = TWO_PI * np.arange(n_beams) / n_beams
    covered = np.zeros(n_beams, bool)
    for s in scans:
        n, da = np.asarray(s.ranges).shape[0], s.angle_increment
        rel = np.mod((theta - s.mount[2] - s.angle_min) * math.copysign(1.0, da), TWO_PI)  # [0, 2 pi)
        half = 0.5 * abs(da) + 1e-9
        covered |= (rel <= (n - 1) * abs(da) + half) | (rel >= TWO_PI - half)
    return ~covered


def _crossings(a: np.ndarray, b: np.ndarray, n_beams: int) -> tuple[np.ndarray, np.ndarray]:
    """Centre rays crossing the segments a -> b ((S, 2) each, robot frame): ``(ray index, range m)``."""
    step = TWO_PI / n_beams
    fa = np.arctan2(a[:, 1], a[:, 0]) / step
    d = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(-1)) / step  # signed sweep a -> b
    lo, hi = np.minimum(fa, fa + d), np.maximum(fa, fa + d)
    k0 = np.ceil(lo - 1e-9).astype(np.int64)
    m = np.maximum(np.floor(hi + 1e-9).astype(np.int64) - k0 + 1, 0)
    m = np.where(np.abs(d) * step < 0.5 * math.pi, m, 0)  # a piece sweeping a quarter turn passes the robot itself
    seg = np.repeat(np.arange(a.shape[0]), m)
    k = k0[seg] + (np.arange(seg.shape[0]) - np.repeat(np.cumsum(m) - m, m))
    th = k * step
    ux, uy = np.cos(th), np.sin(th)
    e = b[seg] - a[seg]
    den = ux * e[:, 1] - uy * e[:, 0]  # cross(u, e)
    num = a[seg, 0] * e[:, 1] - a[seg, 1] * e[:, 0]  # cross(a, e)
    near = np.minimum(np.hypot(a[seg, 0], a[seg, 1]), np.hypot(b[seg, 0], b[seg, 1]))
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(np.abs(den) > 1e-12, num / den, near)  # a ray along the segment: its near end
    return np.mod(k, n_beams), s


@dataclass(frozen=True)
class _Fan:
    """One scanner's observed free space: the polygon through its beams' vertices (module docstring)."""

    scan: LaserScan
    rho: np.ndarray  # (N,) m, mount -> vertex: the hit, or max(range_max, far_m) for a beam without one
    xy: np.ndarray  # (N, 2) m, the vertices, robot frame
    far: np.ndarray  # (N,) bool, the beam has no hit
    i0: np.ndarray  # (W,) int, first beam of each wedge between neighbouring beams
    i1: np.ndarray  # (W,) int, its second beam (the first one again where the beams close a full turn)
    depth_edge: np.ndarray  # (W,) bool, the two beams end on different objects


def _fan(s: LaserScan, hit_r: np.ndarray, far_m: float, edge_m: float) -> _Fan:
    far = np.isnan(hit_r)
    rho = np.where(far, max(s.range_max, far_m), hit_r)
    c, sn = _dirs(s)
    xy = np.stack([s.mount[0] + rho * c, s.mount[1] + rho * sn], -1)
    n = rho.shape[0]
    wraps = n > 1 and abs(n * abs(s.angle_increment) - TWO_PI) < 0.5 * abs(s.angle_increment)
    i0 = np.arange(n if wraps else n - 1)
    i1 = np.mod(i0 + 1, n)
    depth_edge = (far[i0] != far[i1]) | (np.abs(rho[i0] - rho[i1]) > edge_m)
    return _Fan(s, rho, xy, far, i0, i1, depth_edge)


def _pieces(f: _Fan) -> tuple[np.ndarray, np.ndarray]:
    """The polygon's edges a centre ray can cross, (E, 2) start and end points: the chord across each wedge
    that one surface fills; at a depth edge, the nearer beam continued out to the farther vertex's range
    (the nearer object's side, as if it ended at that beam) and the piece from there to the farther vertex
    (unless that beam has no hit); nothing across a wedge of two beams without a hit (open space)."""
    i0, i1, rho, xy = f.i0, f.i1, f.rho, f.xy
    surf = ~f.depth_edge & ~(f.far[i0] & f.far[i1])
    near = np.where(rho[i0] <= rho[i1], i0, i1)[f.depth_edge]
    other = np.where(rho[i0] <= rho[i1], i1, i0)[f.depth_edge]
    m = np.asarray(f.scan.mount[:2])
    q = m + (xy[near] - m) * (rho[other] / rho[near])[:, None]  # the nearer beam at the farther range
    hit = ~f.far[other]
    return (np.concatenate([xy[i0[surf]], xy[near], q[hit]]),
            np.concatenate([xy[i1[surf]], q, xy[other][hit]]))


def _boundary(f: _Fan, phi: np.ndarray) -> np.ndarray:
    """(Q,) m: distance from the mount of ``f`` to its polygon's edge along robot-frame directions ``phi``;
    ``-inf`` outside its field of view."""
    s, rho = f.scan, f.rho
    da = abs(s.angle_increment)
    x = np.mod((phi - s.mount[2] - s.angle_min) * math.copysign(1.0, s.angle_increment), TWO_PI) / da
    w = np.floor(x).astype(np.int64)
    inside = w < f.i0.shape[0]
    w = np.minimum(w, f.i0.shape[0] - 1)
    r0, r1 = rho[f.i0[w]], rho[f.i1[w]]
    r0 = np.where(f.depth_edge[w], np.maximum(r0, r1), r0)  # a depth edge: the farther range across
    r1 = np.where(f.depth_edge[w], r0, r1)
    a = (x - w) * da  # rad from the wedge's first beam
    # the line through (r0, 0) and (r1, da) in polar coordinates about the mount
    with np.errstate(divide="ignore", invalid="ignore"):
        edge = r0 * r1 * math.sin(da) / (r0 * np.sin(a) + r1 * np.sin(da - a))
    return np.where(inside, np.where(a < 1e-12, r0, edge), -np.inf)


def resample(scans: Sequence[LaserScan], beams: Beams, n_beams: int, far_m: float, edge_m: float,
             shadow_tol_m: float) -> np.ndarray:
    """(n_beams,) float64 m: range of each centre ray (``inf`` = no return) from the scanners (module docstring).

    ``far_m``: m, the range that means "no return" to the policy (beams without a hit reach at least this);
    ``edge_m``: m, neighbouring beams whose ranges differ by more are on different objects;
    ``shadow_tol_m``: m, a crossing of one scanner's edge is dropped when another scanner saw more than this
    farther past the same point.
    """
    fans = [_fan(s, rr, far_m, edge_m) for s, rr in zip(scans, beams.hit_r, strict=True)]
    out = np.full(n_beams, np.inf)
    for x, f in enumerate(fans):
        k, r = _crossings(*_pieces(f), n_beams)
        keep = r > 0.0
        th = TWO_PI * k / n_beams
        px, py = r * np.cos(th), r * np.sin(th)
        for y, g in enumerate(fans):
            if y != x:
                mx, my = g.scan.mount[0], g.scan.mount[1]
                seen = _boundary(g, np.arctan2(py - my, px - mx))
                keep &= ~(seen - np.hypot(px - mx, py - my) > shadow_tol_m)  # g saw past it: not a surface
        np.minimum.at(out, k[keep], r[keep])
    return out
