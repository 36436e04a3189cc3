"""The target person's scenario machine (SPEC "People", target scenarios), pure JAX for one env.

A scenario is a *plan*: the waypoints of a world route, with detours spliced in (a chair to sit on, a
partner to talk to) and a dwell event attached to some waypoints.  On reaching a waypoint with an event the
target dwells:

- ``stand``: stops for U(stand_min_s, stand_max_s), keeping its heading;           state STANDING
- ``sit``: turns to the chair's facing and steps onto the seat over ``sit_turn_s``  (STANDING), sits down
  (height falls to its seated height over ``sit_down_s``), dwells U(sit_min_s, sit_max_s) (SITTING), stands up
  over ``sit_down_s`` (SITTING), and walks back to the route;
- ``talk``: stops facing its partner, who waits at the talk spot, U(talk_dist_min_m, talk_dist_max_m) in
  front of it, for U(talk_min_s, talk_max_s)                                          (TALKING).

Scenarios (``env.user_state``): ``walk`` a random route (either direction; with ``env.designated_route`` the
world's designated route, forward) to its end; ``stand`` a random route
with a stand event at a random inner waypoint; ``sit`` the route of a random chair with its seat detour;
``talk`` the route of a random talk spot with its detour; ``combined`` (paper Fig. 16) the world's
``combined`` route with stand, sit and talk events in that order.  Goal: ``walk``/``combined`` when the
target reaches the plan's last waypoint; ``stand``/``sit``/``talk`` once the dwell is over and the target
has walked on for ``walk_on_s`` (or reached the end of the plan).

Detours are out-and-back (``access -> detour point -> access``) so every leg the target walks is a leg the
world loader validated as clear.  While turning and dwelling the target is held in place by the scenario
(``frozen``); otherwise the social force moves it like everybody else.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from attend_jax.sim.params import EnvStatic, SimParams
from attend_jax.sim.robot import wrap_angle
from attend_jax.sim.types import PeopleState, TargetState, WorldArrays
from attend_jax.user_state import UserState

EV_NONE, EV_STAND, EV_SIT, EV_TALK = 0, 1, 2, 3
PH_WALK, PH_TURN, PH_DWELL, PH_STANDUP, PH_DONE = 0, 1, 2, 3, 4


def _route_points(world: WorldArrays, route: jax.Array, reverse: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(M, 2) waypoints of a route, optionally reversed, padded by repeating the last point; and its length."""
    m = world.routes.shape[1]
    n = world.route_len[route]
    i = jnp.arange(m)
    src = jnp.where(reverse, n - 1 - i, i)
    src = jnp.clip(src, 0, n - 1)
    src = jnp.where(i < n, src, jnp.where(reverse, 0, n - 1))
    return world.routes[route][src], n


def _splice(pts: jax.Array, n: jax.Array, access: jax.Array, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Insert the detour ``access -> q -> access`` after waypoint ``access``: (Mt, 2) -> (Mt, 2), n + 2."""
    mt = pts.shape[0]
    i = jnp.arange(mt)
    src = jnp.where(i <= access, i, jnp.where(i >= access + 3, i - 2, access))
    src = jnp.clip(src, 0, mt - 1)
    out = jnp.where((i == access + 1)[:, None], q[None, :], pts[src])
    return out, n + 2


def _shift_events(arr: jax.Array, access: jax.Array) -> jax.Array:
    mt = arr.shape[0]
    i = jnp.arange(mt)
    src = jnp.where(i <= access, i, jnp.where(i >= access + 3, i - 2, access))
    out = arr[jnp.clip(src, 0, mt - 1)]
    return jnp.where((i == access + 1) | (i == access + 2), jnp.zeros_like(out), out)


def _pick(key: jax.Array, mask: jax.Array) -> jax.Array:
    """Uniform random index among True entries of ``mask`` (index 0 if none)."""
    logits = jnp.where(mask, 0.0, -jnp.inf)
    return jnp.where(mask.any(), jax.random.categorical(key, logits), 0).astype(jnp.int32)


def build_plan(key: jax.Array, world: WorldArrays, sp: SimParams, static: EnvStatic) -> dict:
    """Draw the target's plan.  Returns a dict of plan arrays plus the talk partner's pose (if any)."""
    mt = static.plan_len
    k_route, k_rev, k_stand, k_chair, k_spot, k_dw1, k_dw2, k_dw3, k_dist = jax.random.split(key, 9)
    scen = static.scenario
    if scen in ("walk", "stand"):
        route = jnp.where(sp.designated_route, world.designated_route, _pick(k_route, world.route_mask))
        reverse = jax.random.bernoulli(k_rev) & ~sp.designated_route
    elif scen == "sit":
        chair = _pick(k_chair, world.chair_mask)
        route, reverse = world.chair_route[chair], jnp.bool_(False)
    elif scen == "talk":
        spot = _pick(k_spot, world.spot_mask)
        route, reverse = world.spot_route[spot], jnp.bool_(False)
    elif scen == "combined":
        route, reverse = world.combined[0], jnp.bool_(False)
        chair, spot = world.combined[2], world.combined[3]
    else:  # pragma: no cover - validated by the config Literal
        raise ValueError(f"unknown scenario {scen!r}")

    base, n = _route_points(world, route, reverse)
    pts = jnp.concatenate([base, jnp.repeat(base[-1:], mt - base.shape[0], axis=0)], axis=0)
    event = jnp.zeros(mt, jnp.int32)
    dwell = jnp.zeros(mt, jnp.float32)
    face = jnp.zeros(mt, jnp.float32)
    partner_pos = jnp.zeros(2)
    partner_yaw = jnp.float32(0.0)
    has_partner = jnp.bool_(False)

    def uni(k: jax.Array, lo: jax.Array, hi: jax.Array) -> jax.Array:
        return jax.random.uniform(k, (), minval=lo, maxval=hi)

    if scen == "stand":
        # an inner waypoint, so the target has walked before stopping and walks on after
        k = 1 + jax.random.randint(k_stand, (), 0, jnp.maximum(n - 2, 1))
        event = event.at[k].set(EV_STAND)
        dwell = dwell.at[k].set(uni(k_dw1, sp.stand_min_s, sp.stand_max_s))
    if scen == "combined":
        k = world.combined[1]
        event = event.at[k].set(EV_STAND)
        dwell = dwell.at[k].set(uni(k_dw1, sp.stand_min_s, sp.stand_max_s))
    talk_shift = jnp.int32(0)
    if scen in ("sit", "combined"):
        a = world.chair_access[chair]
        seat = world.chair_pose[chair, :2]
        pts, n = _splice(pts, n, a, seat)
        event, dwell, face = _shift_events(event, a), _shift_events(dwell, a), _shift_events(face, a)
        event = event.at[a + 1].set(EV_SIT)
        dwell = dwell.at[a + 1].set(uni(k_dw2, sp.sit_min_s, sp.sit_max_s))
        face = face.at[a + 1].set(world.chair_pose[chair, 2])
        talk_shift = jnp.int32(2)
    if scen in ("talk", "combined"):
        a = world.spot_access[spot] + talk_shift
        spot_xy = world.spot_pos[spot]
        u = spot_xy - pts[a]
        u = u / jnp.maximum(jnp.linalg.norm(u), 1e-6)
        d = uni(k_dist, sp.talk_dist_min_m, sp.talk_dist_max_m)
        stop = spot_xy - d * u
        pts, n = _splice(pts, n, a, stop)
        event, dwell, face = _shift_events(event, a), _shift_events(dwell, a), _shift_events(face, a)
        event = event.at[a + 1].set(EV_TALK)
        dwell = dwell.at[a + 1].set(uni(k_dw3, sp.talk_min_s, sp.talk_max_s))
        face = face.at[a + 1].set(jnp.arctan2(u[1], u[0]))
        partner_pos, partner_yaw, has_partner = spot_xy, jnp.arctan2(-u[1], -u[0]), jnp.bool_(True)
    # pad beyond n with the final point
    i = jnp.arange(mt)
    pts = jnp.where((i < n)[:, None], pts, pts[n - 1][None, :])
    return dict(plan=pts, plan_len=n, plan_event=jnp.where(i < n, event, 0), plan_dwell=dwell,
                plan_face=face, partner_pos=partner_pos, partner_yaw=partner_yaw, has_partner=has_partner)


def init_target(plan: dict) -> TargetState:
    n_dwell = jnp.sum(plan["plan_event"] > 0).astype(jnp.int32)
    return TargetState(
        plan=plan["plan"], plan_len=plan["plan_len"], plan_event=plan["plan_event"],
        plan_dwell=plan["plan_dwell"], plan_face=plan["plan_face"], idx=jnp.int32(1),
        phase=jnp.int32(PH_WALK), phase_t=jnp.float32(0.0), dwell_kind=jnp.int32(EV_NONE),
        dwell_len=jnp.float32(0.0), dwells_left=n_dwell, walk_on_t=jnp.float32(0.0),
        user_state=jnp.int32(UserState.WALKING), goal=jnp.bool_(False),
    )


def target_intent(tgt: TargetState, pos: jax.Array, sp: SimParams) -> tuple[jax.Array, jax.Array]:
    """Goal direction (2,) and whether the target wants to walk this step (phase WALK or DONE)."""
    wp = tgt.plan[tgt.idx]
    d = wp - pos
    dist = jnp.linalg.norm(d)
    walking = (tgt.phase == PH_WALK) | (tgt.phase == PH_DONE)
    return d / jnp.maximum(dist, 1e-6), walking


def target_update(tgt: TargetState, people: PeopleState, sp: SimParams, static: EnvStatic
                  ) -> tuple[TargetState, PeopleState]:
    """Advance the scenario machine one step after people moved (slot 0 is the target).

    Handles arrivals, dwell timing, the turn onto a seat, height changes, the target's orientation while
    held, and the ground-truth user state.  Returns the new target state and people with slot 0 updated.
    """
    dt = sp.dt
    pos = people.pos[0]
    wp = tgt.plan[tgt.idx]
    ev = tgt.plan_event[tgt.idx]
    # a seat lies in front of its chair body, whose obstacle force keeps a walker ~0.5 m off: the target
    # "arrives" at a seat within seat_arrive_m and is then led onto it during the turn
    tol = jnp.where(ev == EV_SIT, sp.seat_arrive_m, jnp.where(ev == EV_TALK, sp.talk_arrive_m, sp.waypoint_tol_m))
    arrived = jnp.linalg.norm(wp - pos) < tol
    last = tgt.idx >= tgt.plan_len - 1
    walking = (tgt.phase == PH_WALK) | (tgt.phase == PH_DONE)
    t = tgt.phase_t + dt

    # --- walking: arrivals
    start_dwell = walking & arrived & (ev != EV_NONE)
    advance = walking & arrived & ~last & (ev == EV_NONE)
    reached_end = walking & arrived & last & (ev == EV_NONE)
    new_idx = jnp.where(advance, tgt.idx + 1, tgt.idx)
    phase = jnp.where(start_dwell, jnp.where(ev == EV_SIT, PH_TURN, PH_DWELL), tgt.phase)
    phase_t = jnp.where(start_dwell, 0.0, t)
    dwell_kind = jnp.where(start_dwell, ev, tgt.dwell_kind)
    dwell_len = jnp.where(start_dwell, tgt.plan_dwell[tgt.idx], tgt.dwell_len)

    # --- turn onto the seat (sit only): step onto the seat point and turn to the chair's facing
    in_turn = tgt.phase == PH_TURN
    turn_done = in_turn & (t >= sp.sit_turn_s)
    phase = jnp.where(turn_done, PH_DWELL, phase)
    phase_t = jnp.where(turn_done, 0.0, phase_t)

    # --- dwell
    in_dwell = tgt.phase == PH_DWELL
    dwell_done = in_dwell & (t >= tgt.dwell_len)
    sitting = tgt.dwell_kind == EV_SIT
    phase = jnp.where(dwell_done, jnp.where(sitting, PH_STANDUP, PH_WALK), phase)
    phase_t = jnp.where(dwell_done, 0.0, phase_t)

    in_standup = tgt.phase == PH_STANDUP
    standup_done = in_standup & (t >= sp.sit_down_s)
    phase = jnp.where(standup_done, PH_WALK, phase)
    phase_t = jnp.where(standup_done, 0.0, phase_t)
    ends_dwell = (dwell_done & ~sitting) | standup_done
    # leaving a dwell: head for the next waypoint
    new_idx = jnp.where(ends_dwell & (new_idx < tgt.plan_len - 1), new_idx + 1, new_idx)
    dwells_left = tgt.dwells_left - ends_dwell.astype(jnp.int32)
    walk_on_t = jnp.where(ends_dwell, 0.0, tgt.walk_on_t + jnp.where(walking, dt, 0.0))
    phase = jnp.where(reached_end, PH_DONE, phase)

    # --- goal
    if static.scenario in ("walk", "combined"):
        goal = reached_end
    else:
        all_dwelt = tgt.dwells_left <= 0
        goal = (all_dwelt & walking & (walk_on_t >= sp.walk_on_s)) | reached_end
    goal = tgt.goal | goal

    # --- pose and height of the target while it is held by the scenario
    face = tgt.plan_face[tgt.idx]
    seat = wp
    remaining = jnp.maximum(sp.sit_turn_s - tgt.phase_t, dt)
    frac = jnp.clip(dt / remaining, 0.0, 1.0)
    yaw0 = people.yaw[0]
    turn_yaw = wrap_angle(yaw0 + frac * wrap_angle(face - yaw0))
    turn_pos = pos + frac * (seat - pos)
    pos_new = jnp.where(in_turn, turn_pos, pos)
    dwell_yaw = jnp.where(tgt.dwell_kind == EV_STAND, yaw0, face)
    yaw_new = jnp.where(in_turn, turn_yaw, jnp.where(in_dwell | in_standup, dwell_yaw, yaw0))
    # talking: target and partner (slot 1) turn to face each other where they actually stand
    talking = ((phase == PH_DWELL) & (dwell_kind == EV_TALK)) if static.max_people > 1 else jnp.bool_(False)
    d_tp = people.pos[1] - pos_new
    to_partner = jnp.arctan2(d_tp[1], d_tp[0])
    yaw_new = jnp.where(talking, to_partner, yaw_new)
    partner_yaw = jnp.where(talking, wrap_angle(to_partner + jnp.pi), people.yaw[1])

    hs, hsit = people.stand_height[0], people.seat_height[0]
    down = jnp.clip(phase_t / sp.sit_down_s, 0.0, 1.0)
    h_dwell_sit = hs + (hsit - hs) * down
    h_standup = hsit + (hs - hsit) * down
    height = jnp.where(
        (phase == PH_DWELL) & (dwell_kind == EV_SIT), h_dwell_sit,
        jnp.where(phase == PH_STANDUP, h_standup, hs),
    )

    # --- ground-truth user state (SPEC order of the classifier does not matter here: this is the truth)
    user = jnp.where(
        (phase == PH_WALK) | (phase == PH_DONE), UserState.WALKING,
        jnp.where(phase == PH_TURN, UserState.STANDING,
                  jnp.where((phase == PH_DWELL) & (dwell_kind == EV_STAND), UserState.STANDING,
                            jnp.where((phase == PH_DWELL) & (dwell_kind == EV_TALK), UserState.TALKING,
                                      UserState.SITTING))),
    ).astype(jnp.int32)

    held = (phase == PH_TURN) | (phase == PH_DWELL) | (phase == PH_STANDUP)
    vel0 = jnp.where(held, 0.0, people.vel[0])
    people = people.replace(
        pos=people.pos.at[0].set(pos_new), vel=people.vel.at[0].set(vel0),
        yaw=people.yaw.at[0].set(yaw_new).at[1].set(partner_yaw), height=people.height.at[0].set(height),
    )
    tgt = tgt.replace(idx=new_idx.astype(jnp.int32), phase=phase.astype(jnp.int32), phase_t=phase_t,
                      dwell_kind=dwell_kind.astype(jnp.int32), dwell_len=dwell_len, dwells_left=dwells_left,
                      walk_on_t=walk_on_t, user_state=user, goal=goal)
    return tgt, people


def target_held(tgt: TargetState) -> jax.Array:
    """True while the scenario holds the target in place (turning, dwelling, standing up)."""
    return (tgt.phase == PH_TURN) | (tgt.phase == PH_DWELL) | (tgt.phase == PH_STANDUP)
