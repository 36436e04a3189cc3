# Policy for the target's "talk" state: its scenario and reward set (paper Sec. IV-D), the training recipe of recipe.yaml on top of base.yaml.
base: recipe.yaml
env:
  user_state: talk
dwa:
  # m, the teacher keeps this disc clearance from the user (the base's 0.25 m elsewhere).  Beside a talking user
  # the student, which imitates it from one frame, creeps into the user at 0.25 m; at 0.4 m (chosen on tuning
  # cases 10000-10099 of env2) its talk student reached 35 goals of 100 against 6, and the teacher 94 against 86
  target_margin_m: 0.4
  # deg, the teacher goes round the user to its talking spot by a carrot this far round the spot's circle (0 =
  # off, the base's default).  Straight behind the talking user, where the students wait, the teacher's label
  # was to stay; with it, to turn and go round.  On tuning cases 10000-10099 of env2 the talk student reached
  # 46 and 42 goals of 100 (train.seed 0, 1) against 35 and 40 without it; the stand and sit students did
  # worse with it (69 against 74, 14 against 21), so their configs leave it off
  orbit_lead_deg: 45.0
