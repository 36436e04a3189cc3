"""The person tracker's output as the runtime reads it, and the checks that keep nonsense out of the maps.

A track is usable when all its values are finite, it is at most ``max_range_m`` from the robot and moves at
most ``max_speed_mps``: a tracker that reports a person 1e30 m away or at 1e30 m/s is wrong, and such a value
would otherwise reach the maps and the classifier as a valid person.  Unusable tracks of other persons are
dropped and counted; an unusable target stops the robot with its reason code.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Tracks:
    """The person tracker's output for one scan, robot frame (x forward, y left)."""

    ids: np.ndarray  # (P,) int64 track ids
    pos: np.ndarray  # (P, 2) float64 m
    vel: np.ndarray  # (P, 2) float64 m/s, ground velocity expressed in the robot frame
    height: np.ndarray  # (P,) float64 m, detected height
    yaw: np.ndarray  # (P,) float64 rad, body orientation in the robot frame
    stamp: float | None = None  # s, detection time on the scan's clock (None = the scan's time)

    @classmethod
    def from_any(cls, obj: Tracks | Mapping[str, Any]) -> Tracks:
        """A :class:`Tracks` from itself or a mapping with the same keys; raises ``ValueError`` if malformed."""
        if isinstance(obj, Tracks):
            d: Mapping[str, Any] = obj.__dict__
        elif isinstance(obj, Mapping):
            d = obj
        else:
            raise ValueError(f"tracks must be Tracks or a mapping, got {type(obj).__name__}")
        ids = np.asarray(d["ids"]).reshape(-1)
        p = ids.shape[0]
        if ids.dtype.kind not in "iu" and p:
            raise ValueError("tracks.ids must be integers")
        pos = np.asarray(d["pos"], np.float64).reshape(p, 2)
        vel = np.asarray(d["vel"], np.float64).reshape(p, 2)
        height = np.asarray(d["height"], np.float64).reshape(p)
        yaw = np.asarray(d["yaw"], np.float64).reshape(p)
        stamp = d.get("stamp")
        return cls(ids.astype(np.int64), pos, vel, height, yaw, None if stamp is None else float(stamp))

    def take(self, idx: np.ndarray) -> Tracks:
        """The tracks at positions ``idx`` (same stamp)."""
        return Tracks(self.ids[idx], self.pos[idx], self.vel[idx], self.height[idx], self.yaw[idx], self.stamp)


def screen(tracks: Tracks, ti: int, max_range_m: float, max_speed_mps: float
           ) -> tuple[Tracks, int, dict[str, int], str | None]:
    """Drop the unusable tracks (module docstring); ``ti`` is the target's position in ``tracks``.

    Returns ``(kept tracks, the target's position in them, counts, reason)``: counts ``dropped_nonfinite``,
    ``dropped_out_of_range`` and their sum ``dropped_tracks`` (other persons only); reason
    ``target_nonfinite`` / ``target_out_of_range`` when the target itself is unusable (then nothing is dropped).
    """
    finite = (np.isfinite(tracks.pos).all(axis=1) & np.isfinite(tracks.vel).all(axis=1)
              & np.isfinite(tracks.height) & np.isfinite(tracks.yaw))
    with np.errstate(invalid="ignore", over="ignore"):
        near = (np.hypot(tracks.pos[:, 0], tracks.pos[:, 1]) <= max_range_m) & (
            np.hypot(tracks.vel[:, 0], tracks.vel[:, 1]) <= max_speed_mps)
    keep = finite & near
    counts = {"dropped_tracks": 0, "dropped_nonfinite": 0, "dropped_out_of_range": 0}
    if not finite[ti]:
        return tracks, ti, counts, "target_nonfinite"
    if not near[ti]:
        return tracks, ti, counts, "target_out_of_range"
    counts["dropped_nonfinite"] = int((~finite).sum())
    counts["dropped_out_of_range"] = int((finite & ~near).sum())
    counts["dropped_tracks"] = counts["dropped_nonfinite"] + counts["dropped_out_of_range"]
    if keep.all():
        return tracks, ti, counts, None
    idx = np.flatnonzero(keep)
    return tracks.take(idx), int(np.flatnonzero(idx == ti)[0]), counts, None
