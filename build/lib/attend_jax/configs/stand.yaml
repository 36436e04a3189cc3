# Policy for the target's "stand" state: its scenario and reward set (paper Sec. IV-D), on top of base.yaml.
base: base.yaml
env:
  user_state: stand
