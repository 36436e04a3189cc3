"""The protocol's per-case metrics and their summary (definitions: :mod:`attend_jax.eval.protocol`'s docstring):
the preferred zone of each user state, the geometry of the others, and :func:`summarise_protocol`, which turns
the per-case arrays into the report."""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from attend_jax.eval.rollout import OUTCOMES, summarise
from attend_jax.reward.rewards import body_frame_position
from attend_jax.sim.robot import wrap_angle
from attend_jax.sim.types import EnvState
from attend_jax.user_state import UserState

REWARD_TERMS = ("relative_position", "trans_acc", "rot_acc", "heading", "episode_end")


@struct.dataclass
class MetricParams:
    """Constants of the social metrics (traced floats; defaults from the issue / SPEC)."""

    personal_space_m: float = 0.45  # m, clearance below which a person's personal space is intruded
    walk_lobe_x_m: float = -0.2  # m, companion-lobe centres (x, +-y) in the target's frame (walk/stand)
    walk_lobe_y_m: float = 0.7  # m
    walk_zone_radius_m: float = 0.5  # m, walk/stand zone: within this of either lobe centre
    sit_d_m: float = 1.3  # m, sitting: preferred distance (eq. 6)
    talk_d_m: float = 1.0  # m, talking: preferred distance (eq. 7)
    dist_tol_m: float = 0.3  # m, sit/talk zone: |d - d_pref| <= this
    sit_theta_rad: float = math.pi / 4  # rad, sitting lobes at +-45 deg from the target's front
    talk_theta_rad: float = math.pi / 2  # rad, talking lobes at +-90 deg
    angle_tol_rad: float = math.radians(30.0)  # rad, sit/talk zone: within this of a lobe angle


DEFAULT_METRICS = MetricParams()


def in_preferred_zone(user_state: jax.Array, robot_xy: jax.Array, target_pos: jax.Array,
                      target_yaw: jax.Array, mp: MetricParams) -> jax.Array:
    """() bool: the robot is in the preferred zone of ``user_state`` (UserState int, 0..3).

    With (x, y) the robot position in the target's body frame [m] (x forward, y left), d = |(x, y)| and
    th = atan2(y, x): walking / standing - ``min_side |(x, y) - (lobe_x, +-lobe_y)| <= walk_zone_radius``;
    sitting - ``|d - sit_d| <= dist_tol`` and ``min_side |wrap(th -+ sit_theta)| <= angle_tol``; talking -
    the same with ``talk_d`` and ``talk_theta``.  Boundaries count as inside.
    """
    pose = jnp.concatenate([robot_xy, jnp.zeros((1,), robot_xy.dtype)])
    xy = body_frame_position(pose, target_pos, target_yaw)
    to_left = jnp.hypot(xy[0] - mp.walk_lobe_x_m, xy[1] - mp.walk_lobe_y_m)
    to_right = jnp.hypot(xy[0] - mp.walk_lobe_x_m, xy[1] + mp.walk_lobe_y_m)
    walk = jnp.minimum(to_left, to_right) <= mp.walk_zone_radius_m
    d = jnp.linalg.norm(xy)
    th = jnp.arctan2(xy[1], xy[0])

    def lobes(d_pref: float, theta: float) -> jax.Array:
        off = jnp.minimum(jnp.abs(wrap_angle(th - theta)), jnp.abs(wrap_angle(th + theta)))
        return (jnp.abs(d - d_pref) <= mp.dist_tol_m) & (off <= mp.angle_tol_rad)

    sit = lobes(mp.sit_d_m, mp.sit_theta_rad)
    talk = lobes(mp.talk_d_m, mp.talk_theta_rad)
    return jnp.where(user_state == UserState.SITTING, sit, jnp.where(user_state == UserState.TALKING, talk, walk))


def others_geometry(state: EnvState, robot_radius: jax.Array, person_radius: jax.Array
                    ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Robot to other people (slots 1..P-1) for one env: centre distances (P-1,) [m], clearances (P-1,) [m]
    (distance minus both radii), and the active mask (P-1,) bool (inactive slots are parked far away)."""
    d = jnp.linalg.norm(state.people.pos[1:] - state.robot.pose[:2], axis=-1)
    return d, d - robot_radius - person_radius, state.people.active[1:]


#: what a collision was with (``collision_with`` per case, :func:`attend_jax.sim.step.collision_kind`'s order)
COLLISION_KINDS = ("none", "target", "other", "static")


#: the target's scenario phases (:mod:`attend_jax.sim.scenarios` PH_*), for ``failures_by_phase``
#: plus "walk_on": walking again after a dwell
PHASES = ("walk", "turn", "dwell", "stand_up", "done", "walk_on")


def _mean_or_none(x: np.ndarray) -> float | None:
    return float(np.mean(x)) if x.size else None


#: m/s, width of the ``near`` band below the robot's top speed in ``by_target_speed`` (a report bin)
NEAR_BAND_MPS = 0.1


def _by_target_speed(flag: dict[str, np.ndarray], excess: np.ndarray) -> dict[str, Any]:
    band = NEAR_BAND_MPS
    groups = {"slower": excess <= -band, "near": (excess > -band) & (excess <= 0.0), "faster": excess > 0.0}
    out: dict[str, Any] = {"near_band_mps": float(band)}
    for name, g in groups.items():
        out[name] = {"trials": int(g.sum()), **{k: int((flag[o] & g).sum()) for k, o in
                                                (("goal", "success"), ("collision", "collision"), ("lost", "lost"))}}
    return out


def _zone_by_state(pc: dict[str, Any]) -> dict[str, float | None]:
    """Per true user state: zone steps / steps of that state (None where there were none)."""
    if "zone_steps_by_state" not in pc:
        return {}
    zone = np.asarray(pc["zone_steps_by_state"]).sum(0)
    steps = np.asarray(pc["state_steps"]).sum(0)
    return {UserState(i).name.lower(): (float(zone[i] / steps[i]) if steps[i] else None) for i in range(4)}


def summarise_protocol(per_case: dict[str, Any], dt: float) -> dict[str, Any]:
    """The report of one protocol run (host side, JSON-ready; see the module docstring for each metric).

    ``by_target_speed``: the outcomes split by the user's desired walking speed ``s`` against the robot's top
    speed ``v_max`` (``target_excess_mps`` = s - v_max): ``faster`` (s > v_max: on open ground the user walks
    away from the robot), ``near`` (v_max - :data:`NEAR_BAND_MPS` < s <= v_max) and ``slower`` (the rest).

    ``avg_duration_s``: mean duration [s] of the goal episodes (None without any); ``avg_duration_all_s``:
    over all episodes.  ``avg_reward``: mean over trials of the summed reward, total and per term.
    Pooled rates: ``intrusions_per_min`` = all intrusions / all episode minutes, ``intrusion_time_frac``,
    ``preferred_zone_frac`` = steps / all steps, ``mean_abs_jerk`` = |jerk| sums / all steps.
    ``preferred_zone_frac_by_state``: per true user state of the target (walking, standing, sitting, talking),
    the share of that state's steps with the robot in its zone (None for a state no episode reached); the
    dwell state's entry is the issue's "time in the zone during the dwell".
    """
    pc = jax.device_get(per_case)
    means = summarise(per_case)  # the learner's means: return and term/<name>
    flag = {o: np.asarray(pc[o], bool) for o in OUTCOMES}
    ended = np.asarray(pc["ended"], bool)
    length = np.asarray(pc["length"], np.int64)
    dur = length * dt
    steps = max(int(length.sum()), 1)
    minutes = max(float(dur.sum()) / 60.0, 1e-12)
    md, mc = np.asarray(pc["min_dist_m"]), np.asarray(pc["min_clearance_m"])
    fin = np.isfinite(md)
    jerk = np.asarray(pc["jerk_abs"], np.float64).sum(0) / steps
    return {
        "trials": int(length.size),
        "goal": int(flag["success"].sum()),
        "collision": int(flag["collision"].sum()),
        "lost": int(flag["lost"].sum()),
        "collision_and_lost": int((flag["collision"] & flag["lost"]).sum()),
        "time_limit": int(flag["time_limit"].sum()),
        "unfinished": int((~ended).sum()),
        "avg_duration_s": _mean_or_none(dur[flag["success"]]),
        "avg_duration_all_s": float(dur.mean()),
        "avg_reward": {"total": means["return"], **{n: means[f"term/{n}"] for n in REWARD_TERMS}},
        "min_dist_others_m": {"mean_of_episode_min": _mean_or_none(md[fin]),
                              "overall_min": float(md[fin].min()) if fin.any() else None},
        "min_clearance_others_m": {"mean_of_episode_min": _mean_or_none(mc[fin]),
                                   "overall_min": float(mc[fin].min()) if fin.any() else None},
        "intrusions_per_min": float(np.asarray(pc["intrusions"]).sum() / minutes),
        "intrusion_time_frac": float(np.asarray(pc["intrusion_steps"]).sum() / steps),
        "preferred_zone_frac": float(np.asarray(pc["zone_steps"]).sum() / steps),
        "preferred_zone_frac_by_state": _zone_by_state(pc),
        "mean_abs_jerk": {"linear_m_s3": float(jerk[0]), "angular_rad_s3": float(jerk[1])},
        "collision_with": {name: int(((np.asarray(pc["collision_with"]) == i) & flag["collision"]).sum())
                           for i, name in enumerate(COLLISION_KINDS) if name != "none"},
        "lost_target_faster_than_robot": int(np.asarray(pc["lost_outrun"], bool).sum()),
        # lost episodes whose target was inside the window at the lost step (occluded: no beam on it)
        "lost_target_in_window": int(np.asarray(pc["lost_in_window"], bool).sum()),
        "by_target_speed": _by_target_speed(flag, np.asarray(pc["target_excess_mps"])),
        "failures_by_phase": {
            o: {name: int((flag[o] & (np.asarray(pc["end_phase"]) == i)).sum()) for i, name in enumerate(PHASES)}
            for o in ("collision", "lost")},
    }
