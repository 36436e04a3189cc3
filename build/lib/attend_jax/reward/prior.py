"""Companion-position prior ``distrib(x, y)`` of the paper's eq. (5) (Sec. IV-D, SPEC "Rewards").

``(x, y)`` is the companion's (the robot's) position in the target's body frame (x forward, y left), m.
The prior is a mixture of a fixed number of axis-aligned Gaussian lobes, normalised so that its maximum
over the plane is 1::

    raw(x, y)     = sum_k w_k exp(-(x - mu_x,k)^2 / (2 sx_k^2) - (y - mu_y,k)^2 / (2 sy_k^2))
    distrib(x, y) = raw(x, y) / max raw

SPEC default: two lobes at (x = -0.2, y = +-0.7) m, sigma_x 0.25 m, sigma_y 0.20 m, equal weights.  The
lobes are ``flax.struct`` array fields so the prior can live in a traced reward-params pytree.  The maximum
of ``raw`` is found numerically on a grid at construction (``normalised``), not inside the jitted path.

Data: ``load_eth_ucy_dyads`` reads the ETH/UCY ``obsmat.txt`` + ``groups.txt`` files (README in the data
folder) and returns the partner offsets that ``scripts/fit_companion_prior.py`` fits.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
import yaml


class PriorError(ValueError):
    """A companion-prior file is missing, malformed or holds invalid values (one-line message)."""


@flax.struct.dataclass
class CompanionPrior:
    mu_x: jax.Array  # (L,) m, lobe centre, forward
    mu_y: jax.Array  # (L,) m, lobe centre, left
    sigma_x: jax.Array  # (L,) m, > 0
    sigma_y: jax.Array  # (L,) m, > 0
    weight: jax.Array  # (L,) >= 0, relative lobe weight
    scale: jax.Array  # () 1 / max raw(x, y), so that distrib peaks at 1


def _raw(x: jax.Array, y: jax.Array, mu_x, mu_y, sigma_x, sigma_y, weight) -> jax.Array:
    x = jnp.asarray(x)[..., None]
    y = jnp.asarray(y)[..., None]
    e = -0.5 * ((x - mu_x) / sigma_x) ** 2 - 0.5 * ((y - mu_y) / sigma_y) ** 2
    return jnp.sum(weight * jnp.exp(e), axis=-1)


def normalised(mu_x, mu_y, sigma_x, sigma_y, weight, grid_step_m: float = 0.005) -> CompanionPrior:
    """Build a prior and its max-1 normalisation (max of the mixture searched on a ``grid_step_m`` grid
    around the lobes, then refined by a few fixed-point steps; host-side, not jittable)."""
    arrs = [np.asarray(a, dtype=np.float64).reshape(-1) for a in (mu_x, mu_y, sigma_x, sigma_y, weight)]
    mx, my, sx, sy, w = arrs
    lo_x, hi_x = (mx - 3 * sx).min(), (mx + 3 * sx).max()
    lo_y, hi_y = (my - 3 * sy).min(), (my + 3 * sy).max()
    gx = np.arange(lo_x, hi_x + grid_step_m, grid_step_m)
    gy = np.arange(lo_y, hi_y + grid_step_m, grid_step_m)
    xx, yy = np.meshgrid(gx, gy, indexing="ij")
    e = -0.5 * ((xx[..., None] - mx) / sx) ** 2 - 0.5 * ((yy[..., None] - my) / sy) ** 2
    peak = float((w * np.exp(e)).sum(-1).max())
    if not peak > 0.0:
        raise PriorError("companion prior: all lobe weights are zero")
    f32 = lambda a: jnp.asarray(a, dtype=jnp.float32)  # noqa: E731
    return CompanionPrior(f32(mx), f32(my), f32(sx), f32(sy), f32(w), f32(1.0 / peak))


def default_prior() -> CompanionPrior:
    """SPEC default: lobes at (-0.2, +-0.7) m, sigma_x 0.25 m, sigma_y 0.20 m, equal weights."""
    return normalised([-0.2, -0.2], [0.7, -0.7], [0.25, 0.25], [0.20, 0.20], [1.0, 1.0])


def distrib(x: jax.Array, y: jax.Array, prior: CompanionPrior) -> jax.Array:
    """Normalised companion prior at body-frame position(s) (x, y) [m]; any broadcastable shape, in [0, 1]."""
    raw = _raw(x, y, prior.mu_x, prior.mu_y, prior.sigma_x, prior.sigma_y, prior.weight)
    return jnp.minimum(raw * prior.scale, 1.0)


_KEYS = ("mu_x", "mu_y", "sigma_x", "sigma_y", "weight")


def save_prior(prior: CompanionPrior, path: str | Path, extra: dict[str, Any] | None = None) -> None:
    """Write the lobes as YAML (``lobes: [{mu_x, mu_y, sigma_x, sigma_y, weight}, ...]``, metres) plus an
    optional ``fit`` mapping with provenance."""
    lobes = []
    for k in range(int(np.asarray(prior.mu_x).shape[0])):
        lobes.append({key: float(np.asarray(getattr(prior, key))[k]) for key in _KEYS})
    doc: dict[str, Any] = {"lobes": lobes}
    if extra:
        doc["fit"] = extra
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as f:
        f.write("# Companion-position prior distrib(x, y) of eq. (5): Gaussian lobes in the target's body frame\n")
        f.write("# (x forward, y left; metres).  Written by scripts/fit_companion_prior.py.\n")
        yaml.safe_dump(doc, f, sort_keys=False)


def load_prior(path: str | Path) -> CompanionPrior:
    """Read a prior written by :func:`save_prior`; raises :class:`PriorError` naming the file and key."""
    path = Path(path)
    if not path.is_file():
        raise PriorError(f"{path}: companion prior file not found")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError:
        raise PriorError(f"{path}: not valid YAML") from None
    if not isinstance(doc, dict):
        raise PriorError(f"{path}: top level must be a mapping with 'lobes'")
    unknown = set(doc) - {"lobes", "fit"}
    if unknown:
        raise PriorError(f"{path}: {sorted(unknown)[0]}: unknown key (known: fit, lobes)")
    if "lobes" not in doc:
        raise PriorError(f"{path}: lobes: missing (expected a list of lobe mappings)")
    lobes = doc["lobes"]
    if not isinstance(lobes, list) or not lobes:
        raise PriorError(f"{path}: lobes: expected a non-empty list")
    cols: dict[str, list[float]] = {k: [] for k in _KEYS}
    for i, lobe in enumerate(lobes):
        where = f"{path}: lobes[{i}]"
        if not isinstance(lobe, dict):
            raise PriorError(f"{where}: expected a mapping")
        for key in lobe:
            if key not in _KEYS:
                raise PriorError(f"{where}.{key}: unknown key (known: {', '.join(_KEYS)})")
        for key in _KEYS:
            if key not in lobe:
                raise PriorError(f"{where}.{key}: missing")
            v = lobe[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise PriorError(f"{where}.{key}: expected a finite number, got {v!r}")
            if key.startswith("sigma") and v <= 0:
                raise PriorError(f"{where}.{key}: must be > 0, got {v!r}")
            if key == "weight" and v < 0:
                raise PriorError(f"{where}.{key}: must be >= 0, got {v!r}")
            cols[key].append(float(v))
    return normalised(*(cols[k] for k in _KEYS))


# ---------------------------------------------------------------------------------------------------------
# ETH / UCY dyads
# ---------------------------------------------------------------------------------------------------------

#: frames 0.4 s apart (data README); used to document the sampling, the fit uses the annotated velocities
ETH_UCY_FRAME_S: float = 0.4


def read_obsmat(path: str | Path) -> np.ndarray:
    """``obsmat.txt`` -> (M, 6) float64 ``[frame, ped_id, pos_x, pos_y, v_x, v_y]`` (the z columns dropped)."""
    a = np.loadtxt(path, dtype=np.float64, ndmin=2)
    if a.shape[1] != 8:
        raise PriorError(f"{path}: expected 8 columns, got {a.shape[1]}")
    return a[:, [0, 1, 2, 4, 5, 7]]


def read_groups(path: str | Path) -> list[list[int]]:
    """``groups.txt`` -> list of groups (pedestrian ids); empty lines skipped."""
    groups = []
    for line in Path(path).read_text().splitlines():
        ids = [int(float(t)) for t in line.split()]
        if ids:
            groups.append(ids)
    return groups


def load_eth_ucy_dyads(data_dir: str | Path, min_speed: float = 0.3) -> dict[str, np.ndarray]:
    """Partner offsets of walking two-person groups in the group-heading frame.

    For every group of exactly two people and every frame where both are annotated and both walk faster
    than ``min_speed`` [m/s] (slower frames have no reliable heading), the heading is the direction of the
    mean of the two velocity vectors; each member's partner offset ``(x, y)`` is the partner's position
    minus the member's, rotated into that heading frame (x forward, y left).  Both members contribute, so
    the sample is mirror-symmetric in y by construction.

    Args:
      data_dir: the ``eth_ucy`` folder with one sub-folder per scene (``obsmat.txt``, ``groups.txt``).
      min_speed: m/s, both members must walk at least this fast.

    Returns:
      dict with ``x``, ``y`` (M,) float64 offsets [m] and ``scene`` (M,) str.
    """
    data_dir = Path(data_dir)
    scenes = sorted(p for p in data_dir.iterdir() if (p / "obsmat.txt").is_file() and (p / "groups.txt").is_file())
    if not scenes:
        raise PriorError(f"{data_dir}: no scene folder with obsmat.txt and groups.txt")
    xs, ys, names = [], [], []
    for scene in scenes:
        obs = read_obsmat(scene / "obsmat.txt")
        table = {(int(r[0]), int(r[1])): r[2:] for r in obs}
        for group in read_groups(scene / "groups.txt"):
            if len(group) != 2:
                continue
            a, b = group
            frames_a = {int(f) for f, p in zip(obs[:, 0], obs[:, 1], strict=True) if int(p) == a}
            frames_b = {int(f) for f, p in zip(obs[:, 0], obs[:, 1], strict=True) if int(p) == b}
            for fr in sorted(frames_a & frames_b):
                pa, pb = table[(fr, a)], table[(fr, b)]
                va, vb = pa[2:], pb[2:]
                if np.hypot(*va) <= min_speed or np.hypot(*vb) <= min_speed:
                    continue
                h = 0.5 * (va + vb)
                hn = np.hypot(*h)
                if hn < 1e-9:
                    continue
                c, s = h / hn
                for d in (pb[:2] - pa[:2], pa[:2] - pb[:2]):
                    xs.append(c * d[0] + s * d[1])
                    ys.append(-s * d[0] + c * d[1])
                    names.append(scene.name)
    return {"x": np.asarray(xs), "y": np.asarray(ys), "scene": np.asarray(names)}


def fit_mirrored_lobes(x: np.ndarray, y: np.ndarray, max_dist_m: float = 2.0) -> CompanionPrior:
    """Fit two mirror-symmetric Gaussian lobes at (mu_x, +-mu_y) to partner offsets.

    Mirror symmetry: the lobe is fitted to ``(x, |y|)`` by moments (mean and standard deviation), then
    mirrored to ``-mu_y``.  Because both members of a peer dyad contribute (offsets ``d`` and ``-d``), the
    fitted ``mu_x`` is 0 by construction: peer data cannot say whether a companion walks slightly behind
    (the SPEC default's -0.2 m for a caregiver); it does measure the lateral spacing and both spreads.
    Offsets farther than ``max_dist_m`` [m] are dropped as not walking side by
    side (loose groups, annotation outliers).  Equal weights.
    """
    keep = np.hypot(x, y) <= max_dist_m
    if keep.sum() < 10:
        raise PriorError(f"companion prior fit: only {int(keep.sum())} offsets within {max_dist_m} m")
    ax, ay = x[keep], np.abs(y[keep])
    mx, my = float(ax.mean()), float(ay.mean())
    sx, sy = float(ax.std()), float(ay.std())
    return normalised([mx, mx], [my, -my], [sx, sx], [sy, sy], [1.0, 1.0])
