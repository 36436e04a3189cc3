"""experiments/collision.py on hand-made trajectories, and its script's bad input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _walk(case: int, end: str, headings_deg: list[float], speeds: list[float], hit: str | None = "target") -> dict:
    """A hand-made replay: the target walks one 0.1 s step per entry at the given heading and speed, the robot
    0.4 m behind it; a collision was with ``hit``."""
    dt = 0.1
    pos = [np.zeros(2)]
    for h, v in zip(headings_deg, speeds, strict=True):
        a = np.radians(h)
        pos.append(pos[-1] + v * dt * np.array([np.cos(a), np.sin(a)]))
    tgt = np.array(pos)
    robot = np.zeros((len(tgt), 3))
    robot[:, :2] = tgt - np.array([0.4, 0.0])
    return {"case": case, "end": end, "collision_with": hit if end == "collision" else None, "dt": dt,
            "target": tgt, "robot": robot, "steps": len(tgt) - 1}


def test_collision_context_hand_made_cases():
    from experiments.collision import collision_context, target_motion_before_end

    straight = _walk(0, "collision", [0.0] * 30, [1.0] * 30)
    turned = _walk(1, "collision", [0.0] * 25 + [90.0] * 5, [1.0] * 30)  # a 90 deg turn in the last 0.5 s
    slowed = _walk(2, "collision", [0.0] * 30, [1.0] * 25 + [0.2] * 5)
    other = _walk(3, "collision", [0.0] * 30, [1.0] * 30, hit="other")  # hit another person
    short = _walk(4, "collision", [0.0] * 10, [1.0] * 10)
    goal = _walk(5, "goal", [0.0] * 30, [1.0] * 30)
    m = target_motion_before_end(turned)
    assert m["swing_deg"] == pytest.approx(90.0, abs=1e-3) and m["speed_ratio"] == pytest.approx(1.0, rel=1e-4)
    assert target_motion_before_end(slowed)["speed_ratio"] == pytest.approx(0.2, rel=1e-4)
    assert target_motion_before_end(short) is None
    ctx = collision_context([straight, turned, slowed, other, short, goal])
    assert (ctx["collisions"], ctx["with_target"], ctx["with_others"]) == (5, 4, 1)
    assert {k: [r["case"] for r in v] for k, v in ctx["target"].items()} == {
        "turned": [1], "slowed": [2], "straight": [0], "short": [4]}


def test_backward_walking_hand_made_cases():
    # the target heads for a waypoint far along +x; oracle: the run lengths and speeds put in by hand
    from experiments.collision import backward_summary, target_backward

    def case(i, end, speeds):
        x = np.concatenate([[0.0], np.cumsum(np.asarray(speeds) * 0.1)])
        tgt = np.stack([x, np.zeros_like(x)], -1)
        return {"case": i, "end": end, "dt": 0.1, "target": tgt, "plan": np.array([[100.0, 0.0]]),
                "waypoint_idx": np.zeros(len(tgt), int)}

    pushed = case(0, "collision", [1.0] * 20 + [-0.5] * 10 + [1.0] * 5)  # 1 s backwards at 0.5 m/s
    brief = case(1, "goal", [1.0] * 20 + [-0.5] * 3 + [1.0] * 5)  # 0.3 s only
    slow = case(2, "goal", [1.0] * 20 + [-0.1] * 10)  # backwards, but slower than 0.2 m/s
    b = target_backward(pushed)
    assert b["longest_s"] == pytest.approx(1.0) and b["peak_mps"] == pytest.approx(0.5, rel=1e-5)
    assert target_backward(brief) is None and target_backward(slow) is None
    assert target_backward(brief, min_s=0.3)["longest_s"] == pytest.approx(0.3)
    s = backward_summary([pushed, brief, slow])
    assert s["cases"] == 1 and s["ends_with"]["collision"] == 1 and s["ends_without"]["goal"] == 2


def test_collision_context_script_bad_trials_is_one_line():
    r = subprocess.run([sys.executable, str(ROOT / "experiments/collision_context.py"), "--policy", "dwa", "--trials", "0"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "--trials" in r.stderr and len(r.stderr.strip().splitlines()) == 1
