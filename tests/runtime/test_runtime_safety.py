"""Safety layer (issue 7, item 3): limits hold for any input sequence; footprint stop; brute-force oracles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from attend_jax.runtime.safety import SafetyLayer, SafetyParams, braking_speed, free_distances

P = SafetyParams()
EPS = 1e-12

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
points = st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=0, max_size=12)


def _pts(pts):
    xy = np.array(pts, np.float64).reshape(-1, 2)
    return xy, np.ones(xy.shape[0], bool)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(floats, floats, points, st.booleans()), min_size=1, max_size=25),
       st.booleans())
def test_limits_hold_for_any_sequence(seq, hard_stop):
    layer = SafetyLayer(SafetyParams(hard_stop_on_invalid=hard_stop))
    prev = (0.0, 0.0)
    for v_req, w_req, pts, invalid in seq:
        if invalid:
            v, w = layer.stop()
        else:
            v, w, _ = layer.filter(v_req, w_req, *_pts(pts))
        assert math.isfinite(v) and math.isfinite(w)
        assert abs(v) <= P.v_max + EPS and abs(w) <= P.w_max + EPS
        # a non-finite requested command is invalid input too: filter() stops as stop() does
        invalid = invalid or not (math.isfinite(v_req) and math.isfinite(w_req))
        if not (invalid and hard_stop):
            assert abs(v - prev[0]) <= P.acc_v_max * P.dt + EPS
            assert abs(w - prev[1]) <= P.acc_w_max * P.dt + EPS
        else:
            assert (v, w) == (0.0, 0.0)
        prev = (v, w)


def _free_brute(xy: np.ndarray, r: float, sign: float) -> float:
    """Oracle: slide the disc along sign * x on a 1 mm grid; the free travel is the last position before the
    disc first gets closer to some point that is inside it (or is entered)."""
    if xy.shape[0] == 0:
        return math.inf
    x, y = sign * xy[:, 0], xy[:, 1]
    s = np.arange(0, 6001)[:, None] * 1e-3  # (S, 1) m travelled
    d = np.hypot(x[None] - s, y[None])  # (S, n) centre-to-point distance
    approaching = x[None] > s  # the point lies in the moving half: travelling on brings it closer
    blocked = np.any((d < r) & approaching, axis=1)
    if not blocked.any():
        return math.inf
    return max(float(s[np.argmax(blocked), 0]) - 1e-3, 0.0)


@settings(max_examples=60, deadline=None)
@given(points)
def test_free_distance_matches_sliding_oracle(pts):
    xy, valid = _pts(pts)
    d_fwd, d_back = free_distances(xy, valid, P.footprint_m)
    for d, sign in ((d_fwd, 1.0), (d_back, -1.0)):
        want = _free_brute(xy, P.footprint_m, sign)
        if math.isinf(want):
            assert math.isinf(d) or d > 5.9
        else:
            assert abs(d - want) <= 1.5e-3


def test_free_distance_hand_cases():
    r = P.footprint_m  # 0.40 m
    assert free_distances(np.array([[1.0, 0.0]]), np.ones(1, bool), r) == pytest.approx((0.6, math.inf))
    # a point at lateral offset 0.24 m: half chord sqrt(0.16 - 0.0576) = 0.32 m
    assert free_distances(np.array([[1.0, 0.24]]), np.ones(1, bool), r)[0] == pytest.approx(0.68)
    assert free_distances(np.array([[1.0, 0.41]]), np.ones(1, bool), r) == (math.inf, math.inf)  # beside
    assert free_distances(np.array([[0.2, 0.1]]), np.ones(1, bool), r)[0] == 0.0  # inside, ahead
    assert free_distances(np.array([[-0.2, 0.1]]), np.ones(1, bool), r) == (math.inf, 0.0)  # inside, behind
    assert free_distances(np.array([[0.2, 0.1]]), np.zeros(1, bool), r) == (math.inf, math.inf)  # no return


@pytest.mark.parametrize("d", [0.0, 0.05, 0.3, 1.0, 5.0])
def test_braking_speed_stops_within_distance(d):
    v = braking_speed(d, 1.0, 0.1)
    assert v * 0.1 + v * v / 2.0 == pytest.approx(d, abs=1e-12)


def test_stop_when_obstacle_inside_footprint_ahead():
    layer = SafetyLayer()
    layer.prev = (1.2, 0.5)  # moving at full speed
    xy, valid = np.array([[0.35, 0.05]]), np.ones(1, bool)  # 0.35 m ahead: inside 0.40 m
    vs = []
    for _ in range(20):
        v, w, flags = layer.filter(1.2, 0.5, xy, valid)
        assert flags["stop"] and flags["d_fwd"] == 0.0
        vs.append(v)
    assert all(b <= a for a, b in zip(vs, vs[1:], strict=False))  # monotone ramp down at the limit
    assert vs[0] == pytest.approx(1.1) and vs[-1] == 0.0 and w == pytest.approx(0.5)  # turning is allowed
    v, _, _ = layer.filter(-0.5, 0.0, xy, valid)
    assert v == pytest.approx(-0.1)  # backing away is allowed (nothing behind)


def test_braking_cap_stops_before_a_static_wall():
    """Drive at a wall 3 m ahead asking for full speed: the robot stops before the 0.40 m footprint reaches it."""
    layer = SafetyLayer()
    x, v = 3.0, 0.0
    for _ in range(100):
        v, _, flags = layer.filter(1.2, 0.0, np.array([[x, 0.0]]), np.ones(1, bool))
        x -= v * P.dt  # the wall point in the robot frame after moving
        assert x >= P.footprint_m - 1e-9
    assert v == 0.0 and x < P.footprint_m + 0.05
    assert flags["speed_capped"]
