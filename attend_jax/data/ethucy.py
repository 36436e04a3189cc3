"""Minimal loader for the ETH/UCY trajectories (obsmat.txt, 0.4 s per frame).

Only what the classifier check needs: per pedestrian, the contiguous runs of annotated positions.
Each ``obsmat.txt`` row is ``frame id pos_x pos_z pos_y v_x v_z v_y`` (m, m/s; z unused).  The folder holds
one sub-folder per scene; ``attend-data ethucy --dest DIR`` (:mod:`attend_jax.data.download`) writes it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FRAME_DT = 0.4  # s between consecutive annotated frames
SCENES = ("seq_eth", "seq_hotel", "zara01", "zara02")
# fallback folder when no --data DIR is given: shared/data/eth_ucy beside the repository checkout
DEFAULT_ROOT = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "eth_ucy"
FALLBACK_LABEL = "../shared/data/eth_ucy"  # how reports name the fallback (relative to the repository)


def has_scenes(root: str | Path) -> bool:
    """Whether ``root`` holds at least one scene folder with an ``obsmat.txt``."""
    return any((Path(root) / sc / "obsmat.txt").is_file() for sc in SCENES)


def find_root(root: str | Path | None = None) -> Path | None:
    """The ETH/UCY data folder.

    ``root`` given: that folder, which must hold at least one of :data:`SCENES` (``<scene>/obsmat.txt``),
    else FileNotFoundError naming it.  ``root`` None: the fallback ``shared/data/eth_ucy`` beside the
    repository, or ``../shared/data/eth_ucy`` from the working directory, if one holds a scene; else None.
    """
    if root is not None:
        if not has_scenes(root):
            scenes = "/, ".join(SCENES)
            raise FileNotFoundError(f"{root}: no ETH/UCY scene folder ({scenes}/ with obsmat.txt); "
                                    f"attend-data ethucy --dest {root} fetches them")
        return Path(root).resolve()
    for cand in (DEFAULT_ROOT, Path(FALLBACK_LABEL)):
        if has_scenes(cand):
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
