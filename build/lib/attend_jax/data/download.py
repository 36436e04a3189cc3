"""Fetch the public ETH (EWAP) and UCY (Crowds-by-Example) pedestrian files into the obsmat layout that
:mod:`attend_jax.data.ethucy` and :func:`attend_jax.reward.prior.load_eth_ucy_dyads` read.

Written per scene: ``DEST/<scene>/obsmat.txt`` (rows ``frame id pos_x pos_z pos_y v_x v_z v_y``, m and
m/s, z unused and 0, 0.4 s between annotated frames), ``groups.txt`` (one group's ids per line) and, for the
ETH scenes, the sequence's own ``info.txt``.

- ``seq_eth``, ``seq_hotel``: copied from the ETH archive ``ewap_dataset_full.tgz`` as published (the
  files are already metric obsmat files); each file is checked against the SHA-256 of the copy this project
  was developed on.
- ``zara01``, ``zara02``: converted from the UCY spline annotation (``annotation.vsp``: control points in
  pixels of a 720x576 video at 25 fps) with a ground-plane homography ``H.txt``; both, and the group labels
  ``groups.txt``, are read from the OpenTraj repository at a pinned commit and checked by SHA-256 (the UCY
  site packs its annotations into RAR archives, which the Python standard library cannot open).
  :func:`vsp_to_obsmat` converts them: piecewise-linear interpolation of each spline at every
  ``stride``-th video frame, pixels to metres through the homography, velocities by backward differences.
  Checked against the published zara01 / zara02 obsmat files: the same rows, positions equal to their
  printed 7 digits (1e-6 m at most), velocities to 1e-7 m/s.

Nothing here touches the network except :func:`fetch_url` (urllib); tests pass their own fetcher.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import shutil
import tarfile
import tempfile
import urllib.error
import urllib.request
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from attend_jax.data.sources import CATALOGUE, ArchiveScene, Remote, Scene, VspScene


class DataError(ValueError):
    """A download, checksum, archive or annotation file failed (one-line message naming the URL or file)."""


Fetcher = Callable[[str, Path, float], None]  # (url, file to write, timeout in s)
Log = Callable[[str], None]


def fetch_url(url: str, path: Path, timeout_s: float) -> None:
    """Download ``url`` to ``path`` with urllib (via ``path.part``, renamed when complete)."""
    part = path.with_name(path.name + ".part")
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as resp, open(part, "wb") as f:
            shutil.copyfileobj(resp, f, length=1 << 20)
    except urllib.error.HTTPError as e:
        part.unlink(missing_ok=True)
        raise DataError(f"{url}: download failed (HTTP {e.code} {e.reason})") from None
    except urllib.error.URLError as e:
        part.unlink(missing_ok=True)
        raise DataError(f"{url}: download failed ({e.reason})") from None
    except (TimeoutError, OSError) as e:
        part.unlink(missing_ok=True)
        raise DataError(f"{url}: download failed ({type(e).__name__}: {e})") from None
    part.replace(path)


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _check(got: str, want: str | None, what: str, verify: bool) -> None:
    if verify and want is not None and got != want:
        raise DataError(f"{what}: sha256 {got}, expected {want} "
                        "(a changed or corrupt file; --no-verify accepts it)")


def obtain(remote: Remote, downloads: Path, fetcher: Fetcher, timeout_s: float, verify: bool,
           log: Log) -> Path:
    """The local copy of ``remote`` in ``downloads``: reused when present and its digest matches, else fetched
    and checked."""
    path = downloads / remote.filename
    if path.is_file() and (remote.sha256 is None or not verify or sha256_file(path) == remote.sha256):
        return path
    log(f"downloading {remote.url}")
    fetcher(remote.url, path, timeout_s)
    _check(sha256_file(path), remote.sha256, remote.url, verify)
    return path


# ---------------------------------------------------------------------------------------------------------
# UCY: spline annotation + homography -> obsmat rows
# ---------------------------------------------------------------------------------------------------------


def parse_vsp(text: str, where: str = "annotation.vsp") -> list[np.ndarray]:
    """The splines of a UCY ``.vsp`` file: a list of (k, 4) float64 arrays of control points
    ``x y frame gaze`` (px from the image centre, y up; video frame; degrees), in file order.

    Format: the spline count, then per spline its control-point count and that many points, one item per
    line; anything after `` - `` on a line is a comment.  Frames must increase within a spline."""
    lines = [(i, ln.split(" - ")[0].split()) for i, ln in enumerate(text.splitlines(), 1)]
    lines = [(i, t) for i, t in lines if t]

    def count(k: int, what: str) -> int:
        if k >= len(lines):
            raise DataError(f"{where}: ends before the {what}")
        i, tok = lines[k]
        try:
            n = int(tok[0])
        except ValueError:
            raise DataError(f"{where} line {i}: expected the {what}, got {' '.join(tok)!r}") from None
        if len(tok) != 1 or n < 0:
            raise DataError(f"{where} line {i}: expected the {what}, got {' '.join(tok)!r}")
        return n

    n_splines, k, out = count(0, "number of splines"), 1, []
    for s in range(n_splines):
        n = count(k, f"control-point count of spline {s + 1}")
        pts = []
        for i, tok in lines[k + 1:k + 1 + n]:
            try:
                if len(tok) != 4:
                    raise ValueError
                pts.append([float(v) for v in tok])
            except ValueError:
                got = " ".join(tok)
                raise DataError(f"{where} line {i}: expected 'x y frame gaze', got {got!r}") from None
        if len(pts) < n:
            raise DataError(f"{where}: spline {s + 1} ends after {len(pts)} of its {n} control points")
        p = np.asarray(pts, dtype=np.float64).reshape(n, 4)
        if n == 0 or np.any(np.diff(p[:, 2]) <= 0):
            raise DataError(f"{where}: spline {s + 1} (line {lines[k][0]}) has no points or "
                            "non-increasing frames")
        out.append(p)
        k += 1 + n
    if k != len(lines):
        raise DataError(f"{where} line {lines[k][0]}: text after the {n_splines} splines the header "
                        "announces")
    return out


def read_homography(text: str, where: str = "H.txt") -> np.ndarray:
    """A 3x3 homography from whitespace-separated text (three rows of three numbers)."""
    try:
        h = np.array([[float(v) for v in ln.split()] for ln in text.splitlines() if ln.strip()])
    except ValueError:
        raise DataError(f"{where}: not a table of numbers") from None
    if h.shape != (3, 3) or not np.all(np.isfinite(h)):
        raise DataError(f"{where}: expected 3 rows of 3 finite numbers, got shape {h.shape}")
    return h


def vsp_to_obsmat(splines: Sequence[np.ndarray], homography: np.ndarray, scene: VspScene) -> np.ndarray:
    """obsmat rows (n, 8) ``frame id pos_x 0 pos_y v_x 0 v_y``, sorted by id then frame.

    Pedestrian ``i`` (from 1) is the i-th spline.  The sampling grid is every ``scene.stride``-th video
    frame from the scene's first annotated frame (the earliest first control point of any spline); each
    spline is sampled, piecewise linearly between its control points, at the grid frames within its own
    first and last control point, and written with frame number ``video frame + scene.frame_base``.  A
    pixel ``(x, y)`` maps to the ground through ``homography @ (origin_row - y, x + origin_column, 1)``.
    Velocity: the backward difference over ``stride / fps`` seconds; a track's first sample takes its
    second's (0 for a one-sample track).
    """
    if not splines:
        return np.zeros((0, 8))
    col0, row0 = scene.pixel_origin
    dt = scene.stride / scene.fps  # s between annotated frames
    f0 = min(float(s[0, 2]) for s in splines)
    rows = []
    for pid, s in enumerate(splines, 1):
        k0 = int(np.ceil((s[0, 2] - f0) / scene.stride - 1e-9))
        k1 = int(np.floor((s[-1, 2] - f0) / scene.stride + 1e-9))
        if k1 < k0:
            continue  # the spline lies between two grid frames
        f = f0 + scene.stride * np.arange(k0, k1 + 1)
        x, y = np.interp(f, s[:, 2], s[:, 0]), np.interp(f, s[:, 2], s[:, 1])
        q = homography @ np.stack([row0 - y, x + col0, np.ones_like(x)])
        p = (q[:2] / q[2]).T  # (n, 2) m
        v = np.zeros_like(p)
        if len(p) > 1:
            v[1:] = np.diff(p, axis=0) / dt
            v[0] = v[1]
        z = np.zeros(len(f))
        rows.append(np.column_stack([f + scene.frame_base, np.full(len(f), pid), p[:, 0], z, p[:, 1],
                                     v[:, 0], z, v[:, 1]]))
    return np.concatenate(rows) if rows else np.zeros((0, 8))


def format_obsmat(rows: np.ndarray) -> str:
    """obsmat text in the published files' layout: every value ``%e``, three spaces before each."""
    return "".join("".join(f"   {v:e}" for v in r) + "   \n" for r in np.asarray(rows, dtype=np.float64))


def check_groups(text: str, where: str) -> None:
    for i, ln in enumerate(text.splitlines(), 1):
        for tok in ln.split():
            try:
                float(tok)
            except ValueError:
                raise DataError(f"{where} line {i}: {tok!r} is not a pedestrian id") from None


# ---------------------------------------------------------------------------------------------------------
# writing the scenes
# ---------------------------------------------------------------------------------------------------------


def _read_text(path: Path, where: str) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise DataError(f"{where}: not a UTF-8 text file") from None


def _archive_files(scene: ArchiveScene, archive: Path, verify: bool) -> dict[str, bytes]:
    """The scene's members, read (never extracted to disk) from the archive and checked."""
    want = {m.path.strip("/"): m for m in scene.members}
    found: dict[str, bytes] = {}
    try:
        with tarfile.open(archive, "r:*") as tar:
            for info in tar:
                if not info.isfile():
                    continue
                name = info.name.replace("\\", "/").strip("/")
                for suffix, m in want.items():
                    if (name == suffix or name.endswith("/" + suffix)) and m.out_name not in found:
                        fobj = tar.extractfile(info)
                        if fobj is not None:
                            found[m.out_name] = fobj.read()
    except (tarfile.TarError, EOFError, OSError) as e:
        raise DataError(f"{archive}: not a readable .tgz archive ({e}); delete it and download "
                        "again") from None
    for m in scene.members:
        if m.out_name not in found:
            raise DataError(f"{archive}: no {m.path} in the archive ({scene.archive.url})")
        got = hashlib.sha256(found[m.out_name]).hexdigest()
        _check(got, m.sha256, f"{scene.archive.url} {m.path}", verify)
    return found


def _vsp_files(scene: VspScene, paths: dict[str, Path]) -> dict[str, bytes]:
    splines = parse_vsp(_read_text(paths["annotation"], scene.annotation.url), scene.annotation.url)
    h = read_homography(_read_text(paths["homography"], scene.homography.url), scene.homography.url)
    groups = _read_text(paths["groups"], scene.groups.url)
    check_groups(groups, scene.groups.url)
    obsmat = format_obsmat(vsp_to_obsmat(splines, h, scene))
    return {"obsmat.txt": obsmat.encode(), "groups.txt": groups.encode()}


def _write_scene(dest: Path, name: str, files: dict[str, bytes], force: bool) -> None:
    """Write DEST/<name>/ in one rename: a half-written scene folder is never left behind."""
    dest.mkdir(parents=True, exist_ok=True)
    tmp = dest / f".{name}.{secrets.token_hex(4)}.partial"  # mkdir, not mkdtemp: it gets the umask's mode
    tmp.mkdir()
    try:
        for fname, data in files.items():
            (tmp / fname).write_bytes(data)
        target, old = dest / name, None
        if target.exists() or target.is_symlink():
            if not force:
                raise DataError(f"{target}: exists (--force replaces it)")
            old = dest / f".{name}.{secrets.token_hex(4)}.old"
            os.replace(target, old)
        try:
            os.replace(tmp, target)
        except OSError:
            if old is not None:
                os.replace(old, target)  # put the previous scene back
            raise
        if old is not None:
            if old.is_dir() and not old.is_symlink():
                shutil.rmtree(old)
            else:
                old.unlink()
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


def install(
    dest: str | Path,
    scenes: Sequence[str] | None = None,
    force: bool = False,
    downloads: str | Path | None = None,
    fetcher: Fetcher | None = None,
    verify: bool = True,
    timeout_s: float = 60.0,  # s, network timeout of each read
    log: Log = print,
    catalogue: dict[str, Scene] | None = None,
) -> dict[str, str]:
    """Fetch, check, convert and write ``scenes`` (default: all) under ``dest``; returns {scene: status}.

    A scene folder that already exists is kept (status ``"kept"``) unless ``force``.  ``downloads``: a folder
    that keeps the downloaded files and whose files are reused when their digests match (default: a
    temporary folder, deleted afterwards; put hand-downloaded files there to install offline).  ``fetcher``:
    ``(url, path, timeout_s)``, default :func:`fetch_url`.  ``verify=False`` accepts files whose SHA-256
    differs from the catalogue's.
    """
    cat = CATALOGUE if catalogue is None else catalogue
    names = list(cat) if scenes is None else list(dict.fromkeys(scenes))
    unknown = [n for n in names if n not in cat]
    if unknown:
        raise DataError(f"unknown scene {unknown[0]!r}; known: {', '.join(cat)}")
    dest = Path(dest)
    if dest.exists() and not dest.is_dir():
        raise DataError(f"{dest}: exists and is not a folder")
    fetch = fetcher if fetcher is not None else fetch_url
    status: dict[str, str] = {}
    todo = []
    for n in names:
        if (dest / n).exists() and not force:
            log(f"{n}: {dest / n} exists, kept (--force replaces it)")
            status[n] = "kept"
        else:
            todo.append(n)
    if not todo:
        return status
    with tempfile.TemporaryDirectory(prefix="attend-data-") as tmp:
        dl = Path(downloads) if downloads is not None else Path(tmp)
        dl.mkdir(parents=True, exist_ok=True)
        for n in todo:
            sc = cat[n]
            get = lambda r: obtain(r, dl, fetch, timeout_s, verify, log)  # noqa: E731
            if isinstance(sc, ArchiveScene):
                files = _archive_files(sc, get(sc.archive), verify)
            else:
                files = _vsp_files(sc, {"annotation": get(sc.annotation), "homography": get(sc.homography),
                                        "groups": get(sc.groups)})
            _write_scene(dest, n, files, force)
            rows = files["obsmat.txt"].count(b"\n")
            log(f"{n}: wrote {dest / n} ({rows} observations)")
            status[n] = "written"
    return status
