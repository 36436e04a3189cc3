"""Minimal loader for the ETH/UCY trajectories in ``shared/data/eth_ucy`` (obsmat.txt, 0.4 s per frame).

Only what the classifier check needs: per pedestrian, the contiguous runs of annotated positions.
Each ``obsmat.txt`` row is ``frame id pos_x pos_z pos_y v_x v_z v_y`` (m, m/s; z unused).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FRAME_DT = 0.4  # s between consecutive annotated frames
SCENES = ("seq_eth", "seq_hotel", "zara01", "zara02")
DEFAULT_ROOT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "eth_ucy"


def find_root(root: str | Path | None = None) -> Path | None:
    """The data folder if it exists (``root`` or ``../shared/data/eth_ucy`` beside the repo), else None."""
    for cand in ([Path(root)] if root is not None else []) + [DEFAULT_ROOT, Path("../shared/data/eth_ucy")]:
        if (cand / SCENES[0] / "obsmat.txt").exists():
            return cand.resolve()
    return None


def load_tracks(scene_dir: str | Path, min_len: int = 3) -> list[np.ndarray]:
    """Contiguous position runs of each pedestrian in one scene.

    Returns a list of float64 arrays (n, 2) in metres, consecutive rows 0.4 s apart; a gap in a
    pedestrian's frames (a missing annotation) splits the track.  Runs shorter than ``min_len`` are dropped.
    """
    m = np.loadtxt(Path(scene_dir) / "obsmat.txt", ndmin=2)
    frames, ids, xy = m[:, 0], m[:, 1].astype(int), m[:, [2, 4]]
    steps = np.diff(np.unique(frames))
    stride = float(np.median(steps)) if len(steps) else 1.0  # frame-number step of one 0.4 s frame
    out: list[np.ndarray] = []
    for pid in np.unique(ids):
        sel = ids == pid
        f, p = frames[sel], xy[sel]
        order = np.argsort(f)
        f, p = f[order], p[order]
        cuts = np.nonzero(np.abs(np.diff(f) - stride) > 0.5 * stride)[0] + 1
        for run in np.split(np.arange(len(f)), cuts):
            if len(run) >= min_len:
                out.append(p[run])
    return out


# -- the replayed crowds (attend_jax.sim.replay) ------------------------------------------------------------


class ObsmatError(ValueError):
    """An obsmat.txt file is malformed.  The message is one line naming the file."""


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


def load_timed_tracks(scene_dir: str | Path) -> tuple[list[tuple[np.ndarray, np.ndarray]], float]:
    """Every contiguous run of every pedestrian with its times: ([(t (n,) [s], positions (n, 2) [m]), ...],
    the recording's length [s]).  Time 0 is the scene's first annotated frame and one frame stride
    (:func:`frame_stride`) is :data:`FRAME_DT`; a missing frame splits a pedestrian's run (as in
    :func:`load_tracks`: it leaves and comes back).  Errors as :func:`read_obsmat`."""
    frames, ids, xy = read_obsmat(scene_dir)
    stride, f0 = frame_stride(frames), frames.min()
    runs = []
    for pid in np.unique(ids):
        sel = ids == pid
        order = np.argsort(frames[sel])
        f, p = frames[sel][order], xy[sel][order]
        cuts = np.nonzero(np.abs(np.diff(f) - stride) > 0.5 * stride)[0] + 1
        runs += [((f[r] - f0) / stride * FRAME_DT, p[r]) for r in np.split(np.arange(len(f)), cuts)]
    return runs, float((frames.max() - f0) / stride * FRAME_DT)
