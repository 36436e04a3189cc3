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
