"""Safety layer between the policy and the motors: velocity and acceleration limits, a footprint stop, input checks.

Everything here is plain numpy and never raises on bad data: the runtime turns every problem into a
``reason`` string and a command that ramps to zero.

Command limits (applied in this order, every control period)
----------------------------------------------------------
1. **Footprint stop / braking cap.**  ``R = robot_radius + margin`` (0.30 m + 0.10 m) is the inflated
   footprint.  From the scan's hit points ``(x, y)`` (robot frame) the free travel forward is
   ``d_fwd = min over hits with x > 0 and |y| < R of max(0, x - sqrt(R^2 - y^2))`` (how far the inflated disc
   can move straight ahead before it touches the hit), and ``d_back`` the same mirrored.  A hit INSIDE the
   inflated footprint in the front half gives ``d_fwd = 0``: forward motion stops (``v <= 0``; turning on the
   spot is still allowed, it sweeps no new area for a disc robot).  With ``brake_cap`` the forward speed is
   also capped so that one period at ``v`` plus braking at ``acc_v_max`` stays within ``d_fwd``:
   ``v dt + v^2 / (2 a) <= d``  =>  ``v <= a (sqrt(dt^2 + 2 d / a) - dt)``.  Backward likewise.
2. **Velocity limits** ``|v| <= v_max`` (1.2 m/s), ``|omega| <= w_max`` (pi/2 rad/s).
3. **Acceleration limits** per control period: ``|v - v_prev| <= acc_v_max dt`` (1.0 m/s^2 x 0.1 s) and
   ``|omega - omega_prev| <= acc_w_max dt`` (pi rad/s^2 x 0.1 s).  These are never broken: a stop or an
   invalid input is a request for zero that the output reaches at the acceleration limit (from full speed
   1.2 m/s: 1.2 s and 0.72 m), unless ``hard_stop_on_invalid`` asks for an immediate zero on invalid input
   (then that step alone may exceed the acceleration limit, as the motor driver's own ramp takes over).

Because the output always lies between the previous output and a target inside the velocity limits, both
limits hold for every sequence of inputs (``tests/runtime/test_runtime_safety.py`` checks it with hypothesis).

The hit points come from the runtime: the scan itself in the simulator's convention, or every scanner's own
hits in the robot frame for ``LaserScan`` input (:mod:`.scan`; the input checks and their reason codes are
there and in :mod:`.runtime`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SafetyParams:
    """Limits of the safety layer (plain floats; all configurable)."""

    v_max: float = 1.2  # m/s, |v| limit (SPEC "Robot"; the runtime takes it from policy.json's action_scale)
    w_max: float = math.pi / 2.0  # rad/s, |omega| limit (action_scale[1])
    acc_v_max: float = 1.0  # m/s^2, |dv/dt| limit; generous next to the reward's 0.3 m/s^2 comfort threshold
    acc_w_max: float = math.pi  # rad/s^2, |domega/dt| limit; the reward's threshold is pi/6
    dt: float = 0.1  # s, control period the acceleration limits are applied over (one call = one period)
    robot_radius: float = 0.30  # m, collision disc (SPEC "Robot")
    margin: float = 0.10  # m, added to the radius for the stop zone
    brake_cap: bool = True  # cap |v| so the robot can stop before the inflated footprint reaches a hit
    hard_stop_on_invalid: bool = False  # True: invalid input -> exactly (0, 0) at once (breaks the acc limit)
    min_range: float = 0.05  # m, ranges below this are clipped up to it (SPEC "LIDAR")
    max_range: float = 20.0  # m, a range at or beyond this is "no return" and ignored by the stop zone

    @property
    def footprint_m(self) -> float:
        """m, radius of the inflated footprint R = robot_radius + margin."""
        return self.robot_radius + self.margin


def free_distances(hit_xy: np.ndarray, hit_valid: np.ndarray, footprint_m: float) -> tuple[float, float]:
    """Free straight-line travel (forward, backward) [m] of the inflated disc before it touches a valid hit.

    hit_xy (n, 2) float robot frame [m]; hit_valid (n,) bool.  ``inf`` where nothing is in the corridor; 0
    where a hit is already inside the inflated footprint in that half.
    """
    x = hit_xy[:, 0].astype(np.float64)
    y = hit_xy[:, 1].astype(np.float64)
    r2 = footprint_m * footprint_m
    corridor = hit_valid & (y * y < r2)
    half_chord = np.sqrt(np.maximum(r2 - y * y, 0.0))
    fwd = corridor & (x > 0.0)
    back = corridor & (x < 0.0)
    d_fwd = float(np.min(np.maximum(x[fwd] - half_chord[fwd], 0.0))) if fwd.any() else math.inf
    d_back = float(np.min(np.maximum(-x[back] - half_chord[back], 0.0))) if back.any() else math.inf
    return d_fwd, d_back


def braking_speed(d: float, acc: float, dt: float) -> float:
    """m/s, largest speed from which one period at that speed plus braking at ``acc`` travels at most ``d`` m."""
    if not math.isfinite(d):
        return math.inf
    return acc * (math.sqrt(dt * dt + 2.0 * max(d, 0.0) / acc) - dt)


class SafetyLayer:
    """Stateful command filter: remembers the previous output for the acceleration limits.

    ``filter(v, w, hit_xy, hit_valid)`` -> ``(v, w, flags)``; ``stop()`` -> the same for a zero request with no
    scan (invalid input).  ``prev`` is the last output ``(v, w)``; ``reset()`` sets it to zero.
    """

    def __init__(self, params: SafetyParams = SafetyParams()) -> None:
        self.params = params
        self.prev = (0.0, 0.0)

    def reset(self) -> None:
        self.prev = (0.0, 0.0)

    def _ramp(self, v_t: float, w_t: float) -> tuple[float, float]:
        p = self.params
        v0, w0 = self.prev
        dv, dw = p.acc_v_max * p.dt, p.acc_w_max * p.dt
        v = min(max(v_t, v0 - dv), v0 + dv)
        w = min(max(w_t, w0 - dw), w0 + dw)
        # v_t and the previous output are inside the velocity limits, so v is too; the clip only guards rounding.
        v = min(max(v, -p.v_max), p.v_max)
        w = min(max(w, -p.w_max), p.w_max)
        self.prev = (v, w)
        return v, w

    def filter(
        self, v_req: float, w_req: float, hit_xy: np.ndarray, hit_valid: np.ndarray
    ) -> tuple[float, float, dict[str, object]]:
        """Limit a requested command ``(v m/s, omega rad/s)`` given the scan's hit points (robot frame)."""
        p = self.params
        if not (math.isfinite(v_req) and math.isfinite(w_req)):
            v, w = self.stop()
            return v, w, {"stop": True, "reason": "command_nonfinite", "d_fwd": math.nan, "d_back": math.nan}
        d_fwd, d_back = free_distances(hit_xy, hit_valid, p.footprint_m)
        hi, lo = p.v_max, -p.v_max
        if d_fwd <= 0.0:
            hi = 0.0
        elif p.brake_cap:
            hi = min(hi, braking_speed(d_fwd, p.acc_v_max, p.dt))
        if d_back <= 0.0:
            lo = 0.0
        elif p.brake_cap:
            lo = max(lo, -braking_speed(d_back, p.acc_v_max, p.dt))
        v_t = min(max(v_req, lo), hi)
        w_t = min(max(w_req, -p.w_max), p.w_max)
        v, w = self._ramp(v_t, w_t)
        flags: dict[str, object] = {
            "stop": d_fwd <= 0.0 and v_req > 0.0 or d_back <= 0.0 and v_req < 0.0,
            "reason": None, "d_fwd": d_fwd, "d_back": d_back,
            "speed_capped": v_t != v_req, "acc_limited": (v, w) != (v_t, w_t),
        }
        return v, w, flags

    def stop(self) -> tuple[float, float]:
        """Output for a zero request without a usable scan (invalid input)."""
        if self.params.hard_stop_on_invalid:
            self.prev = (0.0, 0.0)
            return 0.0, 0.0
        return self._ramp(0.0, 0.0)
