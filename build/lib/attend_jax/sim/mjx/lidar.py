"""LIDAR through ``mjx.ray``: the two corner LRFs of the robot, merged into the SPEC's 360-degree scan.

Geometry
--------
* Each LRF (sites ``lrf_0`` front-left facing +45 deg, ``lrf_1`` rear-right facing -135 deg, see
  :mod:`attend_jax.sim.mjx.mjcf`) casts ``n_site_beams`` horizontal rays evenly over its 270 deg field,
  ``alpha_i = -135 deg + 270 deg * i / (n_site_beams - 1)`` off its axis (default 1081 = the UST-20LX's
  0.25 deg steps).  The robot's own bodies and the floor are excluded (ray group 0 only).
* Every hit point p is moved into the robot-centre frame: ``q = R(-yaw) (p - c)``; its bearing
  ``beta = atan2(q_y, q_x)`` and range ``rho = |q|`` are binned into the centre beam
  ``k = round(beta * n_beams / 2 pi) mod n_beams`` (beam k at yaw + 2 pi k / n_beams, the SPEC layout), keeping
  the nearest point per (site, beam).  This is how a real robot merges two scans into one virtual scan at its
  centre (project both point clouds, then bin): the reported points are real surface points, at most half a
  beam (0.25 deg) off the beam's bearing, so ``rho_k`` is the centre range at some bearing within
  ``+- pi / n_beams`` of beam k.
* A beam that gets points from both sites takes the site whose axis is nearer the beam direction (smaller
  angle off its axis, a static choice per beam since the sites are fixed on the robot); a beam that gets
  points from one site takes that one; a beam that gets none reports no return (``max_range``, kind none).
  Empty beams happen only where a site sees a surface more obliquely than the centre would, so its points
  spread wider than one centre beam apart; with 0.25 deg site steps and 0.5 deg centre beams that needs
  the centre to be more than twice as close (angularly) as the site - only within a few tens of cm of the
  robot, inside its collision disc in practice.
* A surface that is occluded from the centre but visible from a corner site (or vice versa) is reported as
  the site sees it: the merged scan is what the two sensors measure, not a scan from the centre.

With the sites at the centre (``world_to_mjcf(..., lrf_at_centre=True)``) and ``n_site_beams`` =
270 deg / (360 deg / n_beams) + 1, every site ray is exactly a centre beam and the scan equals the analytic
centre raycast up to the wall boxes' half thickness (see :mod:`attend_jax.sim.mjx.mjcf`).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from attend_jax.sim.mjx.backend import MJXBackend, mjx
from attend_jax.sim.mjx.mjcf import GROUP_SCAN

#: UST-20LX: 270 deg in 0.25 deg steps (1081 rays per LRF)
UST20_BEAMS = 1081


def site_off_axis(backend: MJXBackend, n_beams: int) -> np.ndarray:
    """(2, n_beams) float64: |angle| [rad] between centre beam k and each site's axis (robot frame)."""
    phi = 2.0 * np.pi * np.arange(n_beams) / n_beams
    axes = np.array([yaw for (_, _, yaw) in backend.spec.lrf_sites()])
    return np.abs((phi[None, :] - axes[:, None] + np.pi) % (2.0 * np.pi) - np.pi)


def mjx_raycast(backend: MJXBackend, data: mjx.Data, n_beams: int = 720, max_range: float = 20.0,
                min_range: float = 0.05, n_site_beams: int = UST20_BEAMS
                ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Scan of one env (vmap over ``data`` for a batch).  ``data`` must have current kinematics
    (what :meth:`MJXBackend.reset` and :meth:`MJXBackend.step` return).

    Args:
        backend: the model (its ``model``, site names and geom tables).
        data: mjx.Data of one env.
        n_beams: static number of merged centre beams (SPEC 720, beam k at yaw + 2 pi k / n_beams).
        max_range, min_range: [m] returns beyond ``max_range`` are misses; ranges are clipped to the interval.
        n_site_beams: static rays per LRF over its 270 deg field.

    Returns:
        ranges (n_beams,) float32 [m] from the robot centre in [min_range, max_range];
        hit_kind (n_beams,) int32 0 none, 1 wall/static disc, 2 target, 3 other person;
        hit (n_beams,) int32 raw index in the padded layout of ``sim.sense`` (wall i, S + disc j,
        S + C + person p; -1 none), so ``sim``'s height and visibility code works unchanged.
    """
    m, spec = backend.mj_model, backend.spec
    site_ids = [m.site(f"lrf_{k}").id for k in range(2)]
    alpha = -0.5 * spec.lrf_fov + spec.lrf_fov * np.arange(n_site_beams) / (n_site_beams - 1)
    local = np.stack([np.cos(alpha), np.sin(alpha), np.zeros_like(alpha)], axis=1).astype(np.float32)
    groups = tuple(int(g == GROUP_SCAN) for g in range(6))
    yaw = data.qpos[backend.q_yaw]
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    centre = data.qpos[jnp.array([backend.q_x, backend.q_y])]
    geom_hit = jnp.asarray(backend.geom_hit)
    geom_kind = jnp.asarray(backend.geom_kind)
    kappa = n_beams / (2.0 * math.pi)

    rng_sites, hit_sites = [], []
    for sid in site_ids:
        pnt = data.site_xpos[sid]
        vecs = jnp.asarray(local) @ data.site_xmat[sid].T  # (n_site_beams, 3) world directions

        def one(v, pnt=pnt):
            return mjx.ray(backend.model, data, pnt, v, geomgroup=groups, bodyexclude=backend.robot_bodies)

        dist, gid = jax.vmap(one)(vecs)
        ok = (gid >= 0) & (dist >= 0.0)
        p = pnt[None, :2] + jnp.maximum(dist, 0.0)[:, None] * vecs[:, :2]
        rel = p - centre[None, :]
        qx, qy = c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]
        rho = jnp.sqrt(qx * qx + qy * qy)
        ok = ok & (rho <= max_range)
        k = jnp.mod(jnp.round(jnp.arctan2(qy, qx) * kappa).astype(jnp.int32), n_beams)
        k = jnp.where(ok, k, n_beams)  # misses go to a dropped slot
        best = jnp.full(n_beams, jnp.inf, jnp.float32).at[k].min(rho, mode="drop")
        win = ok & (rho <= best[jnp.clip(k, 0, n_beams - 1)])
        gbest = jnp.full(n_beams, -1, jnp.int32).at[jnp.where(win, k, n_beams)].max(gid, mode="drop")
        rng_sites.append(best)
        hit_sites.append(gbest)

    off = site_off_axis(backend, n_beams)
    prefer0 = jnp.asarray(off[0] <= off[1])
    has0, has1 = hit_sites[0] >= 0, hit_sites[1] >= 0
    use0 = has0 & (prefer0 | ~has1)
    gid = jnp.where(use0, hit_sites[0], hit_sites[1])
    rng = jnp.where(use0, rng_sites[0], rng_sites[1])
    miss = gid < 0
    rng = jnp.clip(jnp.where(miss, max_range, rng), min_range, max_range).astype(jnp.float32)
    gsafe = jnp.clip(gid, 0, None)
    kind = jnp.where(miss, 0, geom_kind[gsafe]).astype(jnp.int32)
    hit = jnp.where(miss, -1, geom_hit[gsafe]).astype(jnp.int32)
    return rng, kind, hit
