"""The simulated world: world files, robot kinematics, the social-force crowd, the target's scenarios and one
simulation step (``step``); ``mjx`` is the MuJoCo MJX physics backend."""
