# Policy for the target's "talk" state: its scenario and reward set (paper Sec. IV-D), the training recipe of recipe.yaml on top of base.yaml.
base: recipe.yaml
env:
  user_state: talk
dwa:
  # m, the teacher keeps this disc clearance from the user (the base's 0.25 m elsewhere).  Beside a talking user
  # the student, which imitates it from one frame, creeps into the user at 0.25 m; at 0.4 m (chosen on tuning
  # cases 10000-10099 of env2) its talk student reached 35 goals of 100 against 6, and the teacher 94 against 86
  target_margin_m: 0.4
