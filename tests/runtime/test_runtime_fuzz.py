"""Issue 23's fuzz of the runtime as a property: sequences mixing valid steps with eleven kinds of bad input
(NaN, +inf, -inf and negative beams, wrong lengths, missing and malformed tracks, a missing or non-finite
target, time going back, positions of 1e30 m) never raise, always give a finite command inside the velocity
and acceleration limits, and each kind gets its own reason code (or, for beams the scan adapter tolerates,
a valid step with the beams counted).  150 sequences of 16 to 30 steps (about 3,500 steps)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from attend_jax.runtime import AttendantRuntime, RuntimeConfig

ROOT = Path(__file__).resolve().parents[2]
N = 720
LIMIT = int(RuntimeConfig().max_invalid_share * N)  # 72 invalid beams of 720 are still a valid scan

#: kind -> the reason it must give (None: a valid step); "nan_few" etc. also check the counts
KINDS: dict[str, str | None] = {
    "ok": None,
    "nan_few": None,  # at most max_invalid_share NaN beams: no return, counted
    "nan_many": "scan_invalid_share",
    "pinf": None,  # +inf = no return, any number of them
    "ninf": None,  # -inf = a hit at min_range
    "negative": None,  # invalid, few
    "length": "scan_length",
    "tracks_missing": "tracks_malformed",
    "tracks_malformed": "tracks_malformed",
    "target_missing": "target_missing",
    "target_nonfinite": "target_nonfinite",
    "time_back": "time_not_increasing",
    "target_far": "target_out_of_range",  # 1e30 m
    "other_far": None,  # another person at 1e30 m: dropped, counted
}

_RT: list[AttendantRuntime] = []


def runtime() -> AttendantRuntime:
    if not _RT:
        _RT.append(AttendantRuntime.load(ROOT / "policies"))
    rt = _RT[0]
    rt.reset()
    return rt


steps = st.lists(
    st.tuples(st.sampled_from(sorted(KINDS)), st.integers(0, 2**31 - 1)), min_size=15, max_size=29)


@settings(max_examples=150, deadline=None)
@given(steps)
def test_fuzzed_inputs_get_their_reasons_and_safe_commands(seq):
    rt = runtime()
    p = rt.safety.params
    prev = np.zeros(2)
    t = 0.0
    for i, (kind, seed) in enumerate([("ok", 0), *seq]):
        rng = np.random.default_rng(seed)
        # a scene: a wall-like scan and the target (id 7) with two other persons
        scan = np.clip(2.0 + 1.5 * np.sin(np.linspace(0, 2 * np.pi, N) * rng.integers(1, 5) + rng.uniform(0, 6)),
                       0.3, 20.0)
        ids = np.array([7, 8, 9])
        pos = rng.uniform(-3, 3, (3, 2))
        pos[0] = rng.uniform([0.5, -1.0], [2.0, 1.0])
        tracks = {"ids": ids, "pos": pos, "vel": rng.uniform(-1.2, 1.2, (3, 2)), "height": rng.uniform(0.7, 1.9, 3),
                  "yaw": rng.uniform(-np.pi, np.pi, 3)}
        target = 7
        t_step = t + 0.1
        k = int(rng.integers(1, LIMIT + 1))
        beams = rng.choice(N, k, replace=False)
        if kind == "nan_few":
            scan[beams] = np.nan
        elif kind == "nan_many":
            scan[rng.choice(N, int(rng.integers(LIMIT + 1, N + 1)), replace=False)] = np.nan
        elif kind == "pinf":
            scan[rng.choice(N, int(rng.integers(1, N + 1)), replace=False)] = np.inf
        elif kind == "ninf":
            scan[beams] = -np.inf
        elif kind == "negative":
            scan[beams] = -rng.uniform(0.01, 5.0, k)
        elif kind == "length":
            scan = scan[: N - int(rng.integers(1, N))] if rng.random() < 0.5 else np.r_[scan, scan[: rng.integers(1, 9)]]
        elif kind == "tracks_missing":
            tracks = None
        elif kind == "tracks_malformed":
            tracks = {**tracks, "pos": np.ones((3, 3))} if rng.random() < 0.5 else {"ids": ids}
        elif kind == "target_missing":
            target = int(rng.choice([3, 99, -1]))
        elif kind == "target_nonfinite":
            tracks["pos"][0, int(rng.integers(2))] = rng.choice([np.nan, np.inf, -np.inf])
        elif kind == "time_back":
            t_step = t - float(rng.uniform(0.0, 1.0))
        elif kind == "target_far":
            tracks["pos"][0] = [1e30, 0.0]
        elif kind == "other_far":
            tracks["pos"][1] = [0.0, -1e30]
        cmd, _, info = rt.step(scan, tracks, target, t_step)
        assert info["reason"] == KINDS[kind], (i, kind, info["reason"])
        assert cmd.shape == (2,) and np.all(np.isfinite(cmd))
        assert abs(cmd[0]) <= p.v_max + 1e-12 and abs(cmd[1]) <= p.w_max + 1e-12
        assert abs(cmd[0] - prev[0]) <= p.acc_v_max * p.dt + 1e-12
        assert abs(cmd[1] - prev[1]) <= p.acc_w_max * p.dt + 1e-12
        if KINDS[kind] is not None:
            assert info["stop"]
        else:
            t = t_step
        if kind in ("nan_few", "negative"):
            assert info["scan_invalid"] == k
        if kind == "ninf":
            assert info["scan_too_close"] == k
        if kind == "pinf":
            assert info["scan_no_return"] == int(np.isinf(scan).sum())
        if kind == "other_far":
            assert info["dropped_out_of_range"] == 1 and info["dropped_tracks"] == 1
        prev = cmd
