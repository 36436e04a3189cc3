"""The crowd: spawning and per-step behaviour of everybody but the robot (pure JAX, one env).

Slot 0 is the target (driven by :mod:`attend_jax.sim.scenarios`); in the ``talk`` and ``combined`` scenarios
slot 1 is the target's talk partner, waiting at the talk spot.  The other slots are filled with
U{crowd_min..crowd_max} people (the rest are inactive: parked far away, masked from forces, the LIDAR and
the detector).  Crowd behaviours (SPEC "People"):

- *walkers* (mode 0) follow a random world route in a random direction and turn round at its ends —
  routes are validated walkable, so walkers go between the world's areas without crossing walls;
- *standing* people (mode 1) stand at a random spot of a crowd area, facing a random way;
- *talking groups* (mode 2) of 2 or 3 stand on a circle around a point of a crowd area, facing its centre,
  neighbours ``talk_group_spacing`` apart (SPEC: 0.5-1.5 m; the lower end is raised to 0.7 m so two
  0.25 m discs never start in contact).

Slots 1.. are processed in triplets (1-3, 4-6, ...); each triplet is either three independent people
(walker or standing, by ``frac_standing``), a talking pair plus one independent, or a talking triple, so
the expected fraction of talkers is about ``frac_talking``.  Standing and talking people have zero desired
speed: the driving term damps them and the social force lets them step aside (from the robot too).
Spawn points keep ``SPAWN_CLEAR_M`` from the robot and target start (rejection among a few candidates).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from attend_jax.sim.params import EnvStatic, SimParams
from attend_jax.sim.robot import wrap_angle
from attend_jax.sim.types import PeopleState, WorldArrays

PARK = 1.0e3  # m, where inactive people are parked (beyond any LIDAR range)
SPAWN_CLEAR_M = 2.0  # m, crowd spawn points keep this far from the robot and target start
N_CANDIDATES = 8  # rejection-sampling candidates per spawned person
GROUP_SPACING = (0.7, 1.5)  # m, neighbour distance in talking groups
MODE_WALK, MODE_STAND, MODE_TALK, MODE_TARGET = 0, 1, 2, 3
MODE_REPLAY = 4  # follows a recorded track (attend_jax.sim.replay); no intent, no social force of its own


def _pick(key: jax.Array, mask: jax.Array, shape: tuple = ()) -> jax.Array:
    logits = jnp.where(mask, 0.0, -jnp.inf)
    return jax.random.categorical(key, logits, shape=shape).astype(jnp.int32)


def _route_point(key: jax.Array, world: WorldArrays) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """A random point on a random route: (pos (2,), route, next waypoint index, direction)."""
    k_r, k_s, k_f, k_d, k_l = jax.random.split(key, 5)
    r = _pick(k_r, world.route_mask)
    n = world.route_len[r]
    seg = jax.random.randint(k_s, (), 0, jnp.maximum(n - 1, 1))
    a, b = world.routes[r, seg], world.routes[r, seg + 1]
    f = jax.random.uniform(k_f)
    u = b - a
    normal = jnp.array([-u[1], u[0]]) / jnp.maximum(jnp.linalg.norm(u), 1e-6)
    p = a + f * u + normal * jax.random.uniform(k_l, minval=-0.2, maxval=0.2)
    fwd = jax.random.bernoulli(k_d)
    nxt = jnp.where(fwd, seg + 1, seg)
    return p, r, nxt.astype(jnp.int32), jnp.where(fwd, 1, -1).astype(jnp.int32)


def _area_point(key: jax.Array, world: WorldArrays, margin: jax.Array) -> jax.Array:
    k_a, k_x, k_y = jax.random.split(key, 3)
    a = world.areas[_pick(k_a, world.area_mask)]
    mx = jnp.minimum(margin, 0.5 * (a[2] - a[0]) - 1e-3)
    my = jnp.minimum(margin, 0.5 * (a[3] - a[1]) - 1e-3)
    x = jax.random.uniform(k_x, minval=a[0] + mx, maxval=a[2] - mx)
    y = jax.random.uniform(k_y, minval=a[1] + my, maxval=a[3] - my)
    return jnp.stack([x, y])


def _clear(p: jax.Array, avoid: jax.Array, discs: jax.Array, disc_mask: jax.Array) -> jax.Array:
    far = jnp.all(jnp.linalg.norm(avoid - p, axis=-1) >= SPAWN_CLEAR_M)
    dd = jnp.linalg.norm(discs[:, :2] - p, axis=-1) - discs[:, 2]
    return far & jnp.all(jnp.where(disc_mask, dd >= 0.45, True))


def _first_clear(cands: jax.Array, ok: jax.Array) -> jax.Array:
    """Index of the first True in ok (the last candidate when none is)."""
    return jnp.where(ok.any(), jnp.argmax(ok), ok.shape[0] - 1)


def spawn_crowd(key: jax.Array, world: WorldArrays, discs: jax.Array, avoid: jax.Array, sp: SimParams,
                static: EnvStatic, partner: dict) -> PeopleState:
    """Spawn people slots 0..P-1 (slot 0 is filled in by the caller with the target)."""
    p_total = static.max_people
    keys = jax.random.split(key, 8)
    k_n, k_type, k_mode, k_speed, k_h, k_hs, k_yaw, k_pos = keys
    n_crowd = jax.random.randint(k_n, (), sp.crowd_min, sp.crowd_max + 1)
    slot = jnp.arange(p_total)
    active = (slot >= 1) & (slot <= n_crowd)
    has_partner = partner["has_partner"]
    active = active | ((slot == 1) & has_partner)

    # triplet structure: 0 independent, 1 talking pair + one, 2 talking triple
    n_trip = (p_total - 1 + 2) // 3
    p_talk = sp.frac_talking
    u_type = jax.random.uniform(k_type, (n_trip,))
    trip_type = jnp.where(u_type < 0.5 * p_talk, 2, jnp.where(u_type < 1.2 * p_talk, 1, 0))
    trip = jnp.clip((slot - 1) // 3, 0, n_trip - 1)
    pos_in = (slot - 1) % 3
    ttype = trip_type[trip]
    talking = (slot >= 1) & (((ttype == 1) & (pos_in < 2)) | (ttype == 2))
    group_n = jnp.where(ttype == 2, 3, 2)
    standing = jax.random.uniform(k_mode, (p_total,)) < sp.frac_standing / jnp.maximum(1.0 - p_talk, 1e-3)
    mode = jnp.where(talking, MODE_TALK, jnp.where(standing, MODE_STAND, MODE_WALK))

    # positions: per slot candidates of each kind
    cand_keys = jax.random.split(k_pos, (p_total, N_CANDIDATES, 2))
    route_p, route_r, route_nxt, route_dir = jax.vmap(jax.vmap(lambda k: _route_point(k, world)))(
        cand_keys[:, :, 0])
    area_p = jax.vmap(jax.vmap(lambda k: _area_point(k, world, jnp.float32(0.3))))(cand_keys[:, :, 1])
    ok_route = jax.vmap(jax.vmap(lambda q: _clear(q, avoid, discs, world.disc_mask)))(route_p)
    ok_area = jax.vmap(jax.vmap(lambda q: _clear(q, avoid, discs, world.disc_mask)))(area_p)
    ir = jax.vmap(_first_clear)(route_p, ok_route)
    ia = jax.vmap(_first_clear)(area_p, ok_area)
    take = lambda a, i: jnp.take_along_axis(a, i.reshape((-1,) + (1,) * (a.ndim - 1)), axis=1)[:, 0]  # noqa: E731
    walk_pos = take(route_p, ir)
    stand_pos = take(area_p, ia)

    # talking groups share the centre of their triplet's first slot
    k_g, k_s2, k_ph = jax.random.split(k_yaw, 3)
    centre = stand_pos[1 + 3 * jnp.arange(n_trip)].reshape(n_trip, 2)  # (n_trip, 2)
    spacing = jax.random.uniform(k_s2, (n_trip,), minval=GROUP_SPACING[0], maxval=GROUP_SPACING[1])
    phase0 = jax.random.uniform(k_ph, (n_trip,), minval=-jnp.pi, maxval=jnp.pi)
    radius = spacing[trip] / (2.0 * jnp.sin(jnp.pi / group_n))
    ang = phase0[trip] + 2.0 * jnp.pi * pos_in / group_n
    talk_pos = centre[trip] + radius[:, None] * jnp.stack([jnp.cos(ang), jnp.sin(ang)], -1)
    talk_yaw = wrap_angle(ang + jnp.pi)

    pos = jnp.where((mode == MODE_WALK)[:, None], walk_pos,
                    jnp.where((mode == MODE_TALK)[:, None], talk_pos, stand_pos))
    yaw_rand = jax.random.uniform(k_g, (p_total,), minval=-jnp.pi, maxval=jnp.pi)
    # walkers face their next waypoint
    route = take(route_r, ir)
    nxt = take(route_nxt, ir)
    wdir = take(route_dir, ir)
    wp = world.routes[route, nxt]
    d = wp - walk_pos
    walk_yaw = jnp.arctan2(d[:, 1], d[:, 0])
    yaw = jnp.where(mode == MODE_WALK, walk_yaw, jnp.where(mode == MODE_TALK, talk_yaw, yaw_rand))

    # the talk partner (slot 1) waits at the talk spot facing where the target will stop
    is_partner = (slot == 1) & has_partner
    pos = jnp.where(is_partner[:, None], partner["partner_pos"][None, :], pos)
    yaw = jnp.where(is_partner, partner["partner_yaw"], yaw)
    mode = jnp.where(is_partner, MODE_STAND, mode)

    speed = jnp.clip(sp.speed_mean + sp.speed_std * jax.random.normal(k_speed, (p_total,)),
                     sp.speed_min, sp.speed_max)
    hs = sp.height_mean + sp.height_std * jax.random.normal(k_h, (p_total,))
    hsit = sp.seated_height_mean + sp.seated_height_std * jax.random.normal(k_hs, (p_total,))
    pos = jnp.where(active[:, None], pos, PARK + 3.0 * slot[:, None].astype(jnp.float32))
    mode = jnp.where(slot == 0, MODE_TARGET, mode)
    return PeopleState(
        pos=pos.astype(jnp.float32), vel=jnp.zeros((p_total, 2), jnp.float32), yaw=yaw.astype(jnp.float32),
        height=hs.astype(jnp.float32), stand_height=hs.astype(jnp.float32), seat_height=hsit.astype(jnp.float32),
        desired_speed=speed.astype(jnp.float32), active=active, mode=mode.astype(jnp.int32),
        route=route.astype(jnp.int32), wp_idx=nxt.astype(jnp.int32), wp_dir=wdir.astype(jnp.int32),
        face_yaw=yaw.astype(jnp.float32),
    )


def walker_intent(people: PeopleState, world: WorldArrays, sp: SimParams) -> tuple[PeopleState, jax.Array]:
    """Advance walkers' waypoints on arrival (turning round at route ends); return goal directions (P, 2)."""
    wp = world.routes[people.route, people.wp_idx]
    arrived = jnp.linalg.norm(wp - people.pos, axis=-1) < sp.waypoint_tol_m
    n = world.route_len[people.route]
    nxt = people.wp_idx + people.wp_dir
    turn = (nxt < 0) | (nxt >= n)
    new_dir = jnp.where(arrived & turn, -people.wp_dir, people.wp_dir)
    new_idx = jnp.where(arrived, jnp.where(turn, people.wp_idx - people.wp_dir, nxt), people.wp_idx)
    is_walker = people.mode == MODE_WALK
    new_idx = jnp.where(is_walker, new_idx, people.wp_idx)
    new_dir = jnp.where(is_walker, new_dir, people.wp_dir)
    wp = world.routes[people.route, new_idx]
    d = wp - people.pos
    gdir = d / jnp.maximum(jnp.linalg.norm(d, axis=-1, keepdims=True), 1e-6)
    return people.replace(wp_idx=new_idx.astype(jnp.int32), wp_dir=new_dir.astype(jnp.int32)), gdir


def update_yaw(people: PeopleState, held0: jax.Array) -> jax.Array:
    """Walkers face their velocity when moving (> 0.2 m/s); others keep their facing.  Slot 0 when held
    by the scenario keeps the yaw the scenario set."""
    speed = jnp.linalg.norm(people.vel, axis=-1)
    moving_yaw = jnp.arctan2(people.vel[:, 1], people.vel[:, 0])
    walker_like = (people.mode == MODE_WALK) | (people.mode == MODE_TARGET)
    yaw = jnp.where(walker_like & (speed > 0.2), moving_yaw, people.yaw)
    yaw = yaw.at[0].set(jnp.where(held0, people.yaw[0], yaw[0]))
    return yaw
