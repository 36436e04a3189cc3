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
