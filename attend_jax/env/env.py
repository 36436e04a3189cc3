"""The attendant-robot environment: functional API, observation, reward and the one auto-reset.

Example::

    import jax, jax.numpy as jnp
    from attend_jax.config import load_config
    from attend_jax.env.env import make_env
    env, params = make_env(load_config("configs/walk.yaml"))
    obs, state = env.reset(jax.random.key(0), params)
    obs, state, reward, terminated, truncated, info = env.step(jax.random.key(1), state, jnp.zeros(2), params)

**Observation** (``obs.kind``, ``obs.resolution`` = N; see :mod:`attend_jax.obs.observations`):
``ldm`` (3, N, N) float32 in [0, sqrt 2] — local distance maps (obstacles, target, others);
``lm`` (3, N, N) float32 in {0, 1} — binary local maps; ``lid`` (n_beams + 4 + 4K,) float32 — normalised
ranges, target and K nearest others; ``oi`` (3, 32, 360) float32 in [0, 1] — panoramic image.  Maps are
robot-centred, 2.5 m wide, row 0 the robot's front, column 0 its left; people come from the *detected*
tracks.

**Action** (2,) float32 in [-1, 1]: v = a0 * 1.2 m/s, omega = a1 * pi/2 rad/s (clipped to the box), then the
acceleration limits ``robot.acc_v_max`` / ``acc_w_max`` if set, or with ``robot.safety_layer`` the runtime's
safety layer (:mod:`attend_jax.env.safety`).

**Reward** () float32: the sum of the paper's five terms for the scenario's user state (``combined``: for
the target's true state at that step), each in ``info["reward_terms"]``.

**Episode ends**: ``terminated`` on collision, lost or goal; ``truncated`` at the time limit only (never
both).  ``info`` holds ``final_observation`` (the observation before an auto-reset — bootstrap truncated
transitions from it), ``reward_terms``, ``success``, ``collision``, ``lost``, ``time_limit``,
``user_state`` (true state of the target), ``episode_length`` [steps] and ``episode_time_s`` of the
episode the step belongs to.

**Auto-reset**: when an episode ends the state is replaced by :meth:`AttendEnv.reset` with a fresh key split
from the step key, so every episode is a new draw (unlike brax's ``AutoResetWrapper``, which replays the
first state).  :meth:`AttendEnv.step` (one env, vmappable) does it with a select; :meth:`AttendEnv.step_batch`
(a batch) gives the same result computing resets only for the envs that are done.  Both use the reset key
split off in ``_step_core``, the one place that key is made.

**State** :class:`attend_jax.sim.types.EnvState`; static shapes in :class:`attend_jax.sim.params.EnvStatic`, the
traced floats in :class:`EnvParams` (vmap over params for sweeps or domain randomisation; the world itself
is part of the params, so batches may mix worlds padded to the same sizes).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from attend_jax.config import Config, ConfigError, DWAConfig
from attend_jax.obs import observations
from attend_jax.obs.edt import resolve_impl as resolve_edt
from attend_jax.paths import resolve_world
from attend_jax.reward import rewards
from attend_jax.sensing import lidar
from attend_jax.sensing.perception import PerceptionParams
from attend_jax.sim.params import EnvStatic, SimParams, check_config
from attend_jax.sim.robot import (
    RobotParams,
    action_to_command,
    limit_acceleration,
    rotate_to_body,
    to_body_frame,
)
from attend_jax.sim.social_force import SocialForceParams
from attend_jax.sim.step import PhysicsParams, Sensing, physics_step, reset_physics
from attend_jax.sim.types import EnvState
from attend_jax.sim.world import World, WorldError, WorldSizes, load_world, to_arrays

#: other persons' capsule slots that :meth:`AttendEnv.step_batch` rasterises when no env of the batch has more
#: near its local-map window (:meth:`AttendEnv._observe_batch`)
OTHERS_SLOTS: int = 4
#: ... in batches of at least this many envs; smaller ones always take every slot.  The two-branch program pays
#: at B = 4096 (+18 % env steps/s) but not in the trainer's chunk (128 envs, walk recipe, bench_learner): compile
#: 28.0 against 19.8 s, 3,599 against 4,146 env-steps/s
OTHERS_SLOTS_MIN_BATCH: int = 1024


@struct.dataclass
class EnvParams:
    physics: PhysicsParams
    reward: Any  # rewards.RewardParams


def world_sizes(cfg: Config) -> WorldSizes:
    return WorldSizes(max_walls=cfg.env.max_walls, max_discs=cfg.env.max_discs,
                      max_route_points=cfg.env.max_route_points)


class AttendEnv:
    """Functional env for ONE environment; vmap ``reset``/``step`` for a batch (see module docstring).

    ``static.backend == "mjx"`` needs ``mjx_backend``, the :class:`attend_jax.sim.mjx.MJXBackend` built from
    ``world`` (:func:`make_env` builds it).  It is held here rather than in the hashable ``EnvStatic``: it is a
    compiled model (numpy arrays, an ``mjx.Model``), and the env methods close over it through ``self`` like
    the rest of the static configuration; ``reset`` / ``step`` pass it to :mod:`attend_jax.sim.step`.  Params used
    with it must hold this same world (its walls are baked into the model).
    """

    def __init__(self, static: EnvStatic, world: World, mjx_backend: Any = None, dwa: DWAConfig | None = None,
                 safety_layer: bool = False) -> None:
        if static.backend == "mjx" and mjx_backend is None:
            raise ValueError("AttendEnv: sim.backend 'mjx' needs mjx_backend (an attend_jax.sim.mjx.MJXBackend of world)")
        self.static = static
        self.world = world
        self.mjx_backend = mjx_backend if static.backend == "mjx" else None
        # the DWA expert's knobs (the ``dwa`` config section; None = its defaults), closed over like static
        self.dwa = dwa if dwa is not None else DWAConfig()
        # robot.safety_layer (static): the runtime's safety layer filters every command (attend_jax.env.safety)
        self.safety_layer = bool(safety_layer)
        self.obs_kind = static.obs_kind
        # obs.edt: an unknown name, or "ffi" without the native library, is a one-line ConfigError here, not
        # an error inside the first trace
        resolve_edt(static.edt)
        self.action_size = 2
        self.observation_shape = observations.observation_shape(
            static.obs_kind, static.resolution, static.n_beams, static.k_others, static.oi_height,
            static.oi_width, static.ego_motion, static.route_hint)

    # -- pieces --------------------------------------------------------------------------------------------
    def _obs_inputs(self, state: EnvState, sensing: Sensing) -> observations.ObsInputs:
        s = self.static
        det = sensing.det
        pose = state.robot.pose
        rel = to_body_frame(det.pos, pose)
        relv = rotate_to_body(det.vel, pose[2])
        hit_xy, hit_valid = lidar.raycast_points(pose, sensing.ranges, sensing.hit, s.n_beams)
        inputs = observations.ObsInputs(
            ranges=sensing.ranges, hit_kind=sensing.hit_kind, hit_height=sensing.hit_height, hit_xy=hit_xy,
            hit_valid=hit_valid, target_pos=rel[0], target_vel=relv[0], target_valid=det.valid[0],
            others_pos=rel[1:], others_vel=relv[1:], others_valid=det.valid[1:], robot_cmd=state.robot.cmd,
        )
        if s.route_hint:  # static: the user's remaining plan waypoints, in order, robot frame
            tgt = state.target
            k = tgt.idx + jnp.arange(tgt.plan.shape[0])
            inputs = inputs.replace(route_xy=to_body_frame(tgt.plan[jnp.clip(k, 0, tgt.plan.shape[0] - 1)], pose),
                                    route_valid=k < tgt.plan_len)
        return inputs

    def others_near_window(self, state: EnvState, sensing: Sensing, params: EnvParams) -> jax.Array:
        """() int32: how many detected others' capsules may reach the local-map window
        (:func:`attend_jax.obs.maps.capsules_near_window`; ``observe(..., others_slots=K)`` is exact when <= K)."""
        from attend_jax.obs import maps

        sp = params.physics.sim
        inp = self._obs_inputs(state, sensing)
        near = maps.capsules_near_window(inp.others_pos, inp.others_vel, inp.others_valid, sp.window_m,
                                         sp.t_pred_s, sp.person_radius)
        return jnp.sum(near).astype(jnp.int32)

    def observe(self, state: EnvState, sensing: Sensing, params: EnvParams, others_slots: int | None = None
                ) -> jax.Array:
        """The observation of ``state`` from ``sensing``.  ``others_slots`` (static): rasterise only that many
        of the others' capsules, nearest-window first: the same observation only when
        :meth:`others_near_window` <= ``others_slots`` (:meth:`step_batch` checks it for the batch)."""
        s = self.static
        sp = params.physics.sim
        inputs = self._obs_inputs(state, sensing)
        ego = (params.physics.robot.radius, s.ego_mark_m, s.ego_segments) if s.ego_motion else None
        return observations.build_observation(
            s.obs_kind, inputs, resolution=s.resolution, window_m=sp.window_m, t_pred_s=sp.t_pred_s,
            person_radius=sp.person_radius, max_range=sp.lidar_max_range, k_others=s.k_others,
            oi_height=s.oi_height, oi_width=s.oi_width, oi_camera_height_m=sp.oi_camera_height_m,
            oi_vfov_deg=sp.oi_vfov_deg, ego=ego, route_m=s.route_hint_m if s.route_hint else None, edt=s.edt,
            others_slots=others_slots)

    def reward_terms(self, state: EnvState, collision: jax.Array, lost: jax.Array,
                     params: EnvParams) -> dict[str, jax.Array]:
        ppl = state.people
        args = (state.robot.pose, state.robot.prev_cmd, state.robot.cmd, ppl.pos[0], ppl.yaw[0], collision, lost,
                params.physics.sim.dt, params.reward)
        if self.static.scenario == "combined" or self.static.reward_by_state:
            return rewards.reward_terms_by_state(state.target.user_state, *args)
        return rewards.reward_terms(self.static.scenario, *args)

    def expert_action(self, state: EnvState, params: EnvParams, kind: str = "geometric") -> jax.Array:
        """(2,) action of a non-learned attendant for this scenario's user state (``combined``: the true
        state), e.g. for demonstrations or expert labels of a learner.  It attends the target's TRUE state at
        every step in every scenario, as the deployed runtime does with a perfect classifier: in the ``sit``
        scenario it walks beside the user on the way to the chair and takes the sitting spot once the user
        sits (attending a walking user at the sitting spot, 1.3 m in front, walks into it).  ``kind`` (static):
        ``geometric`` (:mod:`attend_jax.control.geometric`), ``dwa`` (:mod:`attend_jax.control.dwa`) or ``dwa_goal`` (the DWA's
        chosen goal velocity instead of its acceleration-limited first command: a label for students)."""
        us = state.target.user_state
        rp = params.physics.robot
        if kind == "geometric":
            from attend_jax.control.geometric import geometric_action

            return geometric_action(state, us, rp.v_max, rp.w_max, self.static.n_beams)
        if kind in ("dwa", "dwa_goal"):
            from attend_jax.control.dwa import dwa_action, predict_people

            ph, rw, d = params.physics, params.reward, self.dwa
            w = ph.world
            n_pred = d.horizon_steps + d.lead_steps
            pred = predict_people(state, ph, self.static, n_pred) if d.model_predict else None
            return dwa_action(state, us, rp.v_max, rp.w_max, ph.sim.dt, rp.radius, ph.sim.person_radius,
                              w.walls, w.wall_mask, w.disc_mask, 0.5 * ph.sim.lost_window_m, rw.acc_t_thresh,
                              rw.acc_r_thresh, p=d, goal_velocity=kind == "dwa_goal", pred=pred)
        from attend_jax.control.geometric import EXPERT_KINDS

        raise ValueError(f"expert kind: unknown {kind!r} ({' | '.join(EXPERT_KINDS)})")

    # -- API -----------------------------------------------------------------------------------------------
    def reset(self, key: jax.Array, params: EnvParams) -> tuple[jax.Array, EnvState]:
        state, sensing = reset_physics(key, params.physics, self.static, self.mjx_backend)
        return self.observe(state, sensing, params), state

    def _step_core(self, key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams) -> tuple:
        """One step without the reset: (obs, new state, reward, terminated, truncated, info, reset key)."""
        new, sensing, ev, k_reset = self._step_sim(key, state, action, params)
        return self._step_result(new, ev, self.observe(new, sensing, params), k_reset, params)

    def _step_sim(self, key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams) -> tuple:
        """The command, physics and sensing of one step: (new state, sensing, events, reset key)."""
        k_step, k_reset = jax.random.split(key)
        rp, dt = params.physics.robot, params.physics.sim.dt
        if self.safety_layer:  # static: the runtime's filter on the scan the observation was built from
            from attend_jax.env.safety import safety_filter

            hit_xy, _ = lidar.raycast_points(state.robot.pose, state.ranges, state.hit, self.static.n_beams)
            hit_valid = state.ranges < params.physics.sim.lidar_max_range  # as the runtime reads a raw scan
            acc_v = jnp.where(rp.acc_v_max > 0.0, rp.acc_v_max, rp.safety_acc_v_max)
            acc_w = jnp.where(rp.acc_w_max > 0.0, rp.acc_w_max, rp.safety_acc_w_max)
            cmd = safety_filter(action_to_command(action, rp), state.robot.cmd, hit_xy, hit_valid, rp.v_max,
                                rp.w_max, acc_v, acc_w, rp.radius + rp.safety_margin_m, dt)
        else:
            cmd = limit_acceleration(action_to_command(action, rp), state.robot.cmd, rp, dt)
        new, sensing, ev = physics_step(k_step, state, cmd, params.physics, self.static, self.mjx_backend)
        return new, sensing, ev, k_reset

    def _step_result(self, new: EnvState, ev: Any, obs: jax.Array, k_reset: jax.Array, params: EnvParams) -> tuple:
        """:meth:`_step_core`'s result from the step's new state, events and observation."""
        terms = self.reward_terms(new, ev.collision, ev.lost, params)
        terminated = ev.collision | ev.lost | new.target.goal
        truncated = ev.time_limit
        info = {
            "final_observation": obs,
            "reward_terms": {k: v for k, v in terms.items() if k != "total"},
            "success": ev.goal,
            "collision": ev.collision,
            "lost": ev.lost,
            "time_limit": truncated,
            "user_state": new.target.user_state,
            "episode_length": new.steps,
            "episode_time_s": new.t,
        }
        return obs, new, terms["total"].astype(jnp.float32), terminated, truncated, info, k_reset

    def step(self, key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams
             ) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
        """One env step with auto-reset (vmap it for a batch, or use :meth:`step_batch`)."""
        obs, new, reward, terminated, truncated, info, k_reset = self._step_core(key, state, action, params)
        done = terminated | truncated
        # the auto-reset: a fresh episode from a fresh key (computed always: under vmap a cond is a select)
        reset_obs, reset_state = self.reset(k_reset, params)
        out_state = jax.tree.map(lambda r, n: jnp.where(done, r, n), reset_state, new)
        out_obs = jnp.where(done, reset_obs, obs)
        return out_obs, out_state, reward, terminated, truncated, info

    def _observe_batch(self, states: EnvState, sensing: Sensing, params: EnvParams) -> jax.Array:
        """``vmap(observe)`` of a batch, the same bits.  LDM / LM: when no env has more than
        :data:`OTHERS_SLOTS` other persons' capsules near its window (:meth:`others_near_window`) the maps are
        built from that many capsule slots (a ``lax.cond`` on the batch, so one batch takes one branch),
        otherwise from all of them; batches under :data:`OTHERS_SLOTS_MIN_BATCH` envs always from all.  Measured at B = 4096 (walk config, random actions): 95 % of the envs
        have no other person near the window and none more than 3; the others' channel of 11 slots was
        ~12 % of the env step."""
        obs_v = lambda slots: jax.vmap(  # noqa: E731
            lambda st, se, p: self.observe(st, se, p, others_slots=slots), in_axes=(0, 0, None))
        if (self.static.obs_kind not in ("ldm", "lm") or self.static.max_people - 1 <= OTHERS_SLOTS
                or states.robot.pose.shape[0] < OTHERS_SLOTS_MIN_BATCH):  # static
            return obs_v(None)(states, sensing, params)
        n_near = jax.vmap(self.others_near_window, in_axes=(0, 0, None))(states, sensing, params)
        return jax.lax.cond(jnp.max(n_near) <= OTHERS_SLOTS, obs_v(OTHERS_SLOTS), obs_v(None), states, sensing,
                            params)

    def step_batch(self, keys: jax.Array, states: EnvState, actions: jax.Array, params: EnvParams,
                   reset_chunk: int = 0) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, jax.Array, dict]:
        """``jax.vmap(step)`` for a batch with shared (unbatched) params, the same results bit for bit, but
        the auto-reset only computes resets for the envs that are done, ``reset_chunk`` at a time in a
        ``lax.while_loop`` (0 = B // 16).  Under plain vmap every env pays a reset (the reset's raycast
        and observation) on every step; here the cost follows the number of episodes that end."""
        b = keys.shape[0]
        k = reset_chunk or max(1, b // 16)
        new, sensing, ev, k_reset = jax.vmap(self._step_sim, in_axes=(0, 0, 0, None))(keys, states, actions, params)
        obs = self._observe_batch(new, sensing, params)
        obs, new, reward, terminated, truncated, info, k_reset = jax.vmap(
            self._step_result, in_axes=(0, 0, 0, 0, None))(new, ev, obs, k_reset, params)
        done = terminated | truncated
        order = jnp.nonzero(done, size=b, fill_value=b)[0]
        n_chunks = (jnp.sum(done) + k - 1) // k
        pad = jnp.concatenate([order, jnp.full((k,), b, order.dtype)])
        reset_v = jax.vmap(self.reset, in_axes=(0, None))

        def body(carry: tuple) -> tuple:
            i, st, ob = carry
            idx = jax.lax.dynamic_slice(pad, (i * k,), (k,))
            safe = jnp.minimum(idx, b - 1)
            r_obs, r_st = reset_v(k_reset[safe], params)
            st = jax.tree.map(lambda s, r: s.at[idx].set(r, mode="drop"), st, r_st)
            ob = ob.at[idx].set(r_obs, mode="drop")
            return i + 1, st, ob

        _, out_state, out_obs = jax.lax.while_loop(lambda c: c[0] < n_chunks, body, (jnp.int32(0), new, obs))
        return out_obs, out_state, reward, terminated, truncated, info


def make_params(cfg: Config, world: World) -> EnvParams:
    physics = PhysicsParams(
        world=to_arrays(world, world_sizes(cfg)), sim=SimParams.from_config(cfg),
        robot=RobotParams.from_config(cfg.robot), social=SocialForceParams.from_config(cfg.people),
        perception=PerceptionParams.from_config(cfg.perception),
    )
    physics = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32) if isinstance(x, float) else x, physics)
    return EnvParams(physics=physics, reward=rewards.RewardParams.from_config(cfg.reward))


def make_env(cfg: Config, world: str | None = None, crowd: Any = None) -> tuple[AttendEnv, EnvParams]:
    """Build the env and its params from a config; ``world`` overrides ``cfg.env.world`` (e.g. the test
    world).  ``crowd``: an :class:`attend_jax.sim.replay.Crowd` whose recorded people replace the simulated
    crowd; without ``world`` the world is the scene's open world.  Raises ConfigError / WorldError (one line)
    on bad input."""
    check_config(cfg)
    if crowd is not None and world is None:
        path, w = crowd.obsmat, crowd.world
    else:
        path = resolve_world(world or cfg.env.world)
        w = load_world(path)
    if cfg.env.user_state in ("sit",) and not w.chairs:
        raise WorldError(f"{path}: env.user_state 'sit' needs at least one chair")
    if cfg.env.user_state in ("talk",) and not w.talk_spots:
        raise WorldError(f"{path}: env.user_state 'talk' needs at least one talk spot")
    if cfg.env.user_state == "combined" and w.combined is None:
        raise WorldError(f"{path}: env.user_state 'combined' needs a 'combined' entry in the world")
    if cfg.obs.kind not in ("ldm", "lm", "lid", "oi"):
        raise ConfigError(f"obs.kind: unknown {cfg.obs.kind!r}")
    mjx_backend = None
    if cfg.sim.backend == "mjx":
        # one MuJoCo model per world (walls are geoms); imported here so the kinematic env never loads mujoco
        from attend_jax.sim.mjx import MJXBackend, MJXRobotSpec

        mjx_backend = MJXBackend(w, MJXRobotSpec(person_radius=cfg.people.radius), robot_cfg=cfg.robot,
                                 max_people=cfg.env.max_people, sizes=world_sizes(cfg), dt=cfg.env.dt)
    static, params = EnvStatic.from_config(cfg), make_params(cfg, w)
    if crowd is not None:  # the recorded people as padded lanes of people slots (attend_jax.sim.replay)
        from attend_jax.sim.replay import attach

        static, params = attach(crowd, cfg, static, params, w)
    return AttendEnv(static, w, mjx_backend, dwa=cfg.dwa, safety_layer=cfg.robot.safety_layer), params
