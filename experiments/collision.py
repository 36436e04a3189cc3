"""Collision context of replayed protocol cases (a diagnostic of past experiments, not the product):
what the target did just before the robot ran into it, and the cases in which it walked backwards.
Input: the dicts of :func:`attend_jax.eval.trajectories.protocol_trajectories`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from attend_jax.eval.trajectories import ENDS


def target_motion_before_end(tr: dict[str, Any], recent_s: float = 0.5, earlier_s: tuple[float, float] = (1.5, 2.0)
                             ) -> dict[str, Any] | None:
    """How the target moved just before a case ended: ``swing_deg``, the angle between its displacement over
    the last ``recent_s`` and over the span ``earlier_s`` [s] before the end (0 = straight on, 180 = walking
    back); ``speed_ratio``, its mean speed over the first span over that of the second; ``end_xy`` [m], where
    it stood; ``dist_m``, robot to target at the end.  ``None`` when the episode is shorter than
    ``earlier_s[1]`` or the target hardly moved in the earlier span (its direction is undefined)."""
    dt, tgt = tr["dt"], tr["target"]
    k = len(tgt) - 1
    n_r, n_a, n_b = (round(x / dt) for x in (recent_s, *earlier_s))
    if k < n_b:
        return None
    recent, earlier = tgt[k] - tgt[k - n_r], tgt[k - n_a] - tgt[k - n_b]
    v_recent, v_earlier = np.linalg.norm(recent) / (n_r * dt), np.linalg.norm(earlier) / ((n_b - n_a) * dt)
    if v_earlier < 0.1:  # m/s
        return None
    if v_recent < 1e-6:
        swing = 0.0
    else:
        cross = earlier[0] * recent[1] - earlier[1] * recent[0]
        swing = float(np.degrees(abs(np.arctan2(cross, float(np.dot(earlier, recent))))))
    return {"case": tr["case"], "swing_deg": swing, "speed_ratio": float(v_recent / v_earlier),
            "end_xy": [float(x) for x in tgt[k]], "dist_m": float(np.linalg.norm(tgt[k] - tr["robot"][k, :2]))}


def collision_context(trajs: Sequence[dict[str, Any]], swing_deg: float = 30.0, slow_ratio: float = 0.5
                      ) -> dict[str, Any]:
    """Sort the collisions of replayed cases (:func:`protocol_trajectories`) by what the target did before.

    Which collisions were with the target is each case's ``collision_with`` (the protocol's
    :func:`attend_jax.sim.step.collision_kind`).  Each such case is ``turned`` when the target's
    heading swung by more than ``swing_deg`` over the last 2 s (:func:`target_motion_before_end`: a corner,
    or a walker pushing it aside or back), else ``slowed`` when its speed fell below ``slow_ratio`` of the
    earlier speed, else ``straight``; ``short`` when the episode was too short to tell."""
    out: dict[str, Any] = {"collisions": 0, "with_target": 0, "with_others": 0,
                           "target": {"turned": [], "slowed": [], "straight": [], "short": []}}
    for tr in trajs:
        if tr["end"] != "collision":
            continue
        out["collisions"] += 1
        if tr["collision_with"] != "target":
            out["with_others"] += 1
            continue
        out["with_target"] += 1
        m = target_motion_before_end(tr)
        kind = ("short" if m is None else "turned" if m["swing_deg"] > swing_deg
                else "slowed" if m["speed_ratio"] < slow_ratio else "straight")
        out["target"][kind].append(m if m is not None else {"case": tr["case"]})
    return out


def target_backward(tr: dict[str, Any], speed_mps: float = 0.2, min_s: float = 0.5) -> dict[str, Any] | None:
    """Whether the target walked backwards: its velocity (finite differences of ``target``) along the
    direction to the waypoint it heads for (``plan[waypoint_idx]``) below ``-speed_mps`` for at least
    ``min_s`` in a row.  Returns ``{"case", "longest_s", "total_s", "peak_mps"}`` (peak: the fastest
    backward speed [m/s]) or ``None`` when it never did."""
    tgt, dt = tr["target"], tr["dt"]
    if len(tgt) < 2:
        return None
    v = np.diff(tgt, axis=0) / dt
    g = tr["plan"][tr["waypoint_idx"][:-1]] - tgt[:-1]
    g = g / np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), 1e-6)
    along = np.sum(v * g, axis=-1)
    back = along < -speed_mps
    longest = run = 0
    for b in back:
        run = run + 1 if b else 0
        longest = max(longest, run)
    if longest * dt < min_s - 1e-9:
        return None
    return {"case": tr["case"], "longest_s": float(longest * dt), "total_s": float(back.sum() * dt),
            "peak_mps": float(-along.min())}


def backward_summary(trajs: Sequence[dict[str, Any]], speed_mps: float = 0.2, min_s: float = 0.5
                     ) -> dict[str, Any]:
    """How the cases in which the target walked backwards (:func:`target_backward`) ended, against the rest:
    ``{"cases", "ends_with", "ends_without", "peak_mps_median", "rows"}``."""
    rows, with_, without = [], dict.fromkeys(ENDS + ("unfinished",), 0), dict.fromkeys(ENDS + ("unfinished",), 0)
    for tr in trajs:
        b = target_backward(tr, speed_mps, min_s)
        (with_ if b else without)[tr["end"]] += 1
        if b:
            rows.append(b)
    return {"cases": len(rows), "ends_with": with_, "ends_without": without,
            "peak_mps_median": float(np.median([r["peak_mps"] for r in rows])) if rows else None, "rows": rows}


__all__ = ["backward_summary", "collision_context", "target_backward", "target_motion_before_end"]
