# Base config: every per-state config is a small diff of this file (`base: base.yaml`).
# Field meanings and units: attend_jax/config.py (and attend_jax/agents/ddpg/config.py for `train`).
# Floats are written with a decimal point (PyYAML reads 3e-4 as a string).
env:
  user_state: walk               # walk | stand | sit | talk | combined
  world: configs/worlds/env1.yaml  # training world
  test_world: configs/worlds/env2.yaml  # held-out evaluation world
  dt: 0.1                        # s, control period
  time_limit_s: 0.0              # s; 0 = SPEC default (90 s walk/combined, 45 s otherwise)
  lost_after_s: 1.0              # s
  max_people: 12                 # static: people slots, slot 0 = target
  crowd_min: 4
  crowd_max: 11
robot:
  radius: 0.30                   # m
  v_max: 1.2                     # m/s
  w_max: 1.5707963267948966      # rad/s (pi/2)
lidar:
  n_beams: 720                   # 0.5 deg
  min_range: 0.05                # m
  max_range: 20.0                # m
  noise_std: 0.01                # m
  noise: true
perception:
  enabled: true
  pos_std: 0.05                  # m
  height_std: 0.04               # m
  yaw_std_deg: 15.0              # deg
obs:
  kind: ldm                      # ldm | lm | lid | oi
  resolution: 50                 # cells per side (25, 38, 50, 75, 100)
  window_m: 2.5                  # m
  t_pred_s: 1.0                  # s
reward:
  w_position: 1.0
  w_trans_acc: 1.0
  w_rot_acc: 1.0
  w_heading: 1.0
  w_episode_end: 1.0
  end_penalty: -10.0
dwa:                             # the DWA teacher (train.expert = dwa | dwa_goal, evaluate.py --policy dwa)
  plan_aware: true               # predict the target along its plan (else constant velocity)
  model_predict: true            # predict the people with the simulator's crowd model (the most privileged)
