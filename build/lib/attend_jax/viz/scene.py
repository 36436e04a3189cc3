"""The figures' scene: a real env state with the robot and the people placed by hand, and its observations.

One hand-placed scene like the paper's Fig. 5 (:data:`FIG5_SCENE`: the robot in env1's east corridor near
its right-hand wall, the target ~1 m ahead-left walking the same way, three other people nearby, two of
them walking toward the robot) is built from a real reset of the env, then every person and the robot is
placed with ``state.replace``, and the scan, the detector and the observations are computed by the env's
own code (:func:`attend_jax.sim.step.sense`, :meth:`attend_jax.env.env.AttendEnv.observe`).  Perception and LIDAR
noise are switched off (:data:`FIGURE_OVERRIDES`) so the pictures show the ground truth.  The pictures
themselves are drawn by :mod:`attend_jax.viz.figures`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from attend_jax.config import Config, load_config
from attend_jax.env.env import AttendEnv, EnvParams, make_env
from attend_jax.paths import resolve_path
from attend_jax.sensing.perception import init_tracks
from attend_jax.sim import people as crowd
from attend_jax.sim.step import Sensing, sense
from attend_jax.sim.types import EnvState, RobotState
from attend_jax.user_state import UserState

#: config overrides of every figure: ground-truth detections and noise-free ranges (the paper's figures
#: illustrate the representation, not the sensor noise)
FIGURE_OVERRIDES: tuple[str, ...] = ("perception.enabled=false", "lidar.noise=false")


@dataclasses.dataclass(frozen=True)
class Person:
    """One person placed in the world frame."""

    x: float  # m
    y: float  # m
    yaw_deg: float  # deg, body orientation and walking direction (CCW from +x)
    speed: float  # m/s along yaw_deg; 0 = standing
    height: float = 1.65  # m, detector height (the panoramic image paints people up to it)


@dataclasses.dataclass(frozen=True)
class SceneSpec:
    """Robot and people of a figure scene (world frame of the config's world)."""

    robot: tuple[float, float, float]  # x [m], y [m], yaw [deg]
    target: Person
    others: tuple[Person, ...]


#: the Fig. 5-like scene in env1's east corridor (walls at y = 8.5 and 11.5 m, x = 14..24.5 m): the robot
#: 0.9 m from the right-hand wall facing +x, the target 1.0 m away at 37 deg ahead-left walking +x at
#: 1 m/s, two people walking toward the robot (one ahead-right, one ahead-left beyond the target) and one
#: standing behind-left.  Robot-frame positions: target (0.8, 0.6), others (1.8, -0.3), (2.2, 0.8),
#: (-1.1, 1.1) m.
FIG5_SCENE = SceneSpec(
    robot=(18.0, 9.4, 0.0),
    target=Person(18.8, 10.0, 0.0, 1.0, 1.55),
    others=(
        Person(19.8, 9.1, 180.0, 1.1, 1.72),
        Person(20.2, 10.2, 185.0, 1.0, 1.66),
        Person(16.9, 10.5, 90.0, 0.0, 1.60),
    ),
)


@dataclasses.dataclass
class Scene:
    """A placed scene: the env (any ``obs.kind``; see :func:`observe`), its params, state and sensing."""

    cfg: Config
    env: AttendEnv
    params: EnvParams
    state: EnvState  # unbatched
    sensing: Sensing  # what the robot senses at ``state`` (ground truth with FIGURE_OVERRIDES)


def blank_state(env: AttendEnv, params: EnvParams) -> EnvState:
    """An :class:`EnvState` of the env's structure with every array zero (the PRNG key from seed 0).

    A cheap stand-in for a reset's state when every field a figure reads is then set by :func:`place`
    (robot, people, tracks, discs, scan, the target's user state): a reset compiles for ~17 s on two
    loaded cores, this traces for ~2 s.  Used by the smoke test; the figures use a real reset.
    """
    shapes = jax.eval_shape(env.reset, jax.random.key(0), params)[1]

    def zero(s: jax.ShapeDtypeStruct) -> jax.Array:
        if jax.dtypes.issubdtype(s.dtype, jax.dtypes.prng_key):
            return jax.random.key(0)
        return jnp.zeros(s.shape, s.dtype)

    return jax.tree.map(zero, shapes)


def place(
    state: EnvState, spec: SceneSpec, env: AttendEnv, params: EnvParams, seed: int = 0
) -> tuple[EnvState, Sensing]:
    """Put the robot and the people of ``spec`` into ``state`` and sense from the robot's pose.

    Slot 0 is the target (mode ``MODE_TARGET``, user state WALKING); ``spec.others`` fill slots 1.. as
    walkers (speed > 0) or standing people; remaining slots are deactivated and parked like the env parks
    them (``people.PARK``).  The static discs are the world's own (no reset jitter), so the picture of the
    world (:func:`attend_jax.viz.render.draw_world`) and the scan agree.  The tracker starts empty; with
    ``perception.enabled=false`` the detector then reports the true positions and velocities.

    Returns:
      (state, sensing): ``state.ranges`` / ``state.hit`` hold the new scan.

    Raises:
      ValueError: more people than ``env.max_people`` slots.
    """
    n_slots = env.static.max_people
    people = (spec.target, *spec.others)
    if len(people) > n_slots:
        raise ValueError(f"scene: {len(people)} people but env.max_people is {n_slots}")
    slot = np.arange(n_slots)
    pos = np.stack([crowd.PARK + 3.0 * slot, crowd.PARK + 3.0 * slot], -1).astype(np.float32)
    vel = np.zeros((n_slots, 2), np.float32)
    yaw = np.zeros(n_slots, np.float32)
    height = np.full(n_slots, 1.65, np.float32)
    speed = np.full(n_slots, 1.0, np.float32)
    active = np.zeros(n_slots, bool)
    mode = np.full(n_slots, crowd.MODE_STAND, np.int32)
    for i, p in enumerate(people):
        a = math.radians(p.yaw_deg)
        pos[i] = (p.x, p.y)
        vel[i] = (p.speed * math.cos(a), p.speed * math.sin(a))
        yaw[i] = math.atan2(math.sin(a), math.cos(a))
        height[i] = p.height
        speed[i] = max(p.speed, 0.3)  # desired speed of a standing person: unused, kept positive
        active[i] = True
        mode[i] = crowd.MODE_TARGET if i == 0 else (crowd.MODE_WALK if p.speed > 0 else crowd.MODE_STAND)
    ppl = state.people.replace(
        pos=jnp.asarray(pos),
        vel=jnp.asarray(vel),
        yaw=jnp.asarray(yaw),
        height=jnp.asarray(height),
        stand_height=jnp.asarray(height),
        desired_speed=jnp.asarray(speed),
        active=jnp.asarray(active),
        mode=jnp.asarray(mode),
        face_yaw=jnp.asarray(yaw),
    )
    rx, ry, ryaw = spec.robot
    pose = jnp.asarray(
        [rx, ry, math.atan2(math.sin(math.radians(ryaw)), math.cos(math.radians(ryaw)))], jnp.float32
    )
    discs = params.physics.world.discs
    # one jitted program: eager, every primitive of the raycast compiles on its own (~20 s vs ~3 s)
    sense_jit = jax.jit(sense, static_argnums=6)
    sensing, tracks = sense_jit(
        jax.random.key(seed), pose, ppl, discs, init_tracks(n_slots), params.physics, env.static
    )
    zero2 = jnp.zeros(2, jnp.float32)
    state = state.replace(
        robot=RobotState(pose=pose, cmd=zero2, prev_cmd=zero2),
        people=ppl,
        tracks=tracks,
        discs=discs,
        target=state.target.replace(user_state=jnp.int32(UserState.WALKING)),
        ranges=sensing.ranges,
        hit=sensing.hit,
        unseen_t=jnp.float32(0.0),
    )
    return state, sensing


def build_scene(
    config: str | Path = "configs/walk.yaml",
    overrides: Sequence[str] = (),
    spec: SceneSpec = FIG5_SCENE,
    seed: int = 0,
    real_reset: bool = True,
) -> Scene:
    """Load the config (with :data:`FIGURE_OVERRIDES` first, then ``overrides``), reset, place ``spec``.

    ``real_reset=False`` starts from :func:`blank_state` instead of a jitted reset (same figures, no reset
    compile; for tests).  Raises ConfigError / WorldError like :func:`attend_jax.env.env.make_env`.
    """
    cfg = load_config(resolve_path(str(config)), [*FIGURE_OVERRIDES, *overrides])
    env, params = make_env(cfg)
    if real_reset:
        _, base = jax.jit(env.reset)(jax.random.key(seed), params)
    else:
        base = blank_state(env, params)
    state, sensing = place(base, spec, env, params, seed)
    return Scene(cfg=cfg, env=env, params=params, state=state, sensing=sensing)


def observe(scene: Scene, kind: str) -> np.ndarray:
    """The observation of ``kind`` ('ldm' | 'lm' | 'lid' | 'oi') at the scene, by the env's own
    :meth:`AttendEnv.observe` (same static config but the kind); shape ``observation_shape(kind, ...)``."""
    env = AttendEnv(dataclasses.replace(scene.env.static, obs_kind=kind), scene.env.world)
    # jitted as one program (eager, each primitive compiles on its own); the params are closed over as
    # constants because ``oi`` reads ``oi_vfov_deg`` as a Python float (math.radians) and so cannot
    # take it traced
    fn = jax.jit(lambda state, sensing: env.observe(state, sensing, scene.params))
    return np.asarray(fn(scene.state, scene.sensing))
