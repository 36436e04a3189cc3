"""Validating parser of world mappings (:func:`parse_world`): every item checked, then the geometry.

The format is described in :mod:`attend_jax.sim.world`.  Unknown keys, malformed geometry (a zero-length
wall, a negative radius, a non-numeric coordinate), routes with fewer than two points, routes that cross a
wall or pass closer than :data:`~attend_jax.sim.world.ROUTE_CLEARANCE` to one, points outside ``bounds`` and
references to missing routes raise :class:`~attend_jax.sim.world.WorldError` with a one-line message naming
the file and the item, e.g. ``env1.yaml: routes.main[2]->[3]: crosses walls[5]``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from attend_jax.sim.world import ROUTE_CLEARANCE, Chair, Combined, TalkSpot, World, WorldError

_TOP_KEYS = {
    "name", "bounds", "walls", "discs", "chairs", "routes", "crowd_areas", "talk_spots",
    "designated_route", "combined",
}


# ----------------------------------------------------------------------------------------------------------
# Geometry helpers (numpy, load time only).
# ----------------------------------------------------------------------------------------------------------


def _seg_intersect(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> bool:
    """True when closed segments p1p2 and q1q2 intersect (touching counts)."""

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    def on_seg(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> bool:
        return min(a[0], b[0]) - 1e-12 <= c[0] <= max(a[0], b[0]) + 1e-12 and \
            min(a[1], b[1]) - 1e-12 <= c[1] <= max(a[1], b[1]) + 1e-12

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return True
    return (d1 == 0 and on_seg(q1, q2, p1)) or (d2 == 0 and on_seg(q1, q2, p2)) or \
        (d3 == 0 and on_seg(p1, p2, q1)) or (d4 == 0 and on_seg(p1, p2, q2))


def _point_seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = 0.0 if not ab.any() else float(np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def _seg_seg_dist(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> float:
    if _seg_intersect(p1, p2, q1, q2):
        return 0.0
    return min(_point_seg_dist(p1, q1, q2), _point_seg_dist(p2, q1, q2),
               _point_seg_dist(q1, p1, p2), _point_seg_dist(q2, p1, p2))


# ----------------------------------------------------------------------------------------------------------
# Parsing.
# ----------------------------------------------------------------------------------------------------------


class _Ctx:
    def __init__(self, path: str) -> None:
        self.path = path

    def fail(self, item: str, msg: str) -> WorldError:
        return WorldError(f"{self.path}: {item}: {msg}")

    def num(self, v: Any, item: str) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
            raise self.fail(item, f"expected a finite number, got {v!r}")
        return float(v)

    def point(self, v: Any, item: str) -> np.ndarray:
        if not isinstance(v, list | tuple) or len(v) != 2:
            raise self.fail(item, f"expected a point [x, y], got {v!r}")
        return np.array([self.num(v[0], item), self.num(v[1], item)])

    def keys(self, d: Any, item: str, required: set[str], optional: set[str] = frozenset()) -> dict:
        if not isinstance(d, dict):
            raise self.fail(item, f"expected a mapping, got {d!r}")
        for k in d:
            if k not in required | optional:
                raise self.fail(item, f"unknown key {k!r} (known: {', '.join(sorted(required | optional))})")
        for k in required:
            if k not in d:
                raise self.fail(item, f"missing key {k!r}")
        return d


def parse_world(data: Any, path: str = "<world>") -> World:
    """Validate a world mapping (as read from YAML) and return a :class:`World`."""
    ctx = _Ctx(path)
    if not isinstance(data, dict):
        raise WorldError(f"{path}: top level must be a mapping")
    for k in data:
        if k not in _TOP_KEYS:
            raise WorldError(f"{path}: unknown key {k!r} (known: {', '.join(sorted(_TOP_KEYS))})")
    for k in ("bounds", "walls", "routes"):
        if k not in data:
            raise WorldError(f"{path}: missing key {k!r}")

    b = data["bounds"]
    if not isinstance(b, list) or len(b) != 4:
        raise ctx.fail("bounds", f"expected [xmin, ymin, xmax, ymax], got {b!r}")
    bounds = tuple(ctx.num(v, "bounds") for v in b)
    if not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
        raise ctx.fail("bounds", "must have xmin < xmax and ymin < ymax")

    def inside(p: np.ndarray, item: str) -> None:
        if not (bounds[0] <= p[0] <= bounds[2] and bounds[1] <= p[1] <= bounds[3]):
            raise ctx.fail(item, f"point ({p[0]:g}, {p[1]:g}) lies outside bounds {list(bounds)}")

    # walls
    segs: list[np.ndarray] = []
    labels: list[str] = []
    if not isinstance(data["walls"], list):
        raise ctx.fail("walls", "expected a list")
    for i, w in enumerate(data["walls"]):
        item = f"walls[{i}]"
        if isinstance(w, dict):
            ctx.keys(w, item, {"polyline"}, {"closed"})
            pts = w["polyline"]
            if not isinstance(pts, list) or len(pts) < 2:
                raise ctx.fail(item, "polyline needs at least two points")
            pp = [ctx.point(p, f"{item}.polyline[{j}]") for j, p in enumerate(pts)]
            closed = w.get("closed", False)
            if not isinstance(closed, bool):
                raise ctx.fail(item, f"closed: expected true/false, got {closed!r}")
            if closed:
                pp.append(pp[0])
            for j in range(len(pp) - 1):
                segs.append(np.concatenate([pp[j], pp[j + 1]]))
                labels.append(f"{item}.polyline[{j}]")
        elif isinstance(w, list) and len(w) == 4:
            segs.append(np.array([ctx.num(v, item) for v in w]))
            labels.append(item)
        else:
            raise ctx.fail(item, f"expected [x1, y1, x2, y2] or {{polyline: [...]}}, got {w!r}")
    for s, lab in zip(segs, labels, strict=True):
        if math.hypot(s[2] - s[0], s[3] - s[1]) < 1e-6:
            raise ctx.fail(lab, "zero-length wall segment")
        inside(s[:2], lab)
        inside(s[2:], lab)
    walls = np.asarray(segs, dtype=np.float64).reshape(-1, 4)

    # discs
    discs = []
    for i, d in enumerate(data.get("discs") or []):
        item = f"discs[{i}]"
        ctx.keys(d, item, {"x", "y", "r"}, {"height"})
        x, y, r = ctx.num(d["x"], item), ctx.num(d["y"], item), ctx.num(d["r"], item)
        h = ctx.num(d.get("height", 2.0), item)
        if r <= 0:
            raise ctx.fail(item, f"radius must be > 0, got {r:g}")
        if h <= 0:
            raise ctx.fail(item, f"height must be > 0, got {h:g}")
        inside(np.array([x, y]), item)
        discs.append([x, y, r, h])
    discs_arr = np.asarray(discs, dtype=np.float64).reshape(-1, 4)

    # routes
    routes: dict[str, np.ndarray] = {}
    if not isinstance(data["routes"], dict) or not data["routes"]:
        raise ctx.fail("routes", "expected a non-empty mapping name -> [[x, y], ...]")
    for name, pts in data["routes"].items():
        item = f"routes.{name}"
        if not isinstance(pts, list) or len(pts) < 2:
            raise ctx.fail(item, "a route needs at least two waypoints")
        arr = np.array([ctx.point(p, f"{item}[{j}]") for j, p in enumerate(pts)])
        for j, p in enumerate(arr):
            inside(p, f"{item}[{j}]")
        routes[str(name)] = arr

    chairs: list[Chair] = []
    for i, c in enumerate(data.get("chairs") or []):
        item = f"chairs[{i}]"
        ctx.keys(c, item, {"x", "y", "yaw_deg", "route", "access"})
        ch = Chair(ctx.num(c["x"], item), ctx.num(c["y"], item), math.radians(ctx.num(c["yaw_deg"], item)),
                   str(c["route"]), c["access"])
        inside(np.array([ch.x, ch.y]), item)
        chairs.append(ch)

    spots: list[TalkSpot] = []
    for i, t in enumerate(data.get("talk_spots") or []):
        item = f"talk_spots[{i}]"
        ctx.keys(t, item, {"x", "y", "route", "access"})
        sp = TalkSpot(ctx.num(t["x"], item), ctx.num(t["y"], item), str(t["route"]), t["access"])
        inside(np.array([sp.x, sp.y]), item)
        spots.append(sp)

    areas = []
    for i, a in enumerate(data.get("crowd_areas") or []):
        item = f"crowd_areas[{i}]"
        if not isinstance(a, list) or len(a) != 4:
            raise ctx.fail(item, f"expected [xmin, ymin, xmax, ymax], got {a!r}")
        r = [ctx.num(v, item) for v in a]
        if not (r[0] < r[2] and r[1] < r[3]):
            raise ctx.fail(item, "must have xmin < xmax and ymin < ymax")
        inside(np.array(r[:2]), item)
        inside(np.array(r[2:]), item)
        areas.append(r)
    areas_arr = np.asarray(areas, dtype=np.float64).reshape(-1, 4)

    designated = data.get("designated_route", next(iter(routes)))
    if designated not in routes:
        raise ctx.fail("designated_route", f"no route named {designated!r}")

    combined = None
    if data.get("combined") is not None:
        c = ctx.keys(data["combined"], "combined", {"route", "stand_at", "chair", "talk_spot"})
        combined = Combined(str(c["route"]), c["stand_at"], c["chair"], c["talk_spot"])

    world = World(
        name=str(data.get("name", Path(path).stem)), path=path, bounds=bounds,  # type: ignore[arg-type]
        walls=walls, discs=discs_arr, chairs=tuple(chairs), routes=routes, crowd_areas=areas_arr,
        talk_spots=tuple(spots), designated_route=designated, combined=combined,
    )
    _check_geometry(world, ctx)
    return world


def _check_access(ctx: _Ctx, world: World, item: str, route: str, access: Any, target: np.ndarray) -> None:
    if route not in world.routes:
        raise ctx.fail(item, f"route: no route named {route!r}")
    n = len(world.routes[route])
    # >= 1: the target starts on the route's first leg, past waypoint 0, so a detour there would be skipped
    if isinstance(access, bool) or not isinstance(access, int) or not 1 <= access < n:
        raise ctx.fail(item, f"access: expected a waypoint index 1..{n - 1} of route {route!r}, got {access!r}")
    a = world.routes[route][access]
    _check_path(ctx, world, f"{item} (from {route}[{access}])", a, target)


def _check_path(ctx: _Ctx, world: World, item: str, a: np.ndarray, b: np.ndarray,
                skip_disc: int | None = None) -> None:
    for k, w in enumerate(world.walls):
        if _seg_intersect(a, b, w[:2], w[2:]):
            raise ctx.fail(item, f"crosses walls[{k}]")
        if _seg_seg_dist(a, b, w[:2], w[2:]) < ROUTE_CLEARANCE:
            raise ctx.fail(item, f"passes within {ROUTE_CLEARANCE} m of walls[{k}]")
    for k, d in enumerate(world.all_discs()):
        if k == skip_disc:
            continue
        if _point_seg_dist(d[:2], a, b) < d[2] + ROUTE_CLEARANCE - 0.2:
            label = f"discs[{k}]" if k < len(world.discs) else f"chairs[{k - len(world.discs)}]"
            raise ctx.fail(item, f"passes through {label}")


def _check_geometry(world: World, ctx: _Ctx) -> None:
    for name, pts in world.routes.items():
        for j in range(len(pts) - 1):
            _check_path(ctx, world, f"routes.{name}[{j}]->[{j + 1}]", pts[j], pts[j + 1])
    n_disc = len(world.discs)
    for i, c in enumerate(world.chairs):
        if not isinstance(c.access, int):
            raise ctx.fail(f"chairs[{i}]", f"access: expected an integer, got {c.access!r}")
        # the path to the seat may of course end next to its own chair body
        if c.route not in world.routes:
            raise ctx.fail(f"chairs[{i}]", f"route: no route named {c.route!r}")
        n = len(world.routes[c.route])
        if not 1 <= c.access < n:  # >= 1 for the same reason as talk spots (see _check_access)
            raise ctx.fail(f"chairs[{i}]", f"access: expected a waypoint index 1..{n - 1}, got {c.access}")
        a = world.routes[c.route][c.access]
        seat = np.array([c.x, c.y])
        for k, w in enumerate(world.walls):
            if _seg_intersect(a, seat, w[:2], w[2:]):
                raise ctx.fail(f"chairs[{i}] (from {c.route}[{c.access}])", f"crosses walls[{k}]")
        for k, d in enumerate(world.all_discs()):
            if k != n_disc + i and _point_seg_dist(d[:2], a, seat) < d[2] + 0.25:
                raise ctx.fail(f"chairs[{i}] (from {c.route}[{c.access}])", f"passes through obstacle {k}")
    for i, t in enumerate(world.talk_spots):
        _check_access(ctx, world, f"talk_spots[{i}]", t.route, t.access, np.array([t.x, t.y]))
    for i, a in enumerate(world.crowd_areas):
        corners = [a[[0, 1]], a[[2, 1]], a[[2, 3]], a[[0, 3]]]
        for k, w in enumerate(world.walls):
            for j in range(4):
                if _seg_seg_dist(corners[j], corners[(j + 1) % 4], w[:2], w[2:]) < 0.3:
                    raise ctx.fail(f"crowd_areas[{i}]", f"touches walls[{k}] (keep 0.3 m clear)")
    c = world.combined
    if c is not None:
        if c.route not in world.routes:
            raise ctx.fail("combined", f"route: no route named {c.route!r}")
        n = len(world.routes[c.route])
        if not isinstance(c.stand_at, int) or not 0 < c.stand_at < n - 1:
            raise ctx.fail("combined", f"stand_at: expected an inner waypoint index 1..{n - 2}")
        if not isinstance(c.chair, int) or not 0 <= c.chair < len(world.chairs):
            raise ctx.fail("combined", f"chair: expected an index 0..{len(world.chairs) - 1}")
        if not isinstance(c.talk_spot, int) or not 0 <= c.talk_spot < len(world.talk_spots):
            raise ctx.fail("combined", f"talk_spot: expected an index 0..{len(world.talk_spots) - 1}")
        ch, sp = world.chairs[c.chair], world.talk_spots[c.talk_spot]
        if ch.route != c.route or sp.route != c.route:
            raise ctx.fail("combined", "its chair and talk spot must be accessed from the combined route")
        if not c.stand_at < ch.access < sp.access < n - 1:
            raise ctx.fail("combined", "order must be stand_at < chair access < talk spot access < last waypoint")
