"""World loader: the built-in worlds load; malformed worlds fail with one line naming file and item."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from attend_jax.sim.world import WorldError, WorldSizes, load_world, to_arrays
from attend_jax.sim.world_checks import parse_world

ENV1 = "configs/worlds/env1.yaml"
ENV2 = "configs/worlds/env2.yaml"


def _data(path: str = ENV1) -> dict:
    with open(path) as f:
        return yaml.safe_load(f)


@pytest.mark.parametrize("path", [ENV1, ENV2])
def test_builtin_worlds_load(path: str) -> None:
    w = load_world(path)
    assert len(w.walls) >= 8 and len(w.routes) >= 3 and w.chairs and w.talk_spots
    assert w.combined is not None
    arr = to_arrays(w, WorldSizes(max_walls=16, max_discs=12))
    assert arr.walls.shape == (16, 4) and int(arr.wall_mask.sum()) == len(w.walls)
    assert int(arr.disc_mask.sum()) == len(w.discs) + len(w.chairs)
    assert int(arr.disc_is_chair.sum()) == len(w.chairs)


def test_worlds_differ_and_batch_together() -> None:
    import jax
    import jax.numpy as jnp

    sizes = WorldSizes(max_walls=16, max_discs=12)
    a, b = to_arrays(load_world(ENV1), sizes), to_arrays(load_world(ENV2), sizes)
    stacked = jax.tree.map(lambda x, y: jnp.stack([x, y]), a, b)
    assert stacked.walls.shape == (2, 16, 4)
    assert not np.allclose(np.asarray(a.walls), np.asarray(b.walls))


def _expect(data: dict, fragment: str) -> None:
    with pytest.raises(WorldError) as e:
        parse_world(data, "w.yaml")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("w.yaml: ")
    assert fragment in msg, msg


def test_unknown_top_key() -> None:
    d = _data()
    d["wals"] = []
    _expect(d, "unknown key 'wals'")


def test_unknown_disc_key() -> None:
    d = _data()
    d["discs"][0]["radius"] = 1.0
    _expect(d, "discs[0]: unknown key 'radius'")


def test_zero_length_wall() -> None:
    d = _data()
    d["walls"].append([3.0, 3.0, 3.0, 3.0])
    _expect(d, "zero-length wall")


def test_negative_radius() -> None:
    d = _data()
    d["discs"][1]["r"] = -0.2
    _expect(d, "discs[1]: radius must be > 0")


def test_non_numeric_coordinate() -> None:
    d = _data()
    d["routes"]["main"][0] = ["a", 1.0]
    _expect(d, "routes.main[0]")


def test_route_crossing_wall() -> None:
    d = _data()
    # straight through the hall/corridor partition at x = 14 below the doorway
    d["routes"]["bad"] = [[10.0, 4.0], [18.0, 4.0]]
    _expect(d, "routes.bad[0]->[1]: crosses walls[")


def test_route_too_close_to_wall() -> None:
    d = _data()
    d["routes"]["bad"] = [[13.8, 2.0], [13.8, 6.0]]
    _expect(d, "routes.bad[0]->[1]: passes within")


def test_route_outside_world() -> None:
    d = _data()
    d["routes"]["bad"] = [[2.0, 3.0], [40.0, 3.0]]
    _expect(d, "routes.bad[1]: point (40, 3) lies outside bounds")


def test_chair_missing_route() -> None:
    d = _data()
    d["chairs"][0]["route"] = "nowhere"
    _expect(d, "chairs[0]: route: no route named 'nowhere'")


def test_combined_order() -> None:
    d = copy.deepcopy(_data())
    d["combined"]["stand_at"] = 7
    _expect(d, "combined: order must be")


def test_missing_file(tmp_path) -> None:
    with pytest.raises(WorldError, match="world file not found"):
        load_world(tmp_path / "nope.yaml")


def test_bad_yaml(tmp_path) -> None:
    p = tmp_path / "w.yaml"
    p.write_text("walls: [1, 2\n")
    with pytest.raises(WorldError, match="not valid YAML"):
        load_world(p)


def test_padding_overflow() -> None:
    w = load_world(ENV1)
    with pytest.raises(WorldError, match="exceed the padded size"):
        to_arrays(w, WorldSizes(max_walls=4))


def test_detour_access_must_not_be_the_first_waypoint() -> None:
    d = _data()
    d["chairs"][0]["access"] = 0
    _expect(d, "chairs[0]: access: expected a waypoint index 1..")
