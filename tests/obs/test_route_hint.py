"""The user's-route channel of the LDM (obs.route_hint): geometry against a brute-force oracle, the numpy
twin against JAX, the env's channel against the plan it is drawn from, and the config's checks."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from attend_jax.config import ConfigError, load_config
from attend_jax.env.env import make_env
from attend_jax.obs import maps as maps_jax
from attend_jax.obs import observations as obs_jax
from attend_jax.runtime import maps_np
from attend_jax.runtime import observations_np as obs_np

SQRT2 = float(np.sqrt(2.0))


def _brute_field(nodes: np.ndarray, length_m: float, n: int, window_m: float = 2.5) -> np.ndarray:
    """Distance / window_m (capped at sqrt 2) from each cell centre to the polyline ``nodes`` sampled every
    0.5 mm along its first ``length_m`` metres: no segment algebra."""
    pts, left = [nodes[0]], length_m
    for a, b in zip(nodes[:-1], nodes[1:], strict=True):
        seg = float(np.linalg.norm(b - a))
        if left <= 0.0:
            break
        take = min(seg, left)
        k = max(2, int(take / 5e-4) + 1)
        t = np.linspace(0.0, take / max(seg, 1e-12), k)
        pts.extend(a + t[:, None] * (b - a))
        left -= seg
    pts = np.asarray(pts)
    c = window_m / 2 - (np.arange(n) + 0.5) * window_m / n
    d = np.sqrt((c[:, None, None] - pts[:, 0]) ** 2 + (c[None, :, None] - pts[:, 1]) ** 2).min(-1)
    return np.minimum(d / window_m, SQRT2)


def _jax_field(start, start_valid, pts, valid, length_m, n):
    a, b, ok = maps_jax.route_segments(jnp.asarray(start, jnp.float32), jnp.asarray(start_valid),
                                       jnp.asarray(pts, jnp.float32), jnp.asarray(valid), length_m)
    return np.asarray(maps_jax.route_field(a, b, ok, n, 2.5)), np.asarray(ok)


def test_route_field_is_the_distance_to_the_route_cut_at_its_length() -> None:
    # a route that turns left 1.5 m ahead and again further on, drawn 3 m: the part past the cut is not drawn
    start = np.array([0.9, 0.0])
    pts = np.array([[2.4, 0.0], [2.4, 1.5], [0.0, 1.5], [0.0, 0.0]])
    for n in (25, 50):
        got, ok = _jax_field(start, True, pts, np.ones(4, bool), 3.0, n)
        np.testing.assert_allclose(got, _brute_field(np.vstack([start, pts]), 3.0, n), atol=2e-4)
        assert ok.tolist() == [True, True, False, False]  # 1.5 m + 1.5 m: the third segment starts at 3 m
    # the turn ahead, outside the 2.5 m window, shows inside it: the left half is nearer the route than the right
    got, _ = _jax_field(start, True, pts, np.ones(4, bool), 3.0, 50)
    straight, _ = _jax_field(start, True, np.array([[4.0, 0.0]]), np.ones(1, bool), 3.0, 50)
    assert got[0, 0] < got[0, -1] and np.isclose(straight[0, 0], straight[0, -1], atol=1e-6)
    assert not np.allclose(got, straight)


def test_route_field_without_a_start_or_a_route() -> None:
    pts = np.array([[1.0, 0.5], [1.0, -0.5], [9.0, 9.0]])
    valid = np.array([True, True, False])  # a padded plan: the last slot is not part of the route
    got, ok = _jax_field(np.zeros(2), False, pts, valid, 5.0, 50)  # the user not detected: from the waypoint
    assert ok.tolist() == [True, True, False]
    np.testing.assert_allclose(got, _brute_field(pts[:2], 5.0, 50), atol=2e-4)
    empty, ok = _jax_field(np.array([0.5, 0.0]), True, pts, np.zeros(3, bool), 5.0, 50)  # past the last waypoint
    assert not ok.any() and np.all(empty == np.float32(SQRT2))


@pytest.mark.parametrize("resolution", [25, 50, 100])
def test_route_channel_numpy_equals_jax(resolution: int) -> None:
    rng = np.random.default_rng(resolution)
    for case in range(40):
        m = int(rng.integers(1, 7))
        pts = rng.uniform(-4.0, 4.0, (8, 2)).astype(np.float32)
        valid = np.arange(8) < m
        start = rng.uniform(-1.5, 1.5, 2).astype(np.float32)
        sv = bool(case % 5)
        length = float(rng.uniform(0.5, 6.0))
        want, _ = _jax_field(start, sv, pts, valid, length, resolution)
        a, b, ok = maps_np.route_segments(start, sv, pts, valid, length)
        np.testing.assert_allclose(maps_np.route_field(a, b, ok, resolution, 2.5), want, atol=2e-6)


def test_route_observation_numpy_equals_jax() -> None:
    rng = np.random.default_rng(3)
    tgt = rng.uniform(-1.0, 1.0, 2).astype(np.float32)
    route = rng.uniform(-3.0, 3.0, (5, 2)).astype(np.float32)
    base = dict(ranges=np.full(720, 20.0, np.float32), hit_kind=np.zeros(720, np.int32),
                hit_height=np.zeros(720, np.float32), hit_xy=np.zeros((720, 2), np.float32),
                hit_valid=np.zeros(720, bool), target_pos=tgt, target_vel=np.array([0.5, 0.1], np.float32),
                others_pos=np.zeros((2, 2), np.float32), others_vel=np.zeros((2, 2), np.float32),
                others_valid=np.zeros(2, bool))
    for ego in (None, (0.3, 0.1, 5)):
        cmd = np.array([0.6, 0.4], np.float32)
        inp = obs_jax.ObsInputs(**{k: jnp.asarray(v) for k, v in base.items()}, target_valid=jnp.asarray(True),
                                robot_cmd=jnp.asarray(cmd), route_xy=jnp.asarray(route),
                                route_valid=jnp.ones(5, bool))
        want = np.asarray(obs_jax.build_observation("ldm", inp, resolution=50, ego=ego, route_m=3.0))
        c = 4 + int(ego is not None)
        assert want.shape == (c, 50, 50) == obs_jax.observation_shape("ldm", 50, 720, 5, 32, 360, ego is not None, True)
        p = obs_np.ObsParams(route_hint_m=3.0)
        got = obs_np.build_observation("ldm", obs_np.ObsInputsNp(**base, target_valid=True, robot_cmd=cmd,
                                                                 route_xy=route), (c, 50, 50), p)
        np.testing.assert_allclose(got, want, atol=2e-6)
        with pytest.raises(ValueError, match="route_xy"):
            obs_np.build_observation("ldm", obs_np.ObsInputsNp(**base, target_valid=True, robot_cmd=cmd),
                                     (c, 50, 50), p)


def test_env_route_channel_is_drawn_from_the_users_plan() -> None:
    # oracle: the plan's remaining waypoints moved into the robot frame by hand (numpy), the detected user
    # as the start, the brute-force field; the other channels are those of the same env without the hint
    # (the same reset: the hint does not change the episode)
    sets = ["perception.enabled=false", "env.crowd_min=2", "env.crowd_max=2", "lidar.noise=false"]
    env, params = make_env(load_config("configs/walk.yaml", [*sets, "obs.route_hint=true", "obs.route_hint_m=2.5"]))
    plain, plain_params = make_env(load_config("configs/walk.yaml", sets))
    assert env.observation_shape == (4, 50, 50) and plain.observation_shape == (3, 50, 50)
    obs, st = jax.jit(env.reset)(jax.random.key(5), params)
    obs_p, _ = jax.jit(plain.reset)(jax.random.key(5), plain_params)
    np.testing.assert_array_equal(np.asarray(obs)[:3], np.asarray(obs_p))
    assert int(st.target.idx) >= 1  # the plan's first point is the start: the route is read from idx on
    tg, (x, y, th) = st.target, np.asarray(st.robot.pose, np.float64)
    plan = np.asarray(tg.plan)[int(tg.idx):int(tg.plan_len)]
    assert plan.shape[0] >= 1
    rot = np.array([[np.cos(th), np.sin(th)], [-np.sin(th), np.cos(th)]])
    local = (plan - [x, y]) @ rot.T
    user = (np.asarray(st.people.pos[0]) - [x, y]) @ rot.T  # no detector noise: the detected user
    np.testing.assert_allclose(np.asarray(obs[3]), _brute_field(np.vstack([user, local]), 2.5, 50), atol=1e-3)


@pytest.mark.parametrize(("sets", "key"), [(["obs.route_hint=true", "obs.kind=lm"], "obs.route_hint"),
                                           (["obs.route_hint=true", "obs.route_hint_m=0.0"], "obs.route_hint_m")])
def test_route_hint_bad_values_name_the_key(sets: list[str], key: str) -> None:
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        make_env(load_config("configs/walk.yaml", sets))
