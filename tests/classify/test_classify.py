"""Cascade: jax == numpy == a hand-written float64 rule oracle; edge cases; jax-free import."""

from __future__ import annotations

import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from attend_jax.classify import cascade as classify
from attend_jax.classify import cascade_np as classify_np
from attend_jax.classify import hmm as temporal
from attend_jax.classify import hmm_np as temporal_np
from attend_jax.user_state import UserState

W, S, SIT, T = (int(UserState.WALKING), int(UserState.STANDING), int(UserState.SITTING), int(UserState.TALKING))
jclassify = jax.jit(classify.classify)


def oracle(pos, vel, height, yaw, opos, oyaw, ovalid) -> int:
    """The paper's rules, brute force in float64 with an explicit 2x2 solve (independent of the code)."""
    if math.hypot(*vel) > 0.1:
        return W
    if height < 0.55 * 1.71:
        return SIT
    for q, yo, ok in zip(opos, oyaw, ovalid, strict=True):
        if not ok or math.dist(pos, q) > 2.0:
            continue
        a = np.array([[math.cos(yaw), -math.cos(yo)], [math.sin(yaw), -math.sin(yo)]])
        st_ = np.linalg.solve(a, np.subtract(q, pos))  # p + s u = q + t w
        if st_[0] >= 0 and st_[1] >= 0:
            return T
    return S


def both(*args) -> tuple[int, int]:
    j = int(jclassify(*(jnp.asarray(a) for a in args)))
    n = int(classify_np.classify(*args))
    return j, n


EDGE = [
    # (pos, vel, height, yaw, others_pos, others_yaw, others_valid, expected, why)
    ((0, 0), (0.1, 0.0), 1.7, 0.0, np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool), S, "speed exactly 0.1 is not > 0.1"),
    ((0, 0), (0.0, -0.1), 1.7, 0.0, np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool), S, "speed exactly 0.1, y axis"),
    ((0, 0), (0.0, 0.1001), 0.5, 0.0, np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool), W, "walking before sitting"),
    ((0, 0), (0.06, 0.08), 1.7, 0.0, np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool), S, "speed 0.1 from (0.06, 0.08)"),
    ((0, 0), (0, 0), 0.5, 0.0, [[1.0, 0.0]], [math.pi], [True], SIT, "sitting before talking"),
    ((0, 0), (0, 0), 1.7, 0.0, np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool), S, "no others"),
    ((0, 0), (0, 0), 1.7, 0.0, [[1.0, 0.0]], [math.pi], [False], S, "only an invalid other"),
    ((0, 0), (0, 0), 1.7, 0.0, [[1.0, 0.0]], [math.pi], [True], T, "parallel, collinear, facing each other"),
    ((0, 0), (0, 0), 1.7, 0.0, [[1.0, 0.0]], [0.0], [True], T, "parallel collinear queue (rays overlap)"),
    ((0, 0), (0, 0), 1.7, math.pi, [[1.0, 0.0]], [0.0], [True], S, "parallel, collinear, back to back"),
    ((0, 0), (0, 0), 1.7, 0.0, [[1.0, 0.5]], [math.pi], [True], S, "parallel, offset 0.5 m: no intersection"),
    ((0, 0), (0, 0), 1.7, 0.0, [[1.0, 0.5]], [0.0], [True], S, "parallel same direction, offset"),
    ((0, 0), (0, 0), 1.7, 0.0, [[1.0, 0.0]], [math.pi / 2], [True], T, "other's origin on the user's ray (t = 0)"),
    # other's float32 direction at yaw pi/2 is (-4.4e-8, 1): place it exactly 1 m behind the user along it
    ((0, 0), (0, 0), 1.7, 1.0, [[-np.cos(np.float32(np.pi / 2)), -1.0]], [np.float32(np.pi / 2)], [True], T,
     "user's origin on the other's ray (s = 0)"),
    ((0, 0), (0, 0), 1.7, 0.0, [[0.0, 0.0]], [1.0], [True], T, "same position: s = t = 0"),
    ((0, 0), (0, 0), 1.7, math.pi / 2, [[1.0, -1.0]], [math.pi], [True], S, "other's ray passes behind the user"),
    ((0, 0), (0, 0), 1.7, math.pi / 4, [[1.0, 0.0]], [3 * math.pi / 4], [True], T, "V shape, rays meet at (0.5, 0.5)"),
    ((0, 0), (0, 0), 1.7, -math.pi / 4, [[1.0, 0.0]], [3 * math.pi / 4], [True], S, "rays cross behind the other"),
    ((0, 0), (0, 0), 1.7, 0.0, [[2.0, 0.0]], [math.pi], [True], T, "distance exactly 2.0 m counts"),
    ((0, 0), (0, 0), 1.7, 0.0, [[2.01, 0.0]], [math.pi], [True], S, "beyond 2.0 m"),
    ((0, 0), (0, 0), 1.7, 0.0, [[5.0, 0.0], [1.0, 0.0]], [math.pi, math.pi], [True, True], T, "second other talks"),
]


@pytest.mark.parametrize("case", EDGE, ids=[c[-1] for c in EDGE])
def test_edge_cases(case):
    *args, expected, _ = case
    args = [np.asarray(a, np.float32) if i < 6 else np.asarray(a, bool) for i, a in enumerate(args)]
    j, n = both(*args)
    assert j == n == expected


def test_height_threshold_exact():
    thr = np.float32(0.55) * np.float32(1.71)
    z = np.zeros((0, 2), np.float32), np.zeros(0, np.float32), np.zeros(0, bool)
    assert both(np.zeros(2), np.zeros(2), thr, 0.0, *z) == (S, S)  # not < threshold
    below = np.nextafter(thr, np.float32(0))
    assert both(np.zeros(2), np.zeros(2), below, 0.0, *z) == (SIT, SIT)


# no subnormals: XLA on CPU flushes them to zero and numpy does not, so a ray-intersection sign can differ at
# 1e-42 m (hypothesis found pos = (0, -5.9e-42)); a tracker never reports such coordinates
coord = st.floats(-3.0, 3.0, allow_nan=False, width=32, allow_subnormal=False)
angle = st.floats(-3.0, 3.0, allow_nan=False, width=32, allow_subnormal=False)  # rad, within [-pi, pi)
small_v = st.floats(-0.25, 0.25, allow_nan=False, width=32, allow_subnormal=False)  # m/s, straddles 0.1


@settings(max_examples=300, deadline=None)
@given(
    pos=st.tuples(coord, coord), vel=st.tuples(small_v, small_v), height=st.floats(0.5, 2.0, width=32),
    yaw=angle, others=st.lists(st.tuples(coord, coord, angle, st.booleans()), min_size=0, max_size=4),
)
def test_jax_numpy_agree_hypothesis(pos, vel, height, yaw, others):
    k = len(others)
    opos = np.array([[o[0], o[1]] for o in others], np.float32).reshape(k, 2)
    oyaw = np.array([o[2] for o in others], np.float32)
    oval = np.array([o[3] for o in others], bool)
    j, n = both(np.array(pos, np.float32), np.array(vel, np.float32), np.float32(height), np.float32(yaw), opos, oyaw, oval)
    assert j == n


def test_random_set_against_oracle():
    """50k random users, K = 4 others: jax (vmapped) == numpy (batched) == float64 oracle off the boundaries."""
    rng = np.random.default_rng(0)
    n, k = 50_000, 4
    pos = rng.uniform(-2, 2, (n, 2)).astype(np.float32)
    vel = rng.uniform(-0.15, 0.15, (n, 2)).astype(np.float32)
    height = rng.uniform(0.7, 1.9, n).astype(np.float32)
    yaw = rng.uniform(-np.pi, np.pi, n).astype(np.float32)
    opos = (pos[:, None] + rng.uniform(-2.5, 2.5, (n, k, 2))).astype(np.float32)
    oyaw = rng.uniform(-np.pi, np.pi, (n, k)).astype(np.float32)
    oval = rng.random((n, k)) < 0.8
    j = np.asarray(jax.jit(jax.vmap(classify.classify))(pos, vel, height, yaw, opos, oyaw, oval))
    nn = classify_np.classify(pos, vel, height, yaw, opos, oyaw, oval)
    assert np.array_equal(j, nn)
    assert set(np.unique(nn)) == {W, S, SIT, T}
    idx = rng.choice(n, 3000, replace=False)
    o = np.array([oracle(pos[i].astype(float), vel[i].astype(float), float(height[i]), float(yaw[i]),
                         opos[i].astype(float), oyaw[i].astype(float), oval[i]) for i in idx])
    # float32 vs float64 may differ only within float rounding of a threshold; require near-total agreement
    assert np.mean(o == nn[idx]) > 0.999


def test_no_jax_in_numpy_runtime():
    code = ("import sys, attend_jax.classify.cascade_np, attend_jax.classify.hmm_np, attend_jax.data.ethucy; "
            "assert 'jax' not in sys.modules, [m for m in sys.modules if m.startswith('jax')]")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_hmm_jax_matches_numpy():
    rng = np.random.default_rng(1)
    ev = rng.random((200, 3)) < np.array([0.3, 0.1, 0.5])
    tab = temporal_np.HmmTables()
    n = temporal_np.filter_sequence(ev, tab)
    j = np.asarray(jax.jit(temporal.filter_sequence)(jnp.asarray(ev), temporal.HmmParams.from_tables(tab)))
    assert np.array_equal(n, j)


def test_hmm_suppresses_single_frame_blips():
    """A talker whose talk bit drops for one frame stays TALKING; one moving frame in standing stays STANDING."""
    ev = np.zeros((60, 3), bool)
    ev[:30, 2] = True
    ev[12, 2] = False  # one missed intersection while talking
    ev[45, 0] = True  # one noisy speed frame while standing
    out = temporal_np.filter_sequence(ev)
    casc = classify_np.state_from_evidence(ev)
    assert casc[12] == S and casc[45] == W
    assert out[12] == T and out[45] == S
    assert np.all(out[5:30] == T) and np.all(out[35:] == S)


def test_transition_rescaling():
    a1 = np.exp(temporal_np.transition_log(0.05, 0.1))
    a4 = np.exp(temporal_np.transition_log(0.05, 0.4))
    np.testing.assert_allclose(a1.sum(1), 1.0)
    np.testing.assert_allclose(a4[0, 0], np.linalg.matrix_power(np.array([[0.95, 0.05], [0.05, 0.95]]), 1)[0, 0] ** 4,
                               rtol=1e-12)
