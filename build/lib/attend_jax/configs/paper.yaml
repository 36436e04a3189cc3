# The paper's Table II training parameters (walking policy, LDM 50x50).  Other choices are base.yaml's.
base: base.yaml
env:
  user_state: walk
train:
  batch_size: 32        # Table II
  gamma: 0.99           # Table II: discount rate of reward
  tau: 0.001            # Table II: target network hyperparameter
  actor_lr: 1.0e-4      # Table II
  critic_lr: 1.0e-3     # Table II
  ou_theta: 0.15        # Ornstein-Uhlenbeck process (Lillicrap et al. values)
  ou_sigma: 0.2
