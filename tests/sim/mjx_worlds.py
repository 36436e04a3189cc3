"""Small worlds shared by the MJX tests (not a test module)."""

from __future__ import annotations

from attend_jax.sim.world import World
from attend_jax.sim.world_checks import parse_world

#: 12 m x 8 m room, one interior wall, two pillars; free space around (5, 3.5) for turning circles
ROOM = {
    "name": "mjx_room",
    "bounds": [0.0, 0.0, 12.0, 8.0],
    "walls": [{"polyline": [[0.0, 0.0], [12.0, 0.0], [12.0, 8.0], [0.0, 8.0]], "closed": True},
              [9.0, 1.0, 9.0, 3.0]],
    "discs": [{"x": 10.5, "y": 6.0, "r": 0.3, "height": 2.0}, {"x": 2.0, "y": 6.5, "r": 0.4, "height": 1.0}],
    "routes": {"main": [[1.0, 1.0], [5.0, 1.0]]},
}

#: the bare 12 m x 8 m box (convex: the centre and both corners see the same walls)
BOX = {
    "name": "mjx_box",
    "bounds": [0.0, 0.0, 12.0, 8.0],
    "walls": [{"polyline": [[0.0, 0.0], [12.0, 0.0], [12.0, 8.0], [0.0, 8.0]], "closed": True}],
    "routes": {"main": [[1.0, 1.0], [5.0, 1.0]]},
}


def room() -> World:
    return parse_world(ROOM, "mjx_room")


def box() -> World:
    return parse_world(BOX, "mjx_box")
