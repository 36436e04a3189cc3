"""The ``train:`` section of a config: DDPG hyperparameters (paper Table II where it pins them).

Static fields (they set shapes or program structure): seed, n_envs, batch_size, buffer_bytes, expert, expert_labels,
steps_per_chunk, updates_per_step (sets the number of updates per chunk), twin_critics, policy_delay, n_step,
network, loop, the imitation phase, the learner-reward weights and the bookkeeping counts.  The other floats are traced (``losses.HParams``) and can be
swept in one vmapped program by ``scripts/sweep.py``.  Each chunk runs ``steps_per_chunk`` vmapped env
steps and then ``round(steps_per_chunk * updates_per_step)`` gradient updates.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from attend_jax.config_schema import Annotated, Ge, Gt, Interval


@dataclass(frozen=True)
class ImitationConfig:
    """``train.imitation``: a DAgger phase (:mod:`attend_jax.agents.dagger`) that starts the DDPG actor from a
    student of the env's expert (``train.expert``, e.g. ``dwa``), run inside ``scripts/train.py`` and counted in its
    wall time.  ``iterations = 0`` (the default) skips it; ``scripts/train_dagger.py`` runs it alone."""

    iterations: Annotated[int, Ge(0)] = 0  # DAgger iterations before the DDPG phase (0 = no imitation phase)
    n_envs: Annotated[int, Ge(0)] = 0  # static: vmapped envs of the imitation rollouts (0 = train.n_envs)
    rollout_steps: Annotated[int, Ge(1)] = 64  # vmapped env steps per iteration (x n_envs labelled samples)
    updates_per_iter: Annotated[int, Ge(1)] = 400  # Adam steps on the aggregated dataset per iteration
    dataset_size: Annotated[int, Ge(1)] = 200_000  # samples kept (FIFO ring) [observations]
    beta0: Annotated[float, Interval(ge=0.0, le=1.0)] = 1.0  # probability that the teacher drives, first iteration
    beta_decay: Annotated[float, Interval(ge=0.0, le=1.0)] = 0.85  # factor on beta per iteration
    lr: Annotated[float, Gt(0.0)] = 1.0e-3  # Adam learning rate of the student
    # what the student imitates: "" = the teacher's own action (train.expert); "dwa_goal" = the DWA's goal
    # velocity, which a memoryless student can infer from its observation (see attend_jax.control.dwa)
    label: str = ""
    eval_every: Annotated[int, Ge(0)] = 1  # iterations between in-training evaluations, and after the last (0 = none)
    # action units (of [-1, 1]), stationary std of a smooth noise added to the teacher's command on the steps it
    # drives (DART, Laskey et al. 2017): the rollouts leave the teacher's path and the labels (the clean teacher
    # action) show the way back.  0 = none
    teacher_noise: Annotated[float, Ge(0.0)] = 0.0
    teacher_noise_corr_s: Annotated[float, Gt(0.0)] = 1.0  # s, correlation time of that noise (an OU process)

    def validate(self, where: str = "train.imitation") -> None:
        """Raise ``ConfigError`` (one line, naming the key) on an unknown label."""
        if self.label:
            from attend_jax.agents.ddpg.learner import check_expert

            check_expert(self.label, f"{where}.label")

    def check(self, where: str = "train.imitation") -> None:
        """Raise ``TrainError`` (one line, naming the key) on a knob outside its declared bounds or an unknown
        label: for settings built in code (``scripts/train_dagger.py``'s flags), which no YAML read checked."""
        from attend_jax.agents.ddpg.learner import TrainError
        from attend_jax.config_schema import ConfigError, check_bounds

        try:
            check_bounds(self, where)
        except ConfigError as e:
            raise TrainError(str(e)) from None
        self.validate(where)


@dataclass(frozen=True)
class LearnerReward:
    """``train.learner_reward``: reward shaping for the learner only (static).  The critic learns from
    ``sum_k w_k * term_k`` over the env's unweighted reward terms (``info["reward_terms"]``) instead of the env's
    reward.  All 1.0 (the default) = the env's reward, i.e. the paper's eqs. (1)-(7) and the end penalty; logged
    training returns, evaluations and protocol reports always use the env's reward."""

    w_position: float = 1.0  # weight of the relative-position term, eqs. (5)-(7)
    w_trans_acc: float = 1.0  # weight of eq. (1)
    w_rot_acc: float = 1.0  # weight of eq. (2)
    w_heading: float = 1.0  # weight of eqs. (3)/(4)
    w_episode_end: float = 1.0  # weight of the end-of-episode term (collision / lost)

    @property
    def shaped(self) -> bool:
        return any(getattr(self, f) != 1.0 for f in self.__dataclass_fields__)

    def weights(self) -> dict[str, float]:
        """{reward term name: weight}."""
        return {"relative_position": self.w_position, "trans_acc": self.w_trans_acc, "rot_acc": self.w_rot_acc,
                "heading": self.w_heading, "episode_end": self.w_episode_end}


@dataclass(frozen=True)
class TrainConfig:
    seed: int = 0  # root PRNG seed
    n_envs: Annotated[int, Ge(1)] = 1024  # static: vmapped training environments
    total_env_steps: int = 2_000_000  # env steps (summed over envs) before training stops
    batch_size: Annotated[int, Ge(1)] = 256  # static: transitions per gradient update (paper: 32)
    gamma: Annotated[float, Interval(ge=0.0, lt=1.0)] = 0.99  # discount
    tau: Annotated[float, Interval(gt=0.0, le=1.0)] = 0.005  # Polyak rate of the target networks (paper: 0.001)
    actor_lr: Annotated[float, Gt(0.0)] = 1.0e-4  # Adam learning rate of the actor (paper Table II)
    critic_lr: Annotated[float, Gt(0.0)] = 1.0e-3  # Adam learning rate of the critic (paper Table II)
    grad_clip: Annotated[float, Ge(0.0)] = 10.0  # global-norm gradient clipping; 0 disables
    buffer_bytes: int = 2_000_000_000  # static: replay buffer budget in bytes (sets its capacity)
    learning_starts: int = 20_000  # transitions collected before the first update
    expert_steps: int = 0  # env steps (all envs) driven by the env's expert_action + OU noise (0 = off)
    expert: str = "geometric"  # static: the env's expert for expert_steps / expert_labels: geometric | dwa | dwa_goal
    # static: store the expert's action at every visited state (also the actor's own, after expert_steps)
    # and pull the actor toward it in the bc_alpha loss instead of toward the replayed action: DAgger-style
    # labels (Ross et al. 2011) inside TD3+BC; needs bc_alpha > 0 to act
    expert_labels: bool = False
    # exported policy directory (policy.npz + policy.json of the same network and observation, e.g. a DAgger
    # student from scripts/train_dagger.py) whose weights initialise the actor and its target ("" = random)
    init_actor: str = ""
    steps_per_chunk: Annotated[int, Ge(1)] = 16  # env steps per env between host syncs (one jitted chunk)
    updates_per_step: Annotated[float, Ge(0.0)] = 0.25  # update-to-data ratio: gradient updates per vmapped env step
    ou_theta: Annotated[float, Ge(0.0)] = 0.15  # 1/(OU time unit), Ornstein-Uhlenbeck mean reversion
    ou_sigma: Annotated[float, Ge(0.0)] = 0.3  # OU noise scale in action units ([-1, 1]) per sqrt(OU time unit)
    # OU time units per env step: x <- x - theta x dt + sigma sqrt(dt) N(0, 1).  1.0 = one unit per step (the
    # old process: per step the command moved by ~0.3 action units, 2.8 m/s^2 against the reward's 0.3 m/s^2
    # threshold); Lillicrap et al. 2016 use 0.01 (theta 0.15, sigma 0.2: per-step changes of 0.02 action units,
    # a stationary std of 0.37 that wanders over tens of seconds)
    ou_dt: Annotated[float, Gt(0.0)] = 1.0
    twin_critics: bool = False  # TD3: clipped double-Q
    target_noise: float = 0.0  # TD3: target policy smoothing std (0 = off)
    target_noise_clip: float = 0.5  # TD3: clip of the smoothing noise
    policy_delay: Annotated[int, Ge(1)] = 1  # TD3: critic updates per actor update (1 = DDPG)
    preact_l2: float = 0.0  # actor-loss weight of mean(atanh(a)^2), against tanh saturation (0 = off)
    bc_alpha: float = 0.0  # TD3+BC actor loss: -alpha Q/mean|Q| + |a - a_label|^2 (0 = plain DDPG); the label
    # is the replayed action, or the expert's with expert_labels
    # gradient updates at the start of the DDPG phase during which only the critic (and its target) learns and
    # the actor and its target stay as they are: a critic trained before it steers a pretrained actor
    critic_warmup_updates: Annotated[int, Ge(0)] = 0
    # static: n-step returns (r_t + ... + gamma^(m-1) r_(t+m-1) + gamma^m Q, m <= n within the episode)
    n_step: Annotated[int, Ge(1)] = 1
    # the critic learns Q of reward * reward_scale (logged returns stay the paper's)
    reward_scale: Annotated[float, Gt(0.0)] = 1.0
    # static: evaluate after the last chunk when no periodic evaluation ran (eval.every_steps).  false saves that
    # program's compile where the caller evaluates the export itself (scripts/train.py's protocol report)
    final_eval: bool = True
    imitation: ImitationConfig = field(default_factory=ImitationConfig)  # DAgger phase before DDPG
    learner_reward: LearnerReward = field(default_factory=LearnerReward)  # shaping for the critic only
    checkpoint_every_chunks: int = 50  # chunks between orbax checkpoints
    log_every_chunks: int = 5  # chunks between JSONL/TensorBoard log lines
    network: str = "conv_small"  # static: architecture name (agents/ddpg/networks.py; "mlp" for lid)
    loop: Literal["scan", "host"] = (
        "scan"  # static: chunk as jitted lax.scan programs, or host-driven jitted single steps
    )
    keep_checkpoints: int = 2  # orbax checkpoints kept (the newest finite ones)
