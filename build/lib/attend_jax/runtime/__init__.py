"""Numpy-only robot runtime: exported per-state policies -> adaptive attending commands (no JAX import).

``AttendantRuntime.load(DIR)`` reads ``DIR/<walk|stand|sit|talk>/policy.{json,npz}``;
``runtime.step(ranges, tracks, target_id, t) -> (command, user_state, info)``.  See
:mod:`attend_jax.runtime.runtime` for the I/O contract, :mod:`attend_jax.runtime.policy` for the actor and
:mod:`attend_jax.runtime.safety` for the limits, :mod:`attend_jax.runtime.scan` for ROS ``LaserScan`` input and
:mod:`attend_jax.runtime.bag` for replaying recorded robot data.
"""

from attend_jax.runtime.observations_np import ObsInputsNp, ObsParams
from attend_jax.runtime.policy import PolicyRunner
from attend_jax.runtime.runtime import (
    FALLBACK,
    AttendantRuntime,
    RuntimeConfig,
    Tracks,
    state_name,
)
from attend_jax.runtime.safety import SafetyLayer, SafetyParams
from attend_jax.runtime.scan import LaserScan

__all__ = [
    "FALLBACK", "AttendantRuntime", "LaserScan", "ObsInputsNp", "ObsParams", "PolicyRunner", "RuntimeConfig",
    "SafetyLayer", "SafetyParams", "Tracks", "state_name",
]
