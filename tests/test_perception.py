"""Perception model: noise statistics, velocity smoothing against a hand-run recursion, reset, ground truth."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from attend_jax.config import PerceptionConfig
from attend_jax.perception import PerceptionParams, detect, init_tracks


def _run(params, pos_seq, vis_seq, dt=0.1, seed=0, true_vel=None):
    def step(tr, xs):
        k, p, v = xs
        det, tr = detect(k, p, jnp.zeros(p.shape[0]), jnp.full(p.shape[0], 1.7), v, tr, params, dt,
                         None if true_vel is None else true_vel)
        return tr, det

    keys = jax.random.split(jax.random.PRNGKey(seed), pos_seq.shape[0])
    _, dets = jax.jit(lambda *a: jax.lax.scan(step, init_tracks(pos_seq.shape[1]), a))(keys, pos_seq, vis_seq)
    return dets


def test_from_config():
    p = PerceptionParams.from_config(PerceptionConfig(enabled=False, yaw_std_deg=10.0))
    assert p.enabled == 0.0 and math.isclose(p.yaw_std, math.radians(10.0))


def test_noise_levels():
    t, n = 400, 50
    pos = jnp.zeros((t, n, 2))
    dets = _run(PerceptionParams(), pos, jnp.ones((t, n), bool))
    err = np.asarray(dets.pos).reshape(-1)
    assert abs(err.std() - 0.05) < 0.002
    assert abs(np.asarray(dets.height - 1.7).std() - 0.04) < 0.002
    assert abs(np.degrees(np.asarray(dets.yaw)).std() - 15.0) < 0.5
    # stationary person: EMA of noise differences, var = (a/dt)^2 s^2 * 2/(2-a) (derived by hand)
    v = np.asarray(dets.vel)[50:].reshape(-1)
    expect = (0.5 / 0.1) * 0.05 * math.sqrt(2 / 1.5)
    assert abs(v.std() - expect) / expect < 0.05


def test_velocity_recursion_and_reset():
    """Noise-free: v_t = a*(p_t - p_t-1)/dt + (1-a) v_t-1 (hand loop); 0 on (re)appearance."""
    t = 30
    x = np.cumsum(np.linspace(0.0, 0.1, t)) ** 1.5
    pos = jnp.asarray(np.stack([x, 0.5 * x], -1)[:, None, :], jnp.float32)
    vis = np.ones((t, 1), bool)
    vis[10:13] = False
    params = PerceptionParams(enabled=0.0, vel_alpha=0.3)
    dets = _run(params, pos, jnp.asarray(vis))
    ref = np.zeros((t, 2))
    prev, v, init = None, np.zeros(2), False
    for i in range(t):
        if not vis[i, 0]:
            init = False
            continue
        p = np.asarray(pos[i, 0], float)
        v = 0.3 * (p - prev) / 0.1 + 0.7 * v if init else np.zeros(2)
        ref[i] = v
        prev, init = p, True
    out = np.asarray(dets.vel[:, 0])
    np.testing.assert_allclose(out[vis[:, 0]], ref[vis[:, 0]], atol=1e-4)
    assert np.all(out[13] == 0.0) and not bool(dets.valid[11, 0])


def test_disabled_reports_truth_and_true_vel():
    pos = jnp.tile(jnp.array([[[1.0, 2.0]]]), (5, 1, 1))
    tv = jnp.array([[0.3, -0.2]])
    dets = _run(PerceptionParams(enabled=0.0), pos, jnp.ones((5, 1), bool), true_vel=tv)
    np.testing.assert_array_equal(np.asarray(dets.pos), np.asarray(pos))
    np.testing.assert_allclose(np.asarray(dets.vel), np.broadcast_to(np.asarray(tv), (5, 1, 2)))
    np.testing.assert_allclose(np.asarray(dets.height), 1.7)
