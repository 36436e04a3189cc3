"""env3, the second held-out world (docs/MODEL.md "Evaluation protocol", generalisation): its geometry against the
SPEC, measured with a brute-force numpy raycaster, and a few short protocol cases on it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from attend_jax.config import load_config
from attend_jax.env.env import world_sizes
from attend_jax.eval.protocol import evaluate, protocol_config
from attend_jax.paths import resolve_world
from attend_jax.sim.world import load_world, to_arrays

CORRIDOR_MAX_M = 2.6  # m, SPEC: "a corridor <= 2.6 m wide"


@pytest.fixture(scope="module")
def env3():
    return load_world(resolve_world("env3"))


def _ray(p: np.ndarray, u: np.ndarray, walls: np.ndarray) -> float:
    """Distance from p along unit u to the nearest wall segment (brute force; inf if none)."""
    best = math.inf
    for x1, y1, x2, y2 in walls:
        e = np.array([x2 - x1, y2 - y1])
        den = u[0] * (-e[1]) - u[1] * (-e[0])
        if abs(den) < 1e-12:
            continue
        r = np.array([x1, y1]) - p
        s = (r[0] * (-e[1]) - r[1] * (-e[0])) / den  # along the ray
        w = (u[0] * r[1] - u[1] * r[0]) / den  # along the segment
        if s > 1e-9 and -1e-9 <= w <= 1 + 1e-9:
            best = min(best, s)
    return best


def _widths(world, route: str, step: float = 0.1) -> list[tuple[float, float]]:
    """(distance along the route [m], free width across it [m]: the walls left plus right of the route)."""
    pts, out, s0 = world.routes[route], [], 0.0
    for a, b in zip(pts[:-1], pts[1:], strict=False):
        length = float(np.linalg.norm(b - a))
        u = (b - a) / length
        n = np.array([-u[1], u[0]])
        for s in np.arange(0.0, length, step):
            p = a + s * u
            out.append((s0 + s, _ray(p, n, world.walls) + _ray(p, -n, world.walls)))
        s0 += length
    return out


def test_env3_has_a_narrow_corridor_on_the_designated_route(env3):
    w = _widths(env3, env3.designated_route)
    narrow = np.array([s for s, width in w if width <= CORRIDOR_MAX_M])
    # the longest stretch of the route between walls at most 2.6 m apart (consecutive samples 0.1 m apart)
    runs = np.split(narrow, np.nonzero(np.diff(narrow) > 0.15)[0] + 1)
    longest = max(r[-1] - r[0] for r in runs)
    # the corridor between the hall and the T-junction (5 m of route) and the branch north of it (3.8 m); the
    # junction itself is wider (the branch opens on one side)
    assert longest >= 4.8 and 0.1 * len(narrow) >= 8.5
    widths = [width for _, width in w if width <= CORRIDOR_MAX_M]
    assert max(widths) == pytest.approx(2.4, abs=1e-6)  # the corridor's walls are 2.4 m apart


def _cross(u: np.ndarray, v: np.ndarray) -> float:
    return float(u[0] * v[1] - u[1] * v[0])


def _doorways(world) -> list[tuple[np.ndarray, np.ndarray]]:
    """Gaps of 0.9-2 m between the ends of two collinear wall segments: (jamb a, jamb b)."""
    out = []
    segs = world.walls
    for i, s in enumerate(segs):
        for t in segs[i + 1:]:
            u = (s[2:] - s[:2]) / np.linalg.norm(s[2:] - s[:2])
            if abs(_cross(u, t[:2] - s[:2])) > 1e-9 or abs(_cross(u, t[2:] - s[:2])) > 1e-9:
                continue  # not on one line
            for a in (s[:2], s[2:]):
                for b in (t[:2], t[2:]):
                    if 0.9 <= np.linalg.norm(a - b) <= 2.0:
                        out.append((a, b))
    return out


def _crosses(p1, p2, q1, q2) -> bool:
    d = lambda a, b, c: (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])  # noqa: E731
    return d(q1, q2, p1) * d(q1, q2, p2) < 0 and d(p1, p2, q1) * d(p1, p2, q2) < 0


def test_env3_doorways_pillars_and_plans(env3):
    doors = _doorways(env3)
    assert len(doors) >= 2
    main = env3.routes[env3.designated_route]
    through = [any(_crosses(a, b, j1, j2) for a, b in zip(main[:-1], main[1:], strict=False)) for j1, j2 in doors]
    assert any(through)  # the designated route walks through a doorway
    pillars = [d for d in env3.discs if d[3] >= 2.0]
    assert len(pillars) >= 4
    assert env3.chairs and env3.talk_spots and len(env3.crowd_areas) and env3.combined is not None
    # the slowest user (0.5 m/s) walks the designated route inside the 90 s time limit
    assert np.linalg.norm(np.diff(main, axis=0), axis=1).sum() / 0.5 < 90.0
    # it fits the default padded sizes (evaluate.py --world env3 runs without overrides)
    to_arrays(env3, world_sizes(load_config(None)))
    # a held-out world: not a copy of the training or the test world
    for other in ("env1", "env2"):
        assert load_world(resolve_world(other)).walls.shape != env3.walls.shape or \
            not np.allclose(load_world(resolve_world(other)).walls, env3.walls)


@pytest.mark.parametrize("scenario", ["walk", "combined"])
def test_protocol_runs_on_env3(scenario):
    cfg = protocol_config("geometric", scenario=scenario, world="env3")
    report, _ = evaluate("geometric", cfg, world="env3", trials=4, max_steps=60, chunk=20)
    assert report["world"] == "env3" and report["trials"] == 4 and report["crowd_replay"] is None
    assert report["case_list_version"].startswith(f"cases-v3-{scenario}-n4-")
    ended = report["goal"] + report["time_limit"] + report["collision"] + report["lost"] \
        - report["collision_and_lost"] + report["unfinished"]
    assert ended == 4
