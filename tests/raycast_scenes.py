"""Random padded raycast scenes and the check of a scan against the float64 oracle (reference.raycast_np),
shared by the product raycaster's test and the superseded raycasters' test in experiments/."""

from __future__ import annotations

import numpy as np
from reference import raycast_np

N_BEAMS = 720
S_PAD, C_PAD = 24, 16  # every random scene is padded to these, so the jitted scan compiles once
MAX_RANGE, MIN_RANGE = 20.0, 0.05


def scene(rng: np.random.Generator):
    s, c = int(rng.integers(1, S_PAD + 1)), int(rng.integers(1, C_PAD + 1))
    a = rng.uniform(-8, 8, (s, 2))
    ang, length = rng.uniform(0, 2 * np.pi, s), rng.uniform(0.3, 8.0, s)
    walls = np.concatenate([a, a + length[:, None] * np.stack([np.cos(ang), np.sin(ang)], 1)], 1)
    discs = np.concatenate([rng.uniform(-8, 8, (c, 2)), rng.uniform(0.1, 0.6, (c, 1))], 1)
    pose = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)])
    return (pose.astype(np.float32).astype(np.float64), walls.astype(np.float32).astype(np.float64),
            discs.astype(np.float32).astype(np.float64))


def pad(walls, discs, rng):
    """Pad to fixed sizes with junk rows (which must be ignored), real rows at random slots."""
    wp = rng.uniform(-5, 5, (S_PAD, 4))
    dp = np.concatenate([rng.uniform(-5, 5, (C_PAD, 2)), rng.uniform(0.1, 1.0, (C_PAD, 1))], 1)
    ws = np.sort(rng.choice(S_PAD, len(walls), replace=False))
    ds = np.sort(rng.choice(C_PAD, len(discs), replace=False))
    wp[ws], dp[ds] = walls, discs
    wm, dm = np.zeros(S_PAD, bool), np.zeros(C_PAD, bool)
    wm[ws], dm[ds] = True, True
    return wp, wm, dp, dm, ws, ds


def ambiguous(pose, walls, discs, tol=1e-4):
    """Beams within tol rad of a segment endpoint's bearing or a disc tangent: float32 may round either way."""
    ang = pose[2] + 2 * np.pi * np.arange(N_BEAMS) / N_BEAMS
    marks = [np.arctan2(walls[:, 1] - pose[1], walls[:, 0] - pose[0]),
             np.arctan2(walls[:, 3] - pose[1], walls[:, 2] - pose[0])]
    d = np.hypot(discs[:, 0] - pose[0], discs[:, 1] - pose[1])
    bear = np.arctan2(discs[:, 1] - pose[1], discs[:, 0] - pose[0])
    half = np.arcsin(np.clip(discs[:, 2] / np.maximum(d, 1e-9), 0, 1))
    marks += [bear - half, bear + half]
    m = np.concatenate(marks)
    diff = np.abs((ang[:, None] - m[None, :] + np.pi) % (2 * np.pi) - np.pi)
    return (diff < tol).any(1)


def check(r, h, pose, walls, discs, ws, ds):
    r_ref, h_ref = raycast_np(pose, walls, discs, N_BEAMS, MAX_RANGE, MIN_RANGE)
    # map the oracle's compact indices to the padded slots
    slot = np.concatenate([ws, S_PAD + ds])
    h_ref = np.where(h_ref >= 0, slot[np.maximum(h_ref, 0)], -1)
    amb = ambiguous(pose, walls, discs)
    r, h = np.asarray(r), np.asarray(h)
    assert np.all(np.abs(r - r_ref)[~amb] <= 1e-4), np.abs(r - r_ref)[~amb].max()
    # equal indices where unambiguous: not at endpoints and not where two primitives are within 1e-4 m
    assert np.mean(h[~amb] == h_ref[~amb]) > 0.995
    assert r.dtype == np.float32 and h.dtype == np.int32
    assert np.all((r >= MIN_RANGE) & (r <= MAX_RANGE))


