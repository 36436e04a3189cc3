# Base config: every per-state config is a small diff of this file (`base: base.yaml`).  It states the
# modelling defaults of docs/MODEL.md (model v2); field meanings and units are in attend_jax/config.py
# (attend_jax/agents/ddpg/config.py for `train`, attend_jax/control/config.py for `dwa`).
# Floats are written with a decimal point (PyYAML reads 3e-4 as a string).
env:
  user_state: walk               # walk | stand | sit | talk | combined
  world: configs/worlds/env1.yaml  # training world
  test_world: configs/worlds/env2.yaml  # held-out evaluation world
  dt: 0.1                        # s, control period
  time_limit_s: 0.0              # s; 0 = 90 s for walk, stand, sit, talk; 180 s combined
  lost_after_s: 1.0              # s unobserved = lost
  lost_window_m: 2.5             # m, the window the user must be seen in
  max_people: 12                 # static: people slots, slot 0 = the user
  crowd_min: 4
  crowd_max: 11
robot:
  radius: 0.3                    # m
  v_max: 1.2                     # m/s
  w_max: 1.5707963267948966      # rad/s (pi/2)
  acc_v_max: 0.0                 # m/s^2, 0 = the command is executed as given
  acc_w_max: 0.0                 # rad/s^2
lidar:
  n_beams: 720                   # 0.5 deg
  min_range: 0.05                # m
  max_range: 20.0                # m
  noise_std: 0.01                # m
  noise: true
people:
  radius: 0.25                   # m
  tau: 0.5                       # s
  v0: 2.1                        # m^2/s^2
  sigma: 0.3                     # m
  u0: 10.0                       # m^2/s^2
  r_obs: 0.2                     # m
  fov_deg: 200.0                 # deg
  fov_weight: 0.5
  speed_mean: 1.34               # m/s, crowd
  speed_std: 0.26
  speed_min: 0.6
  speed_max: 1.8
  vmax_factor: 1.3
  target_speed_mean: 1.0         # m/s, the user
  target_speed_std: 0.15
  target_speed_min: 0.5          # the user never outpaces the robot's 1.2 m/s
  target_speed_max: 1.1
  target_speed_dist: normal      # normal | uniform (the fast-user stress list)
  height_mean: 1.65              # m
  height_std: 0.07
  seated_height_mean: 0.8        # m, the detector's height of a seated person
  seated_height_std: 0.08
  repelled_by_robot: true
  target_repelled_by_robot: false  # the robot's social force does not push the user
  target_backward_max_mps: 0.0   # m/s, the social force never moves the user backwards
  social_force: autodiff         # autodiff | closed_form: the same force, its gradients by jax.grad or written out
  frac_standing: 0.2
  frac_talking: 0.3
scenario:
  stand_min_s: 5.0               # s
  stand_max_s: 20.0
  sit_min_s: 10.0
  sit_max_s: 30.0
  talk_min_s: 10.0
  talk_max_s: 30.0
  talk_dist_min_m: 0.8           # m
  talk_dist_max_m: 1.5
  walk_on_s: 3.0                 # s
perception:
  enabled: true
  pos_std: 0.05                  # m
  vel_alpha: 0.5
  height_std: 0.04               # m
  yaw_std_deg: 15.0              # deg
  tracker: ema                   # ema | kalman (configs/combined.yaml: kalman, for the classifier)
  accel_std: 1.0                 # m/s^2, kalman: white-noise acceleration
  init_vel_std: 1.0              # m/s, kalman: velocity std of a new track
classifier:                      # the robot's user-state classifier (the adaptive run; the numpy runtime's defaults)
  temporal: true                 # smooth the cascade with the HMM forward filter
  switch_prob: 0.05              # per 0.1 s step
  emission: sim                  # sim | dataset: the filter's emission table
obs:
  kind: ldm                      # ldm | lm | lid | oi
  resolution: 50                 # cells per side (25, 38, 50, 75, 100)
  window_m: 2.5                  # m
  t_pred_s: 1.0                  # s
  k_others: 5
  oi_width: 360
  oi_height: 32
  oi_camera_height_m: 1.0        # m
  edt: auto                      # EDT of the maps: auto (native kernel if built, on CPU) | jax | ffi
reward:
  w_position: 1.0
  w_trans_acc: 1.0
  w_rot_acc: 1.0
  w_heading: 1.0
  w_episode_end: 1.0
  acc_t_thresh: 0.3              # m/s^2
  acc_r_thresh: 0.5235987755982988  # rad/s^2 (pi/6)
  far_m: 1.0                     # m
  d_sit: 1.3                     # m
  d_talk: 1.0                    # m
  s_d: 16.0                      # 1/m^2
  s_th: 8.0                      # 1/rad^2
  end_penalty: -10.0             # per end event
eval:
  trials: 500                    # protocol cases (reporting only)
  train_trials: 64               # in-training evaluation cases ...
  first_case: 10000              # ... from this seed on (>= 10,000: never the protocol's)
dwa:                             # the DWA teacher (train.expert = dwa | dwa_goal, evaluate.py --policy dwa)
  plan_aware: true               # predict the target along its plan (else constant velocity)
  model_predict: true            # predict the people with the simulator's crowd model (the most privileged)
