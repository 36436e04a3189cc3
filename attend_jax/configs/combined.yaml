# Policy for the target's "combined" state: its scenario and reward set (paper Sec. IV-D), on top of base.yaml.
# The adaptive run (scripts/evaluate.py --policy-set DIR, scripts/attend.py) classifies the user's state from
# these tracks: the people tracker is a constant-velocity Kalman filter (with the SPEC's EMA a standing user's
# speed reads above the cascade's 0.1 m/s on ~94 % of steps).  docs/MODEL.md "The adaptive run".
base: base.yaml
env:
  user_state: combined
perception:
  tracker: kalman                # the people tracker's velocity: a constant-velocity Kalman filter
  accel_std: 0.3                 # m/s^2, its white-noise acceleration
dwa:
  # m, the DWA waits straight behind a standing user here, at its walking spot: on tuning cases 10000-10099 the
  # standing spot beside the user (base: 0.3 m behind, 0.8 m beside) gave 50 / 17 / 33 in this scenario against
  # 64 / 7 / 29, though it is worth 77 % of the dwell in the zone on the standing scenario
  stand_behind_m: 0.9
  stand_side_m: 0.0
