"""Plain-numpy reference implementations (the oracles), written for one env, float64, loops welcome.

They are deliberately written a different way from the JAX code they check, so a test comparing the two is
an independent check:

* :func:`raycast_np` intersects every beam with every primitive by solving the ray/segment system with
  Cramer's rule and the ray/circle quadratic, in float64 (the JAX raycaster works in the robot frame with
  inverse ranges and per-sector culling, in float32).
* :func:`social_force_np` takes the forces as central finite differences of the *potentials* (the JAX code
  uses ``jax.grad``).
* :func:`unicycle_np` integrates the unicycle exactly along its arc.
* :func:`integrate_people_np` is the semi-implicit Euler step of the people.

They double as the per-env "peer" in the benchmarks, so they avoid absurd slowness (numpy over beams for
each primitive) but stay plain.
"""

from __future__ import annotations

import math

import numpy as np

#: m, a ray passing at most this far outside a disc still counts as hitting it (the tangent point).
GRAZE_TOL_M = 1.0e-5


def raycast_np(
    pose: np.ndarray,
    walls: np.ndarray,
    discs: np.ndarray,
    n_beams: int,
    max_range: float,
    min_range: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Brute-force LIDAR: every beam against every primitive, float64.

    Args:
        pose: (3,) x [m], y [m], yaw [rad] of the sensor in the world frame.
        walls: (S, 4) segments x1, y1, x2, y2 [m].  All rows are used (no masks: pass only real rows).
        discs: (C, 3) x, y, r [m].
        n_beams: beam k points at ``yaw + 2*pi*k/n_beams``.
        max_range, min_range: [m] clip range; nothing within ``max_range`` gives ``max_range`` and hit -1.

    Returns:
        ranges (n_beams,) float64 in [min_range, max_range]; hit (n_beams,) int64: wall index, ``S`` + disc
        index, or -1.  A sensor inside a disc (distance to its centre < r) reports min_range and that disc
        for every beam (the lowest such disc index).  Ray/segment hits include the endpoints; a ray parallel
        to a segment never hits it.  A ray passing within :data:`GRAZE_TOL_M` of a disc's rim hits it.
    """
    walls = np.asarray(walls, np.float64).reshape(-1, 4)
    discs = np.asarray(discs, np.float64).reshape(-1, 3)
    x, y, yaw = (float(v) for v in pose)
    n_walls = walls.shape[0]
    ang = yaw + 2.0 * math.pi * np.arange(n_beams) / n_beams
    dx, dy = np.cos(ang), np.sin(ang)
    best = np.full(n_beams, np.inf)
    hit = np.full(n_beams, -1, np.int64)

    for j, (cx, cy, r) in enumerate(discs):
        if math.hypot(cx - x, cy - y) < r:
            return np.full(n_beams, float(min_range)), np.full(n_beams, n_walls + j, np.int64)

    for i, (x1, y1, x2, y2) in enumerate(walls):
        ex, ey = x2 - x1, y2 - y1
        wx, wy = x1 - x, y1 - y
        # o + t d = p1 + u e  ->  t d - u e = w; Cramer with det = cross(d, -e) = -(dx ey - dy ex)
        det = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wx * ey - wy * ex) / det
            u = (wx * dy - wy * dx) / det
        ok = (np.abs(det) > 1e-12) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
        better = ok & (t < best)
        best = np.where(better, t, best)
        hit = np.where(better, i, hit)

    for j, (cx, cy, r) in enumerate(discs):
        fx, fy = cx - x, cy - y
        m = fx * dx + fy * dy  # distance along the beam to the foot of the centre
        q2 = fx * fx + fy * fy - m * m  # squared perpendicular distance of the centre from the beam
        ok = (m > 0.0) & (q2 <= (r + GRAZE_TOL_M) ** 2)
        t = m - np.sqrt(np.maximum(r * r - q2, 0.0))
        better = ok & (t < best)
        best = np.where(better, t, best)
        hit = np.where(better, n_walls + j, hit)

    far = best > max_range
    hit = np.where(far, -1, hit)
    ranges = np.clip(np.where(far, max_range, best), min_range, max_range)
    return ranges, hit


def unicycle_np(pose: np.ndarray, v: float, w: float, dt: float) -> np.ndarray:
    """Exact unicycle step.  pose (3,) x [m], y [m], yaw [rad]; v [m/s], w [rad/s], dt [s] -> (3,) pose.

    Straight line when |w| < 1e-6 rad/s, otherwise the circular arc of radius v/w.  Yaw is wrapped to [-pi, pi).
    """
    x, y, th = (float(p) for p in pose)
    if abs(w) < 1e-6:
        x += v * dt * math.cos(th)
        y += v * dt * math.sin(th)
    else:
        x += v / w * (math.sin(th + w * dt) - math.sin(th))
        y -= v / w * (math.cos(th + w * dt) - math.cos(th))
    th = (th + w * dt + math.pi) % (2.0 * math.pi) - math.pi
    return np.array([x, y, th])


# ----------------------------------------------------------------------------------------------------------
# Social force (Helbing & Molnar 1995), forces as central finite differences of the potentials.
# ----------------------------------------------------------------------------------------------------------

_FD_H = 1.0e-6  # m, central-difference step


def _grad_fd(fun, x: np.ndarray) -> np.ndarray:
    g = np.zeros(2)
    for k in range(2):
        e = np.zeros(2)
        e[k] = _FD_H
        g[k] = (fun(x + e) - fun(x - e)) / (2.0 * _FD_H)
    return g


def _ped_potential(r_ab: np.ndarray, step: float, e_b: np.ndarray, v0: float, sigma: float) -> float:
    """V(b) = V0 exp(-b/sigma), 2b = sqrt((|r| + |r - s e_b|)^2 - s^2), s = v_b * ellipse_dt."""
    n1 = math.hypot(*r_ab)
    n2 = math.hypot(*(r_ab - step * e_b))
    b = 0.5 * math.sqrt(max((n1 + n2) ** 2 - step**2, 0.0))
    return v0 * math.exp(-b / sigma)


def _nearest_on_segment(p: np.ndarray, seg: np.ndarray) -> np.ndarray:
    a, b = seg[:2], seg[2:]
    e = b - a
    ee = float(e @ e)
    u = 0.0 if ee == 0.0 else min(max(float((p - a) @ e) / ee, 0.0), 1.0)
    return a + u * e


def social_force_np(
    pos: np.ndarray,
    vel: np.ndarray,
    goal_dir: np.ndarray,
    desired_speed: np.ndarray,
    active: np.ndarray,
    walls: np.ndarray,
    wall_mask: np.ndarray,
    discs: np.ndarray,
    disc_mask: np.ndarray,
    robot_pos: np.ndarray,
    robot_vel: np.ndarray,
    robot_repels: bool,
    params,
) -> np.ndarray:
    """Helbing-Molnar acceleration of each person [m/s^2], (P, 2) float64.  Same arguments and conventions
    as :func:`attend_jax.sim.social_force.social_force` (``params`` is a ``SocialForceParams``; its fields are
    read as floats).  Forces are central finite differences of the potentials."""
    tau, v0, sigma = float(params.tau), float(params.v0), float(params.sigma)
    u0, r_obs = float(params.u0), float(params.r_obs)
    cosphi = math.cos(math.radians(0.5 * float(params.fov_deg)))
    c_out, dt_e = float(params.fov_weight), float(params.ellipse_dt)
    pos = np.asarray(pos, np.float64)
    vel = np.asarray(vel, np.float64)
    goal_dir = np.asarray(goal_dir, np.float64)
    n = pos.shape[0]
    acc = np.zeros((n, 2))

    # sources: every active person, then the robot
    src_pos = [pos[b] for b in range(n)]
    src_vel = [vel[b] for b in range(n)]
    src_dir = [goal_dir[b] for b in range(n)]
    src_on = [bool(active[b]) for b in range(n)]
    rv = np.asarray(robot_vel, np.float64)
    rs = math.hypot(*rv)
    src_pos.append(np.asarray(robot_pos, np.float64))
    src_vel.append(rv)
    src_dir.append(rv / rs if rs > 1e-9 else np.zeros(2))
    src_on.append(bool(robot_repels))

    for a in range(n):
        if not active[a]:
            continue
        f = (desired_speed[a] * goal_dir[a] - vel[a]) / tau
        for b in range(n + 1):
            if b == a or not src_on[b]:
                continue
            step = math.hypot(*src_vel[b]) * dt_e
            r_ab = pos[a] - src_pos[b]
            if math.hypot(*r_ab) < 1e-6:
                continue  # coincident: no defined direction, no force
            e_b = src_dir[b]
            fab = -_grad_fd(lambda r, step=step, e_b=e_b: _ped_potential(r, step, e_b, v0, sigma), r_ab)
            fnorm = math.hypot(*fab)
            in_view = float(goal_dir[a] @ (-fab)) >= fnorm * cosphi
            f = f + (1.0 if in_view else c_out) * fab
        for s in range(np.shape(walls)[0]):
            if not wall_mask[s]:
                continue
            seg = np.asarray(walls[s], np.float64)

            def u_wall(p, seg=seg):
                return u0 * math.exp(-math.hypot(*(p - _nearest_on_segment(p, seg))) / r_obs)

            if math.hypot(*(pos[a] - _nearest_on_segment(pos[a], seg))) < 1e-6:
                continue  # exactly on the wall: no defined direction
            f = f - _grad_fd(u_wall, pos[a])
        for c in range(np.shape(discs)[0]):
            if not disc_mask[c]:
                continue
            cx, cy, cr = (float(v) for v in discs[c])
            if math.hypot(pos[a][0] - cx, pos[a][1] - cy) < 1e-6:
                continue

            def u_disc(p, cx=cx, cy=cy, cr=cr):
                return u0 * math.exp(-(math.hypot(p[0] - cx, p[1] - cy) - cr) / r_obs)

            f = f - _grad_fd(u_disc, pos[a])
        acc[a] = f
    return acc


def integrate_people_np(
    pos: np.ndarray, vel: np.ndarray, acc: np.ndarray, vmax: np.ndarray, dt: float, frozen: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Semi-implicit Euler: v' = clip_speed(v + a dt, vmax); p' = p + v' dt.  Frozen rows are returned
    unchanged.  Shapes (P, 2), (P, 2), (P, 2), (P,), scalar [s], (P,) bool."""
    pos = np.array(pos, np.float64)
    vel = np.array(vel, np.float64)
    for i in range(pos.shape[0]):
        if frozen[i]:
            continue
        v = vel[i] + acc[i] * dt
        s = math.hypot(*v)
        if s > vmax[i]:
            v = v * (vmax[i] / s)
        vel[i] = v
        pos[i] = pos[i] + v * dt
    return pos, vel
