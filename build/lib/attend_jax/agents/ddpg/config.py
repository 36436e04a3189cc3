"""The ``train:`` section of a config: DDPG hyperparameters (paper Table II where it pins them).

Static fields (they set shapes or program structure): seed, n_envs, batch_size, buffer_bytes, expert, expert_labels,
steps_per_chunk, updates_per_step (sets the number of updates per chunk), twin_critics, policy_delay,
network, loop and the bookkeeping counts.  The other floats are traced (``losses.HParams``) and can be
swept in one vmapped program by ``scripts/sweep.py``.  Each chunk runs ``steps_per_chunk`` vmapped env
steps and then ``round(steps_per_chunk * updates_per_step)`` gradient updates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from attend_jax.config_schema import Annotated, Ge, Gt, Interval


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
    ou_theta: Annotated[float, Ge(0.0)] = 0.15  # 1/step, Ornstein-Uhlenbeck mean reversion
    ou_sigma: Annotated[float, Ge(0.0)] = 0.3  # OU noise scale in action units ([-1, 1])
    twin_critics: bool = False  # TD3: clipped double-Q
    target_noise: float = 0.0  # TD3: target policy smoothing std (0 = off)
    target_noise_clip: float = 0.5  # TD3: clip of the smoothing noise
    policy_delay: Annotated[int, Ge(1)] = 1  # TD3: critic updates per actor update (1 = DDPG)
    preact_l2: float = 0.0  # actor-loss weight of mean(atanh(a)^2), against tanh saturation (0 = off)
    bc_alpha: float = 0.0  # TD3+BC actor loss: -alpha Q/mean|Q| + |a - a_label|^2 (0 = plain DDPG); the label
    # is the replayed action, or the expert's with expert_labels
    checkpoint_every_chunks: int = 50  # chunks between orbax checkpoints
    log_every_chunks: int = 5  # chunks between JSONL/TensorBoard log lines
    network: str = "conv_small"  # static: architecture name (agents/ddpg/networks.py; "mlp" for lid)
    loop: Literal["scan", "host"] = (
        "scan"  # static: chunk as jitted lax.scan programs, or host-driven jitted single steps
    )
    keep_checkpoints: int = 2  # orbax checkpoints kept (the newest finite ones)
