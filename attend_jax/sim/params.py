"""Static env configuration (sets shapes, hashable) and the traced scalar params of the simulator.

``EnvStatic`` holds what changes array shapes or Python control flow; it is a frozen dataclass so it can be
a ``jax.jit`` static argument.  ``SimParams`` holds the floats you may sweep or randomise per env (vmap
over it): speeds, dwell times, noise levels.  Units are in the comments; defaults come from the config.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from attend_jax.config import Config

#: default time limits per scenario [s] (docs/MODEL.md "Episode ends"), used when env.time_limit_s is 0: the
#: combined scenario's three dwells and whole route do not fit into 90 s
DEFAULT_TIME_LIMIT_S = {"walk": 90.0, "stand": 90.0, "sit": 90.0, "talk": 90.0, "combined": 180.0}


@dataclass(frozen=True)
class EnvStatic:
    scenario: str  # walk | stand | sit | talk | combined
    max_people: int  # P, slot 0 the target
    n_beams: int  # LIDAR beams over 360 deg
    lidar_noise: bool  # add Gaussian range noise
    repelled_by_robot: bool  # people feel the robot's social force
    target_repelled_by_robot: bool  # ... and the target (slot 0) too
    perception: bool  # detector noise on (False = ground truth)
    obs_kind: str  # ldm | lm | lid | oi
    resolution: int  # N of the local maps
    k_others: int  # nearest others in LID
    oi_height: int
    oi_width: int
    plan_len: int  # Mt, padded target plan length (route + two detours of two points)
    ego_motion: bool = False  # obs.ego_motion: LDM / LM carry the robot's own-motion channel
    ego_mark_m: float = 0.1  # m, obs.ego_mark_m
    ego_segments: int = 5  # obs.ego_segments
    route_hint: bool = False  # obs.route_hint: LDM carries the user's-route channel (after the ego channel)
    route_hint_m: float = 3.0  # m, obs.route_hint_m
    #: robot physics + LIDAR backend (``sim.backend``): "kinematic" = exact unicycle, disc-overlap collision and
    #: the analytic raycast; "mjx" = MuJoCo MJX rigid body, contacts and ``mjx.ray`` (the compiled model is not
    #: part of this hashable record: :class:`attend_jax.env.env.AttendEnv` holds it and passes it to the sim).
    backend: str = "kinematic"
    reward_by_state: bool = False  # reward.by_true_state: the reward set follows the target's true state
    backward_max_mps: float | None = None  # m/s, people.backward_max_mps (None = no cap)
    target_backward_max_mps: float | None = None  # m/s, people.target_backward_max_mps (None = no cap)
    #: lanes of a replayed real crowd (attend_jax.sim.replay.attach; 0 = the simulated crowd, the default program)
    replay_lanes: int = 0
    replay_start_candidates: int = 16  # start times drawn per case of a replay (ReplayConfig.start_candidates)
    edt: str = "auto"  # obs.edt: the maps' EDT implementation, auto | jax | ffi (attend_jax.obs.edt)
    social_force: str = "autodiff"  # people.social_force: autodiff | closed_form (attend_jax.sim.social_force)

    @classmethod
    def from_config(cls, cfg: Config) -> EnvStatic:
        return cls(
            scenario=cfg.env.user_state, max_people=cfg.env.max_people, n_beams=cfg.lidar.n_beams,
            lidar_noise=cfg.lidar.noise, repelled_by_robot=cfg.people.repelled_by_robot,
            target_repelled_by_robot=cfg.people.target_repelled_by_robot,
            perception=cfg.perception.enabled, obs_kind=cfg.obs.kind, resolution=cfg.obs.resolution,
            k_others=cfg.obs.k_others, oi_height=cfg.obs.oi_height, oi_width=cfg.obs.oi_width,
            plan_len=cfg.env.max_route_points + 4, backend=cfg.sim.backend, ego_motion=cfg.obs.ego_motion,
            ego_mark_m=cfg.obs.ego_mark_m, ego_segments=cfg.obs.ego_segments, route_hint=cfg.obs.route_hint,
            route_hint_m=cfg.obs.route_hint_m, edt=cfg.obs.edt,
            reward_by_state=cfg.reward.by_true_state, backward_max_mps=cfg.people.backward_max_mps,
            target_backward_max_mps=cfg.people.target_backward_max_mps, social_force=cfg.people.social_force,
        )


@struct.dataclass
class SimParams:
    dt: jax.Array  # s
    time_limit_s: jax.Array  # s, truncation
    lost_after_s: jax.Array  # s
    crowd_min: jax.Array  # int32 fewest other people
    crowd_max: jax.Array  # int32 most other people
    obstacle_jitter_m: jax.Array  # m
    designated_route: jax.Array  # bool, walk/stand targets take the world's designated route forward
    robot_start_behind_m: jax.Array  # m
    robot_start_jitter_m: jax.Array  # m
    lidar_min_range: jax.Array  # m
    lidar_max_range: jax.Array  # m
    lidar_noise_std: jax.Array  # m
    person_radius: jax.Array  # m
    speed_mean: jax.Array  # m/s crowd desired speed
    speed_std: jax.Array
    speed_min: jax.Array
    speed_max: jax.Array
    vmax_factor: jax.Array
    target_speed_mean: jax.Array  # m/s
    target_speed_std: jax.Array
    target_speed_min: jax.Array  # m/s, clip of the target's desired speed
    target_speed_max: jax.Array  # m/s
    target_speed_uniform: jax.Array  # bool, draw the target's speed uniformly on [min, max] instead of N(mean, std)
    height_mean: jax.Array  # m
    height_std: jax.Array
    seated_height_mean: jax.Array  # m
    seated_height_std: jax.Array
    frac_standing: jax.Array
    frac_talking: jax.Array
    waypoint_tol_m: jax.Array  # m
    seat_arrive_m: jax.Array  # m
    talk_arrive_m: jax.Array  # m
    stand_min_s: jax.Array  # s
    stand_max_s: jax.Array
    sit_min_s: jax.Array
    sit_max_s: jax.Array
    talk_min_s: jax.Array
    talk_max_s: jax.Array
    talk_dist_min_m: jax.Array  # m
    talk_dist_max_m: jax.Array
    walk_on_s: jax.Array  # s
    sit_turn_s: jax.Array  # s
    sit_down_s: jax.Array  # s
    window_m: jax.Array  # m, local-map side (obs.window_m)
    lost_window_m: jax.Array  # m, side of the square of the "observed" test of the lost event (env.lost_window_m)
    t_pred_s: jax.Array  # s
    oi_camera_height_m: jax.Array  # m
    oi_vfov_deg: jax.Array  # deg

    @classmethod
    def from_config(cls, cfg: Config) -> SimParams:
        f, i = jnp.float32, jnp.int32
        e, p, s, lid = cfg.env, cfg.people, cfg.scenario, cfg.lidar
        tl = e.time_limit_s if e.time_limit_s > 0 else DEFAULT_TIME_LIMIT_S[e.user_state]
        return cls(
            dt=f(e.dt), time_limit_s=f(tl), lost_after_s=f(e.lost_after_s), crowd_min=i(e.crowd_min),
            crowd_max=i(e.crowd_max), obstacle_jitter_m=f(e.obstacle_jitter_m), lost_window_m=f(e.lost_window_m),
            designated_route=jnp.bool_(e.designated_route), robot_start_behind_m=f(e.robot_start_behind_m), robot_start_jitter_m=f(e.robot_start_jitter_m),
            lidar_min_range=f(lid.min_range), lidar_max_range=f(lid.max_range), lidar_noise_std=f(lid.noise_std),
            person_radius=f(p.radius), speed_mean=f(p.speed_mean), speed_std=f(p.speed_std),
            speed_min=f(p.speed_min), speed_max=f(p.speed_max), vmax_factor=f(p.vmax_factor),
            target_speed_mean=f(p.target_speed_mean), target_speed_std=f(p.target_speed_std),
            target_speed_min=f(p.target_speed_min),
            target_speed_max=f(p.target_speed_upper_mps), target_speed_uniform=jnp.bool_(p.target_speed_dist == "uniform"),
            height_mean=f(p.height_mean), height_std=f(p.height_std),
            seated_height_mean=f(p.seated_height_mean), seated_height_std=f(p.seated_height_std),
            frac_standing=f(p.frac_standing), frac_talking=f(p.frac_talking), waypoint_tol_m=f(p.waypoint_tol_m),
            seat_arrive_m=f(s.seat_arrive_m), talk_arrive_m=f(s.talk_arrive_m),
            stand_min_s=f(s.stand_min_s), stand_max_s=f(s.stand_max_s), sit_min_s=f(s.sit_min_s),
            sit_max_s=f(s.sit_max_s), talk_min_s=f(s.talk_min_s), talk_max_s=f(s.talk_max_s),
            talk_dist_min_m=f(s.talk_dist_min_m), talk_dist_max_m=f(s.talk_dist_max_m), walk_on_s=f(s.walk_on_s),
            sit_turn_s=f(s.sit_turn_s), sit_down_s=f(s.sit_down_s), window_m=f(cfg.obs.window_m),
            t_pred_s=f(cfg.obs.t_pred_s), oi_camera_height_m=f(cfg.obs.oi_camera_height_m),
            oi_vfov_deg=f(cfg.obs.oi_vfov_deg),
        )


def check_config(cfg: Config) -> None:
    """Cross-field checks that a single field's type cannot express.  Raises ConfigError naming the key."""
    from attend_jax.config import ConfigError

    e = cfg.env
    if e.max_people < 2:
        raise ConfigError(f"env.max_people: needs at least 2 slots (target + partner), got {e.max_people}")
    if not 0 <= e.crowd_min <= e.crowd_max <= e.max_people - 1:
        raise ConfigError(f"env.crowd_min/crowd_max: need 0 <= crowd_min <= crowd_max <= max_people - 1 "
                          f"= {e.max_people - 1}, got {e.crowd_min}, {e.crowd_max}")
    if e.dt <= 0:
        raise ConfigError(f"env.dt: must be > 0 s, got {e.dt}")
    if cfg.lidar.n_beams < 8:
        raise ConfigError(f"lidar.n_beams: must be >= 8, got {cfg.lidar.n_beams}")
    if not 0 < cfg.lidar.min_range < cfg.lidar.max_range:
        raise ConfigError("lidar.min_range/max_range: need 0 < min_range < max_range")
    for key in ("acc_v_max", "acc_w_max"):
        if getattr(cfg.robot, key) < 0.0:
            raise ConfigError(f"robot.{key}: must be >= 0 (0 = no limit), got {getattr(cfg.robot, key)}")
    if cfg.obs.resolution < 4:
        raise ConfigError(f"obs.resolution: must be >= 4 cells, got {cfg.obs.resolution}")
    for key in ("backward_max_mps", "target_backward_max_mps"):
        if getattr(cfg.people, key) is not None and getattr(cfg.people, key) < 0.0:
            raise ConfigError(f"people.{key}: must be >= 0 m/s, got {getattr(cfg.people, key)}")
    t_max = cfg.people.target_speed_upper_mps
    if not 0.0 < cfg.people.target_speed_min <= t_max:
        raise ConfigError(f"people.target_speed_min/target_speed_max: need 0 < min <= max m/s, got "
                          f"{cfg.people.target_speed_min} and {t_max}")
    if cfg.people.frac_standing + cfg.people.frac_talking > 1.0:
        raise ConfigError("people.frac_standing + people.frac_talking: must not exceed 1")
    for lo, hi in (("stand_min_s", "stand_max_s"), ("sit_min_s", "sit_max_s"), ("talk_min_s", "talk_max_s"),
                   ("talk_dist_min_m", "talk_dist_max_m")):
        if getattr(cfg.scenario, lo) > getattr(cfg.scenario, hi):
            raise ConfigError(f"scenario.{lo}: must not exceed scenario.{hi}")
    if cfg.robot.v_max <= 0 or cfg.robot.w_max <= 0:
        raise ConfigError("robot.v_max/w_max: must be > 0")
    if cfg.obs.window_m <= 0:
        raise ConfigError(f"obs.window_m: must be > 0 m, got {cfg.obs.window_m}")
    if cfg.obs.route_hint and cfg.obs.kind != "ldm":
        raise ConfigError(f"obs.route_hint: needs obs.kind=ldm (the route is a distance channel), got {cfg.obs.kind}")
    if cfg.obs.route_hint_m <= 0:
        raise ConfigError(f"obs.route_hint_m: must be > 0 m, got {cfg.obs.route_hint_m}")
    if cfg.env.lost_window_m <= 0:
        raise ConfigError(f"env.lost_window_m: must be > 0 m, got {cfg.env.lost_window_m}")
    d = cfg.dwa
    for key in ("n_v", "n_w"):
        if getattr(d, key) < 2:
            raise ConfigError(f"dwa.{key}: needs at least 2 candidates (a grid from the lowest to the highest), "
                              f"got {getattr(d, key)}")
    for key, lowest in (("horizon_steps", 1), ("lead_steps", 0)):
        if getattr(d, key) < lowest:
            raise ConfigError(f"dwa.{key}: must be >= {lowest} periods, got {getattr(d, key)}")
    for key in ("acc_v", "acc_w"):
        if getattr(d, key) <= 0.0:
            raise ConfigError(f"dwa.{key}: must be > 0, got {getattr(d, key)}")
    if not -cfg.robot.v_max <= d.v_min < cfg.robot.v_max:
        raise ConfigError(f"dwa.v_min: must lie in [-robot.v_max, robot.v_max) = [{-cfg.robot.v_max}, "
                          f"{cfg.robot.v_max}) m/s, got {d.v_min}")
    for key in ("w_pos", "w_heading", "w_clear", "w_collide", "w_visible", "w_acc", "margin_m", "target_margin_m",
                "walk_side_m", "lead_s", "moving_mps", "spot_clear_m", "behind_m", "side_tie_m",
                "walk_on_sweep_deg", "walk_on_sweep_max_deg", "stand_behind_m", "stand_side_m",
                "orbit_lead_deg"):
        if getattr(d, key) < 0.0:
            raise ConfigError(f"dwa.{key}: must be >= 0, got {getattr(d, key)}")
