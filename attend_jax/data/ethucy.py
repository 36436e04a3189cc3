"""Minimal loader for the ETH/UCY trajectories in ``shared/data/eth_ucy`` (obsmat.txt, 0.4 s per frame).

Per pedestrian, the contiguous runs of annotated positions (the classifier check, :func:`load_tracks`), and
the same runs with their times (the replayed crowds of :mod:`attend_jax.sim.replay`, :func:`load_timed_tracks`).
Each ``obsmat.txt`` row is ``frame id pos_x pos_z pos_y v_x v_z v_y`` (m, m/s; z unused).  Frame numbers step
by a fixed stride per sequence (the median step between annotated frames); one stride is 0.4 s.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

FRAME_DT = 0.4  # s between consecutive annotated frames
SCENES = ("seq_eth", "seq_hotel", "zara01", "zara02")
DEFAULT_ROOT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "eth_ucy"
ROOT_ENV = "ATTEND_ETH_UCY"  # environment variable naming the data folder


class ObsmatError(ValueError):
    """An obsmat.txt file is malformed.  The message is one line naming the file."""


def find_root(root: str | Path | None = None) -> Path | None:
    """The data folder if it exists: ``root``, ``$ATTEND_ETH_UCY``, ``../shared/data/eth_ucy`` beside the repo
    or beside one of its parent folders (a git worktree), or relative to the working directory; else None."""
    env = os.environ.get(ROOT_ENV)
    above = [p / "shared" / "data" / "eth_ucy" for p in Path(__file__).resolve().parents[2:]]
    cands = ([Path(root)] if root is not None else []) + ([Path(env)] if env else []) + [DEFAULT_ROOT, *above,
                                                                                        Path("../shared/data/eth_ucy")]
    for cand in cands:
        if (cand / SCENES[0] / "obsmat.txt").exists():
            return cand.resolve()
    return None


def read_obsmat(scene_dir: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frames (n,) float64, ids (n,) int64, positions (n, 2) float64 [m]) of a scene's ``obsmat.txt``.

    Raises FileNotFoundError when the folder has none and :class:`ObsmatError` (one line) when it is not an
    8-column numeric table with finite values, is empty, or lists a pedestrian twice in one frame."""
    path = Path(scene_dir) / "obsmat.txt"
    if not path.is_file():
        raise FileNotFoundError(f"{scene_dir}: no obsmat.txt here (expected an ETH/UCY scene folder)")
    try:
        m = np.loadtxt(path, ndmin=2)
    except ValueError as e:
        raise ObsmatError(f"{path}: not a numeric table ({str(e).splitlines()[0]})") from None
    if m.size == 0:
        raise ObsmatError(f"{path}: no observations")
    if m.shape[1] != 8:
        raise ObsmatError(f"{path}: expected 8 columns (frame id pos_x pos_z pos_y v_x v_z v_y), got {m.shape[1]}")
    if not np.isfinite(m).all():
        raise ObsmatError(f"{path}: non-finite value in row {int(np.nonzero(~np.isfinite(m).all(1))[0][0]) + 1}")
    frames, ids = m[:, 0], m[:, 1].astype(np.int64)
    if len(np.unique(np.stack([frames, ids], 1), axis=0)) != len(m):
        raise ObsmatError(f"{path}: a pedestrian id appears twice in one frame")
    return frames, ids, m[:, [2, 4]]


def frame_stride(frames: np.ndarray) -> float:
    """The frame-number step of one 0.4 s frame: the median step between consecutive annotated frames."""
    steps = np.diff(np.unique(frames))
    return float(np.median(steps)) if len(steps) else 1.0


def _runs(frames: np.ndarray, ids: np.ndarray, xy: np.ndarray, stride: float
          ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per pedestrian and contiguous run (split where a frame is missing): (frames (n,), positions (n, 2))."""
    out = []
    for pid in np.unique(ids):
        sel = ids == pid
        order = np.argsort(frames[sel])
        f, p = frames[sel][order], xy[sel][order]
        cuts = np.nonzero(np.abs(np.diff(f) - stride) > 0.5 * stride)[0] + 1
        out += [(f[run], p[run]) for run in np.split(np.arange(len(f)), cuts)]
    return out


def load_tracks(scene_dir: str | Path, min_len: int = 3) -> list[np.ndarray]:
    """Contiguous position runs of each pedestrian in one scene.

    Returns a list of float64 arrays (n, 2) in metres, consecutive rows 0.4 s apart; a gap in a
    pedestrian's frames (a missing annotation) splits the track.  Runs shorter than ``min_len`` are dropped.
    """
    frames, ids, xy = read_obsmat(scene_dir)
    return [p for _, p in _runs(frames, ids, xy, frame_stride(frames)) if len(p) >= min_len]


def load_timed_tracks(scene_dir: str | Path) -> tuple[list[tuple[np.ndarray, np.ndarray]], float]:
    """Every contiguous run of every pedestrian with its times: ([(t (n,) [s], positions (n, 2) [m]), ...],
    the recording's length [s]).  Time 0 is the scene's first annotated frame; one frame stride is
    :data:`FRAME_DT`.  A missing frame splits a pedestrian's run (it leaves and comes back)."""
    frames, ids, xy = read_obsmat(scene_dir)
    stride, f0 = frame_stride(frames), frames.min()
    runs = [((f - f0) / stride * FRAME_DT, p) for f, p in _runs(frames, ids, xy, stride)]
    return runs, float((frames.max() - f0) / stride * FRAME_DT)
