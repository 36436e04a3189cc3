"""Frozen, typed configuration loaded from YAML.

A config file is a mapping of sections (``env``, ``sim``, ``robot``, ``lidar``, ``people``, ``scenario``,
``perception``, ``classifier``, ``obs``, ``reward``, ``train``, ``eval``, ``dwa``).  A file may start with
``base: other.yaml`` (a path relative to the file): the base is loaded first and the file's sections are
merged over it key by key, so the per-state configs are small diffs of ``configs/base.yaml``.

Validation happens on load: an unknown key, a wrong type or a value outside its allowed set raises
:class:`ConfigError` with a one-line message naming the file and the dotted key.  Floats must be written
with a decimal point (PyYAML reads ``3e-4`` as a string; write ``3.0e-4``); integers are accepted where a
float is expected because the conversion is exact.

Every field carries its unit and meaning in the comment beside it.  Derived quantities (for example the
cell size ``obs.window_m / obs.resolution``) are computed where used, never written back.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from attend_jax.agents.ddpg.config import TrainConfig
from attend_jax.classify import hmm_np
from attend_jax.config_schema import Annotated, ConfigError, Ge, Gt, Interval, build
from attend_jax.control.config import DWAConfig

__all__ = ["Config", "ConfigError", "DWAConfig", "TrainConfig", "config_to_dict", "load_config", "save_config"]


# ----------------------------------------------------------------------------------------------------------
# Sections.  Static fields (they set array shapes) are marked "static" in their comment; everything else is
# a float that ends up in a traced params pytree and may be swept or randomised.
# ----------------------------------------------------------------------------------------------------------


#: the modelling contract these defaults implement (docs/MODEL.md's title; recorded in exported policies)
MODEL_VERSION = "v2"

@dataclass(frozen=True)
class EnvConfig:
    user_state: Literal["walk", "stand", "sit", "talk", "combined"] = "walk"  # target scenario + reward set
    world: str = "configs/worlds/env1.yaml"  # training world file (relative to the repo root or absolute)
    test_world: str = "configs/worlds/env2.yaml"  # held-out world for evaluation
    dt: Annotated[float, Gt(0.0)] = 0.1  # s, control period; one env step
    time_limit_s: Annotated[float, Ge(0.0)] = 0.0  # s, truncation; 0 = the default: 90 s for walk, stand, sit and talk, 180 s combined
    lost_after_s: Annotated[float, Gt(0.0)] = 1.0  # s the target may stay unobserved before the episode ends as "lost"
    # m, side of the robot-centred square (aligned with the robot) that part of the target's disc must lie in
    # to count as observed (SPEC "Episode ends": the local-map window, 2.5 m).  An episode rule, kept apart
    # from obs.window_m (what the policy sees), so that a policy with a wider map is held to the same lost rule
    lost_window_m: float = 2.5
    max_people: Annotated[int, Ge(1)] = 12  # static: people slots including the target (slot 0) - padded and masked
    crowd_min: Annotated[int, Ge(0)] = 4  # fewest other people spawned per episode
    crowd_max: Annotated[int, Ge(0)] = 11  # most other people spawned per episode (<= max_people - 1)
    obstacle_jitter_m: float = 0.05  # m, uniform jitter of static disc and chair positions at reset
    designated_route: bool = False  # walk/stand: the target takes the world's designated route (evaluation)
    robot_start_behind_m: float = 1.0  # m, robot starts this far behind the target along its heading
    robot_start_jitter_m: float = 0.3  # m, uniform jitter of the robot start position
    max_walls: int = 16  # static: padded wall-segment slots (worlds with fewer are masked; raycast cost grows with it)
    max_discs: int = 12  # static: padded static-disc slots (pillars + chair bodies)
    max_route_points: int = 16  # static: padded waypoints per route


@dataclass(frozen=True)
class SimConfig:
    backend: Literal["kinematic", "mjx"] = "kinematic"  # static: robot physics + LIDAR backend (mjx = MuJoCo MJX)


@dataclass(frozen=True)
class RobotConfig:
    radius: Annotated[float, Gt(0.0)] = 0.30  # m, collision disc
    v_max: Annotated[float, Gt(0.0)] = 1.2  # m/s, |v| limit; v = a0 * v_max
    w_max: Annotated[float, Gt(0.0)] = 1.5707963267948966  # rad/s, |omega| limit (pi/2); omega = a1 * w_max
    # m/s^2 and rad/s^2: the robot's velocity controller limits the change of the commanded (v, omega) per
    # period to acc * dt, as the numpy runtime's safety layer does on the real robot.  0 = no limit (SPEC: the
    # command is executed as given).  Limits let a policy output a goal velocity that the robot approaches,
    # like the DWA teacher's candidates (1.5 m/s^2, 3 rad/s^2)
    acc_v_max: Annotated[float, Ge(0.0)] = 0.0
    acc_w_max: Annotated[float, Ge(0.0)] = 0.0
    # static: the robot runtime's safety layer acts on every command in the env step, as on the robot
    # (attend_jax.env.safety, a twin of attend_jax.runtime.safety): a footprint stop and braking cap from the
    # scan, then its acceleration ramp.  false (the default): the command goes to the robot as above
    safety_layer: bool = False
    safety_margin_m: Annotated[float, Ge(0.0)] = 0.10  # m, added to the radius for the stop zone (SafetyParams.margin)
    # m/s^2 and rad/s^2, the safety layer's ramp where acc_v_max / acc_w_max are 0 (the runtime's defaults)
    safety_acc_v_max: Annotated[float, Gt(0.0)] = 1.0
    safety_acc_w_max: Annotated[float, Gt(0.0)] = 3.141592653589793


@dataclass(frozen=True)
class LidarConfig:
    n_beams: Annotated[int, Ge(8)] = 720  # static: beams over 360 deg (0.5 deg); beam k at yaw + 2*pi*k/n_beams
    min_range: Annotated[float, Ge(0.0)] = 0.05  # m, ranges are clipped to [min_range, max_range]
    max_range: Annotated[float, Gt(0.0)] = 20.0  # m
    noise_std: Annotated[float, Ge(0.0)] = 0.01  # m, Gaussian range noise (used when noise is true)
    noise: bool = True  # add range noise


@dataclass(frozen=True)
class PeopleConfig:
    radius: Annotated[float, Gt(0.0)] = 0.25  # m, person disc
    tau: Annotated[float, Gt(0.0)] = 0.5  # s, relaxation time of the driving term
    v0: float = 2.1  # m^2/s^2, person-person repulsive potential strength V0
    sigma: float = 0.3  # m, person-person potential range
    u0: float = 10.0  # m^2/s^2, obstacle potential strength U0
    r_obs: float = 0.2  # m, obstacle potential range R
    fov_deg: float = 200.0  # deg, field of view; forces from outside are weighted by fov_weight
    fov_weight: float = 0.5  # weight of forces from behind
    speed_mean: float = 1.34  # m/s, crowd desired speed ~ N(mean, std) clipped to [min, max]
    speed_std: float = 0.26  # m/s
    speed_min: float = 0.6  # m/s
    speed_max: float = 1.8  # m/s
    vmax_factor: float = 1.3  # a person's speed limit = vmax_factor * desired speed
    target_speed_mean: float = 1.0  # m/s, the elderly target's desired speed ~ N(mean, std) ...
    target_speed_std: float = 0.15  # m/s
    # m/s, ... clipped to [target_speed_min, target_speed_max] (docs/MODEL.md: [0.5, 1.1], below the robot's
    # v_max of 1.2 m/s, so the robot can always keep up on open ground); null max = the crowd's speed_max
    target_speed_min: float = 0.5
    target_speed_max: float | None = 1.1
    # how the target's desired speed is drawn: "normal" (the model's N(mean, std), clipped as above) or
    # "uniform" on [target_speed_min, target_speed_max] (the fast-user stress list: 1.1-1.5 m/s)
    target_speed_dist: Literal["normal", "uniform"] = "normal"
    height_mean: float = 1.65  # m, standing height ~ N(mean, std)
    height_std: float = 0.07  # m
    seated_height_mean: float = 0.80  # m, detector height of a seated person
    seated_height_std: float = 0.08  # m
    repelled_by_robot: bool = True  # the robot repels people like a person does
    # the target (the user, who walks *with* its attendant) feels that force too; off by default: at the
    # companion distance (0.7 m) Helbing's repulsion pushes the user about 0.7 m/s^2 sideways, and a robot
    # catching up from behind shoved the target off its route (measured: erratic turns, most of the
    # geometric attendant's collisions were with the target), which no real walking pair does
    target_repelled_by_robot: bool = False
    frac_standing: float = 0.2  # fraction of the crowd that stands still
    frac_talking: float = 0.3  # fraction of the crowd in talking groups of 2-3
    waypoint_tol_m: float = 0.4  # m, a waypoint counts as reached within this distance
    # m/s, fastest a walking person (the target included) may move AGAINST its desired direction; the excess
    # backward component of the social-force velocity is removed, so a person who meets a walker head on
    # stops and sidesteps instead of walking backwards.  null (the default) = no cap: the plain Helbing-Molnar
    # model, in which walkers coming through a gap push others back at up to 1.5 m/s.  Static: a cap adds the
    # clamp to the compiled step, and without one the step is the uncapped program unchanged
    backward_max_mps: float | None = None
    # m/s, the same cap for the target alone (the lower of the two applies to it).  Default 0: the social force
    # never moves the user backwards along its own heading (a crowded person stops or steps aside; it is not
    # shoved back into its attendant), while the crowd keeps its plain dynamics.  null = no cap
    target_backward_max_mps: float | None = 0.0
    # static: how the social force's potential gradients are computed (the same model either way).
    # "autodiff": jax.grad of the potentials, the form every published number was measured with; "closed_form":
    # the gradients written out on separate x / y arrays, ~4x faster alone and ~10 % on the 4096-env LDM step
    # on CPU, equal to float32 rounding (not bit for bit, so the episodes of a case list drift at float level)
    social_force: Literal["autodiff", "closed_form"] = "autodiff"

    @property
    def target_speed_upper_mps(self) -> float:
        """m/s, the upper clip of the target's desired speed: ``target_speed_max``, else the crowd's ``speed_max``."""
        return self.speed_max if self.target_speed_max is None else self.target_speed_max


@dataclass(frozen=True)
class ScenarioConfig:
    stand_min_s: float = 5.0  # s, standing dwell ~ U(min, max)
    stand_max_s: float = 20.0
    sit_min_s: float = 10.0  # s, sitting dwell
    sit_max_s: float = 30.0
    talk_min_s: float = 10.0  # s, talking dwell
    talk_max_s: float = 30.0
    talk_dist_min_m: float = 0.8  # m, partner distance while talking
    talk_dist_max_m: float = 1.5
    walk_on_s: float = 3.0  # s the target walks on after a dwell before "goal"
    sit_turn_s: float = 1.5  # s to turn to the chair's facing before sitting
    sit_down_s: float = 1.0  # s for the height to drop from standing to seated
    seat_arrive_m: float = 0.9  # m, the target reaches a seat within this (the chair body repels walkers)
    # m, the target reaches its talk point within this: tighter than waypoint_tol_m, so that the pair stands
    # near the drawn talk distance (a 0.4 m tolerance let them stop up to 1.9 m + the slide apart)
    talk_arrive_m: float = 0.2


@dataclass(frozen=True)
class PerceptionConfig:
    enabled: bool = True  # False = the detector reports ground truth
    pos_std: Annotated[float, Ge(0.0)] = 0.05  # m
    vel_alpha: Annotated[float, Interval(gt=0.0, le=1.0)] = 0.5  # exponential smoothing factor of the finite-difference velocity (1 = raw)
    height_std: Annotated[float, Ge(0.0)] = 0.04  # m
    yaw_std_deg: Annotated[float, Ge(0.0)] = 15.0  # deg, body-orientation noise
    # static: how the tracker estimates velocity.  "ema" (the SPEC's): exponential smoothing (vel_alpha) of
    # the finite differences of the reported positions.  "kalman": a constant-velocity Kalman filter per
    # person and axis (white-noise acceleration accel_std, measurement noise pos_std), as a people tracker
    # on the robot would run; positions are still reported raw (sigma pos_std).  configs/combined.yaml (the
    # adaptive run, whose classifier reads these velocities) sets kalman with accel_std 0.3: with the EMA a
    # standing user reads as walking on ~94 % of steps (docs/MODEL.md "The adaptive run")
    tracker: Literal["ema", "kalman"] = "ema"
    # m/s^2, kalman: std of the white-noise acceleration of a walker.  Per axis a still person's velocity noise
    # is 0.088 / 0.052 / 0.036 / 0.026 m/s at 1.0 / 0.5 / 0.3 / 0.2, a stop reads below 0.1 m/s after
    # 0.6 / 0.8 / 1.1 / 1.3 s (at pos_std 0.05 m, dt 0.1 s)
    accel_std: float = 1.0
    init_vel_std: float = 1.0  # m/s, kalman: velocity std of a new track (which starts at velocity 0)


@dataclass(frozen=True)
class ClassifierConfig:
    """The robot's user-state classifier as the adaptive run (attend_jax.eval.adaptive) and the numpy runtime
    (attend_jax.runtime.RuntimeConfig, whose defaults are these) run it: the paper's cascade on the tracks of
    the target, smoothed by the HMM forward filter of attend_jax.classify.hmm_np.  Not an episode field (the
    classifier picks the policy; it does not change the cases)."""

    temporal: bool = True  # smooth the cascade's three test bits with the HMM forward filter (else the raw cascade)
    # probability per 0.1 s step that the filter's hidden state moves (to each other state: a third of it);
    # rescaled for other periods.  0.05 (docs/CLASSIFIER.md's sweep) keeps a state ~2 s on average
    switch_prob: Annotated[float, Interval(gt=0.0, lt=1.0)] = hmm_np.DEFAULT_SWITCH_PROB
    # the filter's emission table P(test bit | state): "sim" (fitted on the simulator's detector with the Kalman
    # tracker of configs/combined.yaml, on tuning cases >= 10,000 of env2: attend_jax.classify.hmm_np.SIM_P_BITS)
    # or "dataset" (the Table I dataset's detector: hmm_np.DEFAULT_P_BITS)
    emission: Literal["sim", "dataset"] = hmm_np.RUNTIME_EMISSION


@dataclass(frozen=True)
class ObsConfig:
    kind: Literal["ldm", "lm", "lid", "oi"] = "ldm"  # state representation (paper Sec. V-A)
    # static: N cells per side of the local map.  20 .. 200: at 2.5 m a cell is then at most 12.5 cm, half a
    # person's radius, so a person disc covers cells across its width (docs/MODEL.md: N in 25, 38, 50, 75, 100)
    resolution: Annotated[int, Interval(ge=20, le=200)] = 50
    window_m: Annotated[float, Gt(0.0)] = 2.5  # m, side of the robot-centred square window
    t_pred_s: Annotated[float, Ge(0.0)] = 1.0  # s, persons' predicted regions are swept over this horizon
    k_others: Annotated[int, Ge(0)] = 5  # static: nearest other persons in the LID vector
    oi_width: Annotated[int, Ge(8)] = 360  # static: azimuth columns of the panoramic image
    oi_height: Annotated[int, Ge(4)] = 32  # static: rows of the panoramic image
    oi_camera_height_m: float = 1.0  # m, virtual camera height for OI
    oi_vfov_deg: float = 60.0  # deg, vertical field of view of the OI camera
    # static: LDM / LM get a 4th channel, the robot's own motion: the path that its front point (robot.radius
    # ahead of its centre) would trace over t_pred_s at the current command (v, omega), drawn ego_mark_m wide
    # on each side and distance-transformed like the other channels.  The paper's maps show where the people
    # will be but not how the robot itself moves, so a memoryless policy cannot know its own velocity
    ego_motion: bool = False
    ego_mark_m: float = 0.1  # m, half-width of the ego-motion trace
    ego_segments: int = 5  # static: straight pieces approximating the trace's arc
    # static, LDM only: one more channel, the user's route ahead: the distance from each cell to the path from
    # the detected user through its remaining waypoints (its plan, as a robot told the user's route would
    # know it), cut route_hint_m along the path, over window_m and capped at sqrt(2) like the LDM channels
    # (attend_jax.obs.maps.route_field).  Analytic, so the route beyond the window still shapes the field inside
    # it.  Privileged beyond the paper, whose robot does not know where its user walks
    route_hint: bool = False
    route_hint_m: float = 3.0  # static: m, path length of the route drawn, from the user on
    # static: who computes the exact distance transform of LDM and marks the LIDAR cells of LDM / LM (the
    # same float32 bits either way, tests/obs/test_edt_ffi.py; attend_jax/obs/edt.py): "auto" = the native
    # XLA FFI kernel when its library is built and loads and the program runs on CPU, else pure JAX; "jax" =
    # always pure JAX (any backend); "ffi" = always the native kernel, an error naming the problem when it
    # is not available
    edt: Literal["auto", "jax", "ffi"] = "auto"


@dataclass(frozen=True)
class RewardConfig:
    w_position: float = 1.0  # weight of the relative-position term, eqs. (5)-(7)
    w_trans_acc: float = 1.0  # weight of eq. (1)
    w_rot_acc: float = 1.0  # weight of eq. (2)
    w_heading: float = 1.0  # weight of eqs. (3)/(4)
    w_episode_end: float = 1.0  # weight of the end-of-episode term
    acc_t_thresh: float = 0.3  # m/s^2, eq. (1)
    acc_r_thresh: float = 0.5235987755982988  # rad/s^2, eq. (2): pi/6
    end_penalty: float = -10.0  # reward per end event: collision and lost in one step give twice this
    far_m: float = 1.0  # m, eq. (5) switches to 1 - d beyond this distance
    d_sit: float = 1.3  # m, eq. (6)
    d_talk: float = 1.0  # m, eq. (7)
    s_d: float = 16.0  # 1/m^2, eqs. (6)-(7)
    s_th: float = 8.0  # 1/rad^2, eqs. (6)-(7)
    companion_prior: str = ""  # file with fitted distrib(x, y) lobes; "" = the spec's default lobes
    # static: score every step with the reward set of the target's TRUE state at that step (as the combined
    # scenario always does) instead of the scenario's set.  The sit / talk scenarios start with the user
    # walking to the chair / partner; with false (the default) that walk is scored by eqs. (6) / (7)
    by_true_state: bool = False


@dataclass(frozen=True)
class EvalConfig:
    trials: Annotated[int, Ge(1)] = 500  # cases of the evaluation protocol (case i = seed i), kept for reporting only
    every_steps: Annotated[int, Ge(0)] = 200_000  # env steps between evaluations during training
    train_trials: Annotated[int, Ge(0)] = 64  # cases evaluated during training (and by DAgger's best-iteration selection)
    # first seed of the in-training evaluation cases, on the test world's designated route like the protocol:
    # seeds first_case .. first_case + train_trials - 1.  At least 10,000, so that training curves, checkpoint
    # selection and tuning never see the protocol's cases 0-499 (a config error otherwise)
    first_case: Annotated[int, Ge(10_000)] = 10_000




@dataclass(frozen=True)
class Config:
    env: EnvConfig = field(default_factory=EnvConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    people: PeopleConfig = field(default_factory=PeopleConfig)
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    classifier: ClassifierConfig = field(default_factory=ClassifierConfig)
    obs: ObsConfig = field(default_factory=ObsConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    dwa: DWAConfig = field(default_factory=DWAConfig)


# ----------------------------------------------------------------------------------------------------------
# Loading and validation.
# ----------------------------------------------------------------------------------------------------------


def _deep_merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def _read_yaml(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    if path.resolve() in seen:
        raise ConfigError(f"{path}: 'base' chain loops back to itself")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}: not valid YAML{at}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping of sections")
    base = data.pop("base", None)
    if base is not None:
        if not isinstance(base, str):
            raise ConfigError(f"{path}: base: expected a file name, got {base!r}")
        parent = _read_yaml((path.parent / base), seen + (path.resolve(),))
        data = _deep_merge(parent, data)
    return data


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse ``section.key=value`` (the value is read as YAML, so ``1.0e-3``, ``true``, ``[1, 2]`` work)."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected section.key=value")
    key, raw = text.split("=", 1)
    parts = [p for p in key.strip().split(".") if p]
    if len(parts) < 2:
        raise ConfigError(f"--set {text!r}: key must be section.key")
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        raise ConfigError(f"--set {text!r}: value is not valid YAML") from None
    return parts, value


def load_config(path: str | Path | None = None, overrides: typing.Sequence[str] = ()) -> Config:
    """Load a config file (or the defaults when ``path`` is None) and apply ``section.key=value`` overrides."""
    data: dict = {}
    label = "defaults"
    if path is not None:
        from attend_jax.paths import resolve_config

        data = _read_yaml(resolve_config(path))
        label = str(path)
    for text in overrides:
        parts, value = parse_override(text)
        node = data
        for part in parts[:-1]:
            nxt = node.get(part)
            if not isinstance(nxt, dict):
                nxt = {}
                node[part] = nxt
            node = nxt
        node[parts[-1]] = value
    return build(Config, data, f"{label}:")


def config_to_dict(cfg: Any) -> dict:
    """Plain nested dict of a config (for saving beside checkpoints and logs)."""
    return dataclasses.asdict(cfg)


def save_config(cfg: Config, path: str | Path) -> None:
    Path(path).write_text(yaml.safe_dump(config_to_dict(cfg), sort_keys=False))
