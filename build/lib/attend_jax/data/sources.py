"""What ``attend-data ethucy`` fetches: every published file with its URL, SHA-256, source and credit, and
per scene how it becomes ``DEST/<scene>/obsmat.txt`` + ``groups.txt`` (see :mod:`attend_jax.data.download`).

The SHA-256 values are those of the files this project was developed and checked on: the ETH scenes' files
as extracted from the EWAP archive, and the OpenTraj files at :data:`OPENTRAJ_COMMIT`.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Remote:
    """One published file."""

    url: str
    filename: str  # name of the downloaded copy in the downloads folder
    sha256: str | None  # hex SHA-256 of the whole file; None where no digest of it is known
    source: str  # who publishes it
    credit: str  # what the publisher asks of users (licence / citation)


@dataclass(frozen=True)
class Member:
    """One file taken from an archive."""

    out_name: str  # file name written in DEST/<scene>/
    path: str  # path inside the archive, matched on its trailing components
    sha256: str | None  # hex SHA-256 of the extracted file; None: copied unchecked


@dataclass(frozen=True)
class ArchiveScene:
    """A scene whose obsmat files are copied out of a .tgz archive."""

    name: str
    archive: Remote
    members: tuple[Member, ...]


@dataclass(frozen=True)
class VspScene:
    """A scene converted from a UCY spline annotation + homography."""

    name: str
    annotation: Remote  # annotation.vsp: splines of (x, y, video frame, gaze) control points, px
    homography: Remote  # H.txt: 3x3, maps (image row, image column, 1) to homogeneous ground metres
    groups: Remote  # groups.txt, copied as is
    # px, (column, row) of the .vsp origin in the image grid H.txt takes; the .vsp y axis points up, so
    # row = origin_row - y and column = x + origin_column
    pixel_origin: tuple[float, float]
    fps: float = 25.0  # video frames per second
    stride: int = 10  # video frames per annotated obsmat frame: 10 / 25 fps = 0.4 s
    frame_base: int = 1  # obsmat frame number of video frame 0 (the published obsmat files count from 1)


Scene = ArchiveScene | VspScene

ETH_CREDIT = ("S. Pellegrini, A. Ess, K. Schindler, L. Van Gool, \"You'll never walk alone: modeling social "
              "behavior for multi-target tracking\", ICCV 2009 (no licence is stated; cite the paper)")
UCY_CREDIT = ("A. Lerner, Y. Chrysanthou, D. Lischinski, \"Crowds by Example\", Computer Graphics Forum "
              "26(3), 2007 (free to use as long as the original uploaders are credited)")
OPENTRAJ_CREDIT = ("J. Amirian et al., \"OpenTraj: Assessing Prediction Complexity in Human Trajectories "
                   "Datasets\", ACCV 2020 (repository under the MIT licence)")
ETH_ARCHIVE = Remote(
    url="https://data.vision.ee.ethz.ch/cvl/aem/ewap_dataset_full.tgz",
    filename="ewap_dataset_full.tgz",
    sha256=None,  # the publisher gives no digest; the extracted files are checked instead
    source="ETH Zurich Computer Vision Lab, ETH Walking Pedestrians (EWAP) dataset",
    credit=ETH_CREDIT,
)
OPENTRAJ_COMMIT = "97ec1d5e1b579f26febeaa9083705952deac338a"  # crowdbotp/OpenTraj, files as of this commit
_OPENTRAJ_RAW = f"https://raw.githubusercontent.com/crowdbotp/OpenTraj/{OPENTRAJ_COMMIT}/datasets/UCY"
# SHA-256 of every checked file (ETH: as extracted from the archive; UCY: the OpenTraj files)
_SHA = {
    "seq_eth/obsmat.txt": "d452ae2185ecb1164c2fdf31e75f6236f4c2ffc02c751a6b2ae921740cbc60d1",
    "seq_eth/groups.txt": "adc0347d1c6d969cd41b429cabca1bf462c0b240357d155ec3a5140a2d674893",
    "seq_hotel/obsmat.txt": "2b8577595204a6b780b80258fd50da35adb7293e3e06ad6f8e1b60965e7dde6e",
    "seq_hotel/groups.txt": "96adeafaf0a4e4e86ed446f5865b990d67554059d5c47a4add4bbaa83cbd801a",
    "zara01/annotation.vsp": "20ddd7a32b249315cdb9420dee07ed61ff2068f7032406dbf9fdf5725c2dc739",
    "zara02/annotation.vsp": "e8498fa91f3d83785ff3a767800b868a6abde82a49711a6a35c516890f281861",
    "zara/H.txt": "2172a470ff902891063c6fb914cc86257d61fbe44711359bf33361263581b8be",  # zara01, 02: one file
    "zara01/groups.txt": "13e43c938e01cd8c3dca4e3144aa0acaf6adfe75c4374bc41bbfbfbc199b3a89",
    "zara02/groups.txt": "8ae568fe9e62bf5be886bce898abda4ce82dd52bf4b09d4d89a4d6b105f1b1f5",
}


def _opentraj(scene: str, name: str, sha256: str, credit: str) -> Remote:
    return Remote(f"{_OPENTRAJ_RAW}/{scene}/{name}", f"{scene}_{name}", sha256,
                  f"UCY Crowds-by-Example, as hosted by the OpenTraj repository ({scene}/{name})", credit)


CATALOGUE: dict[str, Scene] = {
    "seq_eth": ArchiveScene("seq_eth", ETH_ARCHIVE, (
        Member("obsmat.txt", "seq_eth/obsmat.txt", _SHA["seq_eth/obsmat.txt"]),
        Member("groups.txt", "seq_eth/groups.txt", _SHA["seq_eth/groups.txt"]),
        Member("info.txt", "seq_eth/info.txt", None),
    )),
    "seq_hotel": ArchiveScene("seq_hotel", ETH_ARCHIVE, (
        Member("obsmat.txt", "seq_hotel/obsmat.txt", _SHA["seq_hotel/obsmat.txt"]),
        Member("groups.txt", "seq_hotel/groups.txt", _SHA["seq_hotel/groups.txt"]),
        Member("info.txt", "seq_hotel/info.txt", None),
    )),
    "zara01": VspScene(
        "zara01",
        _opentraj("zara01", "annotation.vsp", _SHA["zara01/annotation.vsp"], UCY_CREDIT),
        _opentraj("zara01", "H.txt", _SHA["zara/H.txt"], UCY_CREDIT),
        _opentraj("zara01", "groups.txt", _SHA["zara01/groups.txt"], OPENTRAJ_CREDIT),
        pixel_origin=(360.0, 288.0),  # the centre of the 720x576 video
    ),
    "zara02": VspScene(
        "zara02",
        _opentraj("zara02", "annotation.vsp", _SHA["zara02/annotation.vsp"], UCY_CREDIT),
        _opentraj("zara02", "H.txt", _SHA["zara/H.txt"], UCY_CREDIT),
        _opentraj("zara02", "groups.txt", _SHA["zara02/groups.txt"], OPENTRAJ_CREDIT),
        # The published zara02 obsmat.txt (OpenTraj) puts the origin one image width left of and 50 rows
        # below zara01's: its world frame is zara01's shifted by a constant (1.298, 15.653) m.  Kept so that
        # the converted scene reproduces that file; (360, 288) gives zara01's frame instead.
        pixel_origin=(-360.0, 338.0),
    ),
}


def describe(catalogue: dict[str, Scene] | None = None) -> list[dict[str, str]]:
    """Every file the catalogue fetches: scene, url, sha256 (or 'none published'), source and credit."""
    out = []
    for name, sc in (CATALOGUE if catalogue is None else catalogue).items():
        remotes = [sc.archive] if isinstance(sc, ArchiveScene) else [sc.annotation, sc.homography, sc.groups]
        for r in remotes:
            out.append({"scene": name, "url": r.url, "sha256": r.sha256 or "none published",
                        "source": r.source, "credit": r.credit})
    return out
