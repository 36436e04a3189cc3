"""World files: YAML format, validating loader, and fixed-size padded arrays.

A world file (``configs/worlds/*.yaml``) is a mapping with these keys (metres, degrees for yaw)::

    name: env1                      # free text
    bounds: [xmin, ymin, xmax, ymax]  # everything must lie inside
    walls:                          # wall segments and polylines
      - [x1, y1, x2, y2]
      - {polyline: [[x, y], [x, y], ...], closed: false}
    discs:                          # static cylinders: pillars, bins, trees
      - {x: 1.0, y: 2.0, r: 0.3, height: 2.0}
    chairs:                         # a seat; the person sits at (x, y) facing yaw_deg
      - {x: 3.0, y: 1.0, yaw_deg: 90.0, route: main, access: 2}
    routes:                         # named waypoint lists, walkable by people (validated)
      main: [[x, y], [x, y], ...]
    crowd_areas:                    # axis-aligned rectangles where crowd members stand and talk
      - [xmin, ymin, xmax, ymax]
    talk_spots:                     # where the target meets a waiting partner
      - {x: 5.0, y: 2.0, route: main, access: 3}
    designated_route: main          # the evaluation protocol's target route
    combined: {route: main, stand_at: 1, chair: 0, talk_spot: 0}   # paper Fig. 16 scenario

``access`` names the waypoint of ``route`` from which a person steps off to the chair / talk spot; the straight
line between them must be clear.  A chair is an obstacle for the robot and the LIDAR: its body is a disc of
``chair_radius`` centred ``chair_offset`` behind the seat point (opposite to ``yaw_deg``), so the seated person
sits in front of it.

:func:`load_world` reads a file and validates it with :func:`attend_jax.sim.world_checks.parse_world`: a
malformed world raises :class:`WorldError` with a one-line message naming the file and the item, e.g.
``env1.yaml: routes.main[2]->[3]: crosses walls[5]``.

:func:`to_arrays` turns a world into :class:`WorldArrays`, padded to the static sizes in ``EnvConfig`` with
boolean masks, so different worlds stack (``jax.tree.map(jnp.stack, ...)``) and batch together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

#: default chair body (see module docstring)
CHAIR_RADIUS = 0.25  # m
CHAIR_OFFSET = 0.35  # m, seat point to chair-body centre
CHAIR_HEIGHT = 0.9  # m, for the panoramic image
WALL_HEIGHT = 2.5  # m, for the panoramic image
ROUTE_CLEARANCE = 0.45  # m, routes keep at least this far from walls and discs (a person disc is 0.25 m)


class WorldError(ValueError):
    """A world file is malformed.  The message is one line naming the file and the item."""


@dataclass(frozen=True)
class Chair:
    x: float
    y: float
    yaw: float  # rad, facing of the seated person
    route: str
    access: int


@dataclass(frozen=True)
class TalkSpot:
    x: float
    y: float
    route: str
    access: int


@dataclass(frozen=True)
class Combined:
    route: str
    stand_at: int
    chair: int
    talk_spot: int


@dataclass(frozen=True)
class World:
    """A validated world in plain numpy / Python form."""

    name: str
    path: str
    bounds: tuple[float, float, float, float]
    walls: np.ndarray  # (S, 4) float64 segments x1, y1, x2, y2
    discs: np.ndarray  # (D, 4) float64 x, y, r, height (pillars only; chair bodies are added by to_arrays)
    chairs: tuple[Chair, ...]
    routes: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (n, 2)
    crowd_areas: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # (A, 4)
    talk_spots: tuple[TalkSpot, ...] = ()
    designated_route: str = ""
    combined: Combined | None = None

    @property
    def route_names(self) -> list[str]:
        return list(self.routes)

    def chair_bodies(self) -> np.ndarray:
        """(K, 4) chair obstacle discs x, y, r, height."""
        out = []
        for c in self.chairs:
            out.append([c.x - CHAIR_OFFSET * math.cos(c.yaw), c.y - CHAIR_OFFSET * math.sin(c.yaw),
                        CHAIR_RADIUS, CHAIR_HEIGHT])
        return np.asarray(out, dtype=np.float64).reshape(-1, 4)

    def all_discs(self) -> np.ndarray:
        """(D + K, 4): pillars then chair bodies."""
        return np.concatenate([self.discs, self.chair_bodies()], axis=0)


def load_world(path: str | Path) -> World:
    """Read and validate a world YAML file.  Raises :class:`WorldError` (one line) on any problem."""
    p = Path(path)
    if not p.is_file():
        raise WorldError(f"{p}: world file not found")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise WorldError(f"{p}: not valid YAML{at}") from None
    # imported here: world_checks builds this module's World, so it imports this module at its top
    from attend_jax.sim.world_checks import parse_world

    return parse_world(data, str(p))


# ----------------------------------------------------------------------------------------------------------
# Padded arrays.
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WorldSizes:
    """Static padding sizes; worlds padded to the same sizes batch together."""

    max_walls: int = 64
    max_discs: int = 32
    max_routes: int = 8
    max_route_points: int = 16
    max_chairs: int = 8
    max_areas: int = 8
    max_spots: int = 8


def to_arrays(world: World, sizes: WorldSizes) -> Any:
    """Pad a world into a :class:`attend_jax.sim.types.WorldArrays` (jnp arrays, float32)."""
    import jax.numpy as jnp

    from attend_jax.sim.types import WorldArrays

    def pad(arr: np.ndarray, n: int, what: str, fill: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        arr = np.asarray(arr, dtype=np.float64)
        if len(arr) > n:
            raise WorldError(f"{world.path}: {len(arr)} {what} exceed the padded size {n}; raise it in the config")
        out = np.full((n,) + arr.shape[1:], fill, dtype=np.float64)
        out[: len(arr)] = arr
        mask = np.zeros(n, dtype=bool)
        mask[: len(arr)] = True
        return out, mask

    walls, wall_mask = pad(world.walls, sizes.max_walls, "wall segments")
    discs_all = world.all_discs()
    discs, disc_mask = pad(discs_all, sizes.max_discs, "discs + chairs")
    n_pillars = len(world.discs)
    disc_is_chair = np.zeros(sizes.max_discs, dtype=bool)
    disc_is_chair[n_pillars: n_pillars + len(world.chairs)] = True
    names = world.route_names
    if len(names) > sizes.max_routes:
        raise WorldError(f"{world.path}: {len(names)} routes exceed the padded size {sizes.max_routes}")
    routes = np.zeros((sizes.max_routes, sizes.max_route_points, 2))
    route_len = np.zeros(sizes.max_routes, dtype=np.int32)
    for i, n in enumerate(names):
        r = world.routes[n]
        if len(r) > sizes.max_route_points:
            raise WorldError(f"{world.path}: routes.{n} has {len(r)} waypoints, more than the padded "
                             f"size {sizes.max_route_points}; raise env.max_route_points")
        routes[i, : len(r)] = r
        routes[i, len(r):] = r[-1]
        route_len[i] = len(r)
    route_mask = route_len > 0
    ch = np.array([[c.x, c.y, c.yaw, names.index(c.route), c.access] for c in world.chairs]).reshape(-1, 5)
    chairs, chair_mask = pad(ch, sizes.max_chairs, "chairs")
    sp = np.array([[t.x, t.y, names.index(t.route), t.access] for t in world.talk_spots]).reshape(-1, 4)
    spots, spot_mask = pad(sp, sizes.max_spots, "talk spots")
    areas, area_mask = pad(world.crowd_areas, sizes.max_areas, "crowd areas")
    if world.combined is not None:
        c = world.combined
        combined = np.array([names.index(c.route), c.stand_at, c.chair, c.talk_spot], dtype=np.int32)
    else:
        combined = np.array([-1, 0, 0, 0], dtype=np.int32)
    f32 = jnp.float32
    return WorldArrays(
        walls=jnp.asarray(walls, f32), wall_mask=jnp.asarray(wall_mask),
        discs=jnp.asarray(discs[:, :3], f32), disc_height=jnp.asarray(discs[:, 3], f32),
        disc_mask=jnp.asarray(disc_mask), disc_is_chair=jnp.asarray(disc_is_chair),
        routes=jnp.asarray(routes, f32), route_len=jnp.asarray(route_len), route_mask=jnp.asarray(route_mask),
        chair_pose=jnp.asarray(chairs[:, :3], f32), chair_route=jnp.asarray(chairs[:, 3], jnp.int32),
        chair_access=jnp.asarray(chairs[:, 4], jnp.int32), chair_mask=jnp.asarray(chair_mask),
        spot_pos=jnp.asarray(spots[:, :2], f32), spot_route=jnp.asarray(spots[:, 2], jnp.int32),
        spot_access=jnp.asarray(spots[:, 3], jnp.int32), spot_mask=jnp.asarray(spot_mask),
        areas=jnp.asarray(areas, f32), area_mask=jnp.asarray(area_mask),
        designated_route=jnp.asarray(names.index(world.designated_route), jnp.int32),
        combined=jnp.asarray(combined),
        bounds=jnp.asarray(world.bounds, f32),
    )
