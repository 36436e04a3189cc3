"""attend_jax: a JAX-vectorised trainer for an attendant robot (Kohari, Miura & Oishi).

The package root imports nothing heavy on purpose: ``attend_jax.runtime`` (the numpy-only robot runtime)
must be importable on a robot without JAX.  Import the submodules you need:
world -> lidar / social_force / people / scenarios / perception -> maps / observations -> rewards -> env
-> agents.ddpg -> export -> runtime.
"""

__version__ = "0.1.0"
