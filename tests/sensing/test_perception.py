"""Perception model: noise statistics, velocity smoothing against a hand-run recursion, reset, ground truth."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from attend_jax.config import PerceptionConfig
from attend_jax.sensing.perception import PerceptionParams, detect, init_tracks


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


def _kalman_oracle(z: np.ndarray, vis: np.ndarray, dt: float, r: float, qa: float, v0: float) -> np.ndarray:
    """Velocities of a textbook constant-velocity Kalman filter (matrix form, float64) for one person, axes
    independent: x = (p, v), F = [[1, dt], [0, 1]], Q = qa^2 G G^T with G = (dt^2/2, dt), H = (1, 0), R = r^2;
    a (re)appearing track starts at (z, 0) with covariance diag(r^2, v0^2) and reports 0."""
    f = np.array([[1.0, dt], [0.0, 1.0]])
    g = np.array([[dt * dt / 2.0], [dt]])
    q = qa * qa * (g @ g.T)
    h = np.array([[1.0, 0.0]])
    out = np.zeros_like(z)
    x = c = None
    for t in range(z.shape[0]):
        if not vis[t]:
            x = None
            continue
        if x is None:
            x = np.stack([z[t], np.zeros(2)])  # (2 state, 2 axes)
            c = np.diag([r * r, v0 * v0])
        else:
            x, c = f @ x, f @ c @ f.T + q
            k = c @ h.T / (h @ c @ h.T + r * r)  # (2, 1)
            x = x + k @ (z[t][None, :] - h @ x)
            c = (np.eye(2) - k @ h) @ c
        out[t] = x[1]
    return out


def test_kalman_velocity_equals_a_textbook_filter():
    """tracker = kalman: the reported velocity is the matrix-form filter's run on the reported positions,
    through a visibility gap (the track restarts at velocity 0); positions stay the raw measurements."""
    t = 60
    tt = np.arange(t) * 0.1
    true = np.stack([1.1 * tt, 0.3 * np.sin(tt)], -1)[:, None, :].astype(np.float32)
    vis = np.ones((t, 1), bool)
    vis[25:29] = False
    params = PerceptionParams(kalman=True, accel_std=0.8, init_vel_std=1.2)
    dets = _run(params, jnp.asarray(true), jnp.asarray(vis), seed=5)
    z = np.asarray(dets.pos, np.float64)[:, 0]
    want = _kalman_oracle(z, vis[:, 0], 0.1, 0.05, 0.8, 1.2)
    got = np.asarray(dets.vel)[:, 0]
    np.testing.assert_allclose(got[vis[:, 0]], want[vis[:, 0]], atol=2e-4)
    assert np.all(got[[0, 29]] == 0.0) and np.all(got[~vis[:, 0]] == 0.0)
    err = z[vis[:, 0]] - true[vis[:, 0], 0]
    assert 0.035 < err.std() < 0.065  # raw measurements, not the filtered positions


def test_kalman_velocity_is_much_less_noisy_than_the_ema():
    # 50 walkers at a constant 1.0 m/s: after the start-up the filter's velocity error is well under half the
    # EMA's (SPEC defaults: pos_std 0.05 m, vel_alpha 0.5, dt 0.1 s)
    t, n = 300, 50
    tt = jnp.arange(t, dtype=jnp.float32)[:, None] * 0.1
    pos = jnp.stack([tt * jnp.ones((1, n)), jnp.zeros((t, n))], -1)
    vis = jnp.ones((t, n), bool)
    rmse = {}
    for name, prm in (("ema", PerceptionParams()), ("kalman", PerceptionParams(kalman=True))):
        v = np.asarray(_run(prm, pos, vis, seed=2).vel)[50:]
        rmse[name] = float(np.sqrt(((v - np.array([1.0, 0.0])) ** 2).mean()))
    assert rmse["kalman"] < 0.5 * rmse["ema"], rmse


def test_tracker_config_and_case_list():
    from attend_jax.config import load_config
    from attend_jax.eval.cases import case_list_version

    assert PerceptionParams.from_config(PerceptionConfig(tracker="kalman")).kalman
    assert not PerceptionParams.from_config(PerceptionConfig()).kalman
    route = "env.designated_route=true"  # as the protocol runs
    base = case_list_version(load_config("configs/walk.yaml", [route]), "configs/worlds/env2.yaml", 500)
    assert base.startswith("cases-v3-walk-n500-")
    assert case_list_version(load_config("configs/walk.yaml", [route, "perception.tracker=kalman"]),
                             "configs/worlds/env2.yaml", 500) != base
