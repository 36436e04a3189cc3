"""MuJoCo MJX physics backend: the robot as a rigid body on wheels, contacts, and an ``mjx.ray`` LIDAR.

* :mod:`attend_jax.sim.mjx.mjcf` - world + robot -> MJCF XML (:func:`world_to_mjcf`, :class:`MJXRobotSpec`).
* :mod:`attend_jax.sim.mjx.backend` - :class:`MJXBackend` (``reset`` / ``step`` one control period).
* :mod:`attend_jax.sim.mjx.lidar` - :func:`mjx_raycast`, the two corner LRFs merged into the SPEC's 360 deg scan.
"""

from attend_jax.sim.mjx.backend import MJXBackend
from attend_jax.sim.mjx.mjcf import MJXRobotSpec, world_to_mjcf

__all__ = ["MJXBackend", "MJXRobotSpec", "world_to_mjcf"]
