"""attend-data ethucy: the UCY spline conversion against hand-computed rows, the ETH archive copy, the
scene writer (kept / --force / nothing half-written), checksums, network errors and the CLI.  No network:
every test passes its own fetcher or patches urllib.

The catalogue-digest test reads the real data folder: ``$ATTEND_ETHUCY_DIR`` if set, else the
``../shared/data/eth_ucy`` fallback; it skips, saying so, when neither holds the scenes.
"""

from __future__ import annotations

import hashlib
import io
import os
import re
import tarfile
import urllib.error
from pathlib import Path

import numpy as np
import pytest

from attend_jax.cli import data as cli_data
from attend_jax.data import download, ethucy, sources
from attend_jax.data.download import DataError
from attend_jax.data.sources import ArchiveScene, Member, Remote, VspScene

# --- a tiny UCY scene: 4 splines, CRLF line ends and the .vsp comments ------------------------------------
VSP = "\r\n".join([
    "4 - the number of splines",
    "3 - Num of control points",
    "0.000000 0.000000 3 90.0 - (2D point, m_id)",
    "100.000000 0.000000 23 90.0 - (2D point, m_id)",
    "100.000000 50.000000 33 0.0 - (2D point, m_id)",
    "2 - Num of control points",
    "0.0 10.0 8 90.0 - (2D point, m_id)",
    "40.0 10.0 28 90.0 - (2D point, m_id)",
    "2 - Num of control points",  # frames 30..31: no 10-frame grid point (3, 13, 23, 33) inside: dropped
    "0.0 0.0 30 90.0",
    "10.0 0.0 31 90.0",
    "2 - Num of control points",  # frames 33..35: one sample, velocity 0
    "0.0 0.0 33 90.0",
    "10.0 0.0 35 90.0",
]) + "\r\n"
# world_x = 0.01 * column, world_y = -0.02 * row; with origin (10, 20): column = x + 10, row = 20 - y
H_TXT = "0.0 0.01 0.0\n-0.02 0.0 0.0\n0.0 0.0 1.0\n"
# hand-computed: frame label = video frame + 1; velocity = backward difference / 0.4 s, first = second's
EXPECTED = np.array([
    # frame id  pos_x pos_z pos_y  v_x  v_z  v_y
    [4, 1, 0.1, 0, -0.4, 1.25, 0, 0.0],
    [14, 1, 0.6, 0, -0.4, 1.25, 0, 0.0],
    [24, 1, 1.1, 0, -0.4, 1.25, 0, 0.0],
    [34, 1, 1.1, 0, 0.6, 0.0, 0, 2.5],
    [14, 2, 0.2, 0, -0.2, 0.5, 0, 0.0],
    [24, 2, 0.4, 0, -0.2, 0.5, 0, 0.0],
    [34, 4, 0.1, 0, -0.4, 0.0, 0, 0.0],
])
GROUPS = "1 2\n\n"


def _remote(url: str, data: bytes | None, name: str) -> Remote:
    sha = None if data is None else hashlib.sha256(data).hexdigest()
    return Remote(url, name, sha, "test", "test credit")


def _tiny_vsp_scene(name: str = "zara01", files: dict[str, bytes] | None = None) -> VspScene:
    f = files if files is not None else {}
    b = {"vsp": VSP.encode(), "h": H_TXT.encode(), "g": GROUPS.encode()}
    f.update({f"https://example.test/{name}/{k}": v for k, v in b.items()})
    return VspScene(name, _remote(f"https://example.test/{name}/vsp", b["vsp"], f"{name}_vsp"),
                    _remote(f"https://example.test/{name}/h", b["h"], f"{name}_h"),
                    _remote(f"https://example.test/{name}/g", b["g"], f"{name}_g"), pixel_origin=(10.0, 20.0))


# --- a tiny ETH archive: two people side by side, walking +x at 1 m/s, 0.7 m apart, a group -------------
def _eth_obsmat(y0: float) -> bytes:
    rows = [[f, pid, 0.4 * k, 0.0, y, 1.0, 0.0, 0.0] for k, f in enumerate((780, 786, 792))
            for pid, y in ((1, y0), (2, y0 + 0.7))]
    return "".join("   " + "   ".join(f"{v:.7e}" for v in r) + "\n" for r in rows).encode()


ETH_FILES = {f"ewap_dataset/{sc}/{n}": d for sc, y0 in (("seq_eth", 0.0), ("seq_hotel", 5.0))
             for n, d in (("obsmat.txt", _eth_obsmat(y0)), ("groups.txt", b"1 2\n"), ("info.txt", b"notes\n"),
                          ("video.avi", b"\0" * 64))}


def _tgz(files: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        for name, data in files.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return buf.getvalue()


def _eth_catalogue(archive: bytes) -> dict:
    rem = _remote("https://example.test/ewap.tgz", None, "ewap.tgz")
    sha = lambda sc, n: hashlib.sha256(ETH_FILES[f"ewap_dataset/{sc}/{n}"]).hexdigest()  # noqa: E731
    return {sc: ArchiveScene(sc, rem, (Member("obsmat.txt", f"{sc}/obsmat.txt", sha(sc, "obsmat.txt")),
                                       Member("groups.txt", f"{sc}/groups.txt", sha(sc, "groups.txt")),
                                       Member("info.txt", f"{sc}/info.txt", None)))
            for sc in ("seq_eth", "seq_hotel")}


class Served:
    """A fetcher serving bytes by URL, counting calls; an URL in ``fail`` raises the download error."""

    def __init__(self, files: dict[str, bytes], fail: tuple[str, ...] = ()):
        self.files, self.fail, self.calls = files, fail, []

    def __call__(self, url: str, path: Path, timeout_s: float) -> None:
        self.calls.append(url)
        if url in self.fail:
            raise DataError(f"{url}: download failed (test)")
        path.write_bytes(self.files[url])


# --- conversion -------------------------------------------------------------------------------------------
def test_vsp_conversion_hand_computed():
    scene = _tiny_vsp_scene()
    splines = download.parse_vsp(VSP)
    assert [len(s) for s in splines] == [3, 2, 2, 2]
    rows = download.vsp_to_obsmat(splines, download.read_homography(H_TXT), scene)
    np.testing.assert_allclose(rows, EXPECTED, atol=1e-12)


def test_vsp_conversion_projective_and_stride():
    # H halves (row, column): w = 2; 5 video frames per sample at 25 fps = 0.2 s
    scene = VspScene("s", *(_remote("u", b"", "f"),) * 3, pixel_origin=(0.0, 0.0), stride=5, frame_base=0)
    spl = download.parse_vsp("1\n2\n4 -6 0 0\n8 -6 10 0\n")
    rows = download.vsp_to_obsmat(spl, np.diag([1.0, 1.0, 2.0]), scene)
    # row = -y = 6, column = x: (3, 2), (3, 3), (3, 4) at frames 0, 5, 10; velocity (0, 0.5 m / 0.2 s)
    np.testing.assert_allclose(rows[:, [0, 2, 4, 5, 7]], [[0, 3, 2, 0, 5], [5, 3, 3, 0, 5], [10, 3, 4, 0, 5]])


def test_obsmat_text_layout():
    # the first line of the published zara01 obsmat.txt, typed by hand
    line = ("   1.000000e+00   1.000000e+00   -2.829260e+00   0.000000e+00   1.895935e+01   0.000000e+00"
            "   0.000000e+00   -1.321524e+00   \n")
    assert download.format_obsmat([[1, 1, -2.82926, 0, 18.95935, 0, 0, -1.321524]]) == line
    np.testing.assert_allclose(np.loadtxt(io.StringIO(download.format_obsmat(EXPECTED))), EXPECTED, rtol=1e-6)


@pytest.mark.parametrize("text,needle", [
    ("", "ends before the number of splines"),
    ("two - splines\n", "line 1: expected the number of splines"),
    ("1\n2\n0 0 0 0\n", "spline 1 ends after 1 of its 2"),
    ("1\n2\n0 0 0 0\n1 1 x 0\n", "line 4: expected 'x y frame gaze'"),
    ("1\n2\n0 0 5 0\n1 1 5 0\n", "non-increasing frames"),
    ("1\n1\n0 0 0 0\n7\n", "line 4: text after the 1 splines"),
])
def test_vsp_errors_name_the_line(text, needle):
    with pytest.raises(DataError, match="^f.vsp") as e:
        download.parse_vsp(text, "f.vsp")
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_homography_errors():
    with pytest.raises(DataError, match=r"H.txt: expected 3 rows of 3 finite numbers, got shape \(2, 3\)"):
        download.read_homography("1 0 0\n0 1 0\n", "H.txt")
    with pytest.raises(DataError, match="H.txt: not a table of numbers"):
        download.read_homography("1 0 0\n0 a 0\n0 0 1\n", "H.txt")


# --- writing scenes ---------------------------------------------------------------------------------------
def test_install_ucy_scene_and_loaders(tmp_path):
    files: dict[str, bytes] = {}
    cat = {"zara01": _tiny_vsp_scene("zara01", files)}
    fetch = Served(files)
    st = download.install(tmp_path / "d", fetcher=fetch, catalogue=cat, log=lambda s: None)
    assert st == {"zara01": "written"}
    out = tmp_path / "d" / "zara01"
    assert sorted(p.name for p in out.iterdir()) == ["groups.txt", "obsmat.txt"]
    np.testing.assert_allclose(np.loadtxt(out / "obsmat.txt"), EXPECTED, atol=5e-7)
    assert (out / "groups.txt").read_text() == GROUPS
    # the loader reads what the writer wrote: pedestrian 1's 4 and 2's 2 positions (min_len 2)
    tracks = ethucy.load_tracks(out, min_len=2)
    assert sorted(len(t) for t in tracks) == [2, 4]
    assert ethucy.find_root(tmp_path / "d") == (tmp_path / "d").resolve()
    assert not [p for p in (tmp_path / "d").iterdir() if p.name.startswith(".")]


def test_install_eth_archive(tmp_path):
    archive = _tgz(ETH_FILES)
    fetch = Served({"https://example.test/ewap.tgz": archive})
    st = download.install(tmp_path, fetcher=fetch, catalogue=_eth_catalogue(archive), log=lambda s: None)
    assert st == {"seq_eth": "written", "seq_hotel": "written"}
    assert fetch.calls == ["https://example.test/ewap.tgz"]  # one download serves both scenes
    for sc in ("seq_eth", "seq_hotel"):
        assert sorted(p.name for p in (tmp_path / sc).iterdir()) == ["groups.txt", "info.txt", "obsmat.txt"]
        for n in ("obsmat.txt", "groups.txt", "info.txt"):
            assert (tmp_path / sc / n).read_bytes() == ETH_FILES[f"ewap_dataset/{sc}/{n}"]
    # the companion-prior loader: each member sees the partner 0.7 m to its left / right (group heading +x)
    from attend_jax.reward.prior import load_eth_ucy_dyads

    off = load_eth_ucy_dyads(tmp_path, min_speed=0.3)
    np.testing.assert_allclose(np.sort(off["y"]), [-0.7] * 6 + [0.7] * 6, atol=1e-6)
    np.testing.assert_allclose(off["x"], 0.0, atol=1e-6)


def test_archive_missing_member_and_bad_archive(tmp_path):
    files = {k: v for k, v in ETH_FILES.items() if k != "ewap_dataset/seq_hotel/groups.txt"}
    archive = _tgz(files)
    cat = _eth_catalogue(archive)
    with pytest.raises(DataError, match="no seq_hotel/groups.txt in the archive"):
        download.install(tmp_path / "a", ["seq_hotel"], catalogue=cat, log=lambda s: None,
                         fetcher=Served({"https://example.test/ewap.tgz": archive}))
    with pytest.raises(DataError, match="not a readable .tgz archive"):
        download.install(tmp_path / "b", ["seq_eth"], catalogue=cat, log=lambda s: None,
                         fetcher=Served({"https://example.test/ewap.tgz": b"junk"}))
    assert not (tmp_path / "a" / "seq_hotel").exists() and not (tmp_path / "b" / "seq_eth").exists()


def test_existing_scene_kept_unless_force(tmp_path):
    files: dict[str, bytes] = {}
    cat = {"zara01": _tiny_vsp_scene("zara01", files)}
    (tmp_path / "zara01").mkdir()
    (tmp_path / "zara01" / "obsmat.txt").write_text("old\n")
    fetch = Served(files)
    logs: list[str] = []
    assert download.install(tmp_path, fetcher=fetch, catalogue=cat, log=logs.append) == {"zara01": "kept"}
    assert fetch.calls == [] and (tmp_path / "zara01" / "obsmat.txt").read_text() == "old\n"
    assert "--force" in logs[0]
    assert download.install(tmp_path, force=True, fetcher=fetch, catalogue=cat, log=logs.append) == {
        "zara01": "written"}
    np.testing.assert_allclose(np.loadtxt(tmp_path / "zara01" / "obsmat.txt"), EXPECTED, atol=5e-7)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["zara01"]  # no .partial / .old folder left


def test_failure_leaves_no_scene_folder(tmp_path):
    files: dict[str, bytes] = {}
    cat = {"zara01": _tiny_vsp_scene("zara01", files)}
    fetch = Served(files, fail=("https://example.test/zara01/g",))
    with pytest.raises(DataError, match="^https://example.test/zara01/g: download failed"):
        download.install(tmp_path, fetcher=fetch, catalogue=cat, log=lambda s: None)
    assert list(tmp_path.iterdir()) == []


def test_checksum_mismatch_and_no_verify(tmp_path):
    files: dict[str, bytes] = {}
    cat = {"zara01": _tiny_vsp_scene("zara01", files)}
    files["https://example.test/zara01/h"] = b"0.0 0.01 0.0\n-0.02 0.0 0.0\n0.0 0.0 2.0\n"  # changed
    with pytest.raises(DataError, match=r"^https://example.test/zara01/h: sha256 [0-9a-f]{64}, expected"):
        download.install(tmp_path / "a", fetcher=Served(files), catalogue=cat, log=lambda s: None)
    download.install(tmp_path / "b", fetcher=Served(files), catalogue=cat, verify=False, log=lambda s: None)
    pos = np.loadtxt(tmp_path / "b" / "zara01" / "obsmat.txt")[:, [2, 4]]
    np.testing.assert_allclose(pos, EXPECTED[:, [2, 4]] / 2.0, atol=5e-7)  # w = 2 halves the positions


def test_downloads_folder_reused(tmp_path):
    files: dict[str, bytes] = {}
    cat = {"zara01": _tiny_vsp_scene("zara01", files)}
    fetch = Served(files)
    download.install(tmp_path / "d", downloads=tmp_path / "dl", fetcher=fetch, catalogue=cat,
                     log=lambda s: None)
    assert len(fetch.calls) == 3 and sorted(p.name for p in (tmp_path / "dl").iterdir()) == [
        "zara01_g", "zara01_h", "zara01_vsp"]
    download.install(tmp_path / "d", force=True, downloads=tmp_path / "dl", fetcher=fetch, catalogue=cat,
                     log=lambda s: None)
    assert len(fetch.calls) == 3  # all three reused: their digests match
    (tmp_path / "dl" / "zara01_h").write_text("corrupt\n")
    download.install(tmp_path / "d", force=True, downloads=tmp_path / "dl", fetcher=fetch, catalogue=cat,
                     log=lambda s: None)
    assert fetch.calls[3:] == ["https://example.test/zara01/h"]  # the corrupt copy is fetched again


def test_unknown_scene(tmp_path):
    with pytest.raises(DataError, match="unknown scene 'zara03'; known: seq_eth, seq_hotel, zara01, zara02"):
        download.install(tmp_path, ["zara03"], fetcher=Served({}), log=lambda s: None)


# --- urllib -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("exc,needle", [
    (urllib.error.URLError("Name or service not known"), "(Name or service not known)"),
    (urllib.error.HTTPError("https://x.test/f", 404, "Not Found", None, None), "(HTTP 404 Not Found)"),
    (TimeoutError("timed out"), "(TimeoutError: timed out)"),
])
def test_fetch_url_errors_name_the_url(tmp_path, monkeypatch, exc, needle):
    def boom(url, timeout):
        raise exc

    monkeypatch.setattr(download.urllib.request, "urlopen", boom)
    with pytest.raises(DataError) as e:
        download.fetch_url("https://x.test/f", tmp_path / "f", 5.0)
    assert str(e.value) == f"https://x.test/f: download failed {needle}"
    assert list(tmp_path.iterdir()) == []


def test_fetch_url_writes_the_body(tmp_path, monkeypatch):
    seen = {}

    def fake(url, timeout):
        seen.update(url=url, timeout=timeout)
        return io.BytesIO(b"payload")

    monkeypatch.setattr(download.urllib.request, "urlopen", fake)
    download.fetch_url("https://x.test/f", tmp_path / "f", 7.0)
    assert (tmp_path / "f").read_bytes() == b"payload" and seen == {"url": "https://x.test/f", "timeout": 7.0}
    assert [p.name for p in tmp_path.iterdir()] == ["f"]


# --- CLI --------------------------------------------------------------------------------------------------
def _zara01_real_urls() -> dict[str, bytes]:
    z = sources.CATALOGUE["zara01"]
    return {z.annotation.url: VSP.encode(), z.homography.url: H_TXT.encode(), z.groups.url: GROUPS.encode()}


def test_cli_checksum_error_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(download, "fetch_url", Served(_zara01_real_urls()))
    with pytest.raises(SystemExit) as e:
        cli_data.main(["ethucy", "--dest", str(tmp_path), "--scenes", "zara01"])
    err = capsys.readouterr().err.strip().splitlines()  # progress lines, then the error
    assert e.value.code == 2 and err[0].startswith("downloading ")
    assert err[-1].startswith(f"error: {sources.CATALOGUE['zara01'].annotation.url}: sha256 ")
    assert [ln for ln in err if ln.startswith("error")] == err[-1:]


def test_cli_no_verify_writes_scene(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(download, "fetch_url", Served(_zara01_real_urls()))
    cli_data.main(["ethucy", "--dest", str(tmp_path), "--scenes", "zara01", "--no-verify"])
    assert capsys.readouterr().out.strip().endswith('{"zara01": "written"}')
    # zara01's own pixel origin (360, 288) instead of the test's (10, 20): a shift of (350 px, 268 rows)
    pos = np.loadtxt(tmp_path / "zara01" / "obsmat.txt")[:, [2, 4]]
    np.testing.assert_allclose(pos, EXPECTED[:, [2, 4]] + [0.01 * 350, -0.02 * 268], atol=5e-7)


def test_cli_network_error_and_usage(tmp_path, monkeypatch, capsys):
    url = sources.CATALOGUE["seq_eth"].archive.url
    monkeypatch.setattr(download, "fetch_url", Served({}, fail=(url,)))
    with pytest.raises(SystemExit) as e:
        cli_data.main(["ethucy", "--dest", str(tmp_path)])
    assert e.value.code == 2 and capsys.readouterr().err.strip().splitlines() == [
        f"downloading {url}", f"error: {url}: download failed (test)"]
    with pytest.raises(SystemExit) as e:
        cli_data.main(["ethucy"])
    assert e.value.code == 2 and "--dest DIR is required" in capsys.readouterr().err
    cli_data.main(["ethucy", "--list"])
    assert sources.CATALOGUE["zara02"].groups.url in capsys.readouterr().out


# --- finding the data -------------------------------------------------------------------------------------
def test_find_root_explicit_and_fallback(tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match=re.escape(f"{tmp_path}: no ETH/UCY scene folder")):
        ethucy.find_root(tmp_path)
    monkeypatch.setattr(ethucy, "DEFAULT_ROOT", tmp_path / "absent")
    monkeypatch.chdir(tmp_path)
    assert ethucy.find_root(None) is None
    from attend_jax.classify import hmm_np, report

    assert "attend-data ethucy" in report.ethucy_check(hmm_np.HmmTables())["skipped"]


def _real_root() -> Path | None:
    env = os.environ.get("ATTEND_ETHUCY_DIR")
    return ethucy.find_root(env) if env else ethucy.find_root(None)


def test_catalogue_digests_match_the_real_files():
    root = _real_root()
    if root is None:
        pytest.skip("no ETH/UCY data: set ATTEND_ETHUCY_DIR or fetch it to ../shared/data/eth_ucy")
    sha = lambda p: hashlib.sha256(p.read_bytes()).hexdigest()  # noqa: E731
    for name, sc in sources.CATALOGUE.items():
        if not (root / name).is_dir():
            continue
        if isinstance(sc, ArchiveScene):
            for m in sc.members:
                if m.sha256 is not None:
                    assert sha(root / name / m.out_name) == m.sha256, (name, m.out_name)
        else:
            assert sha(root / name / "groups.txt") == sc.groups.sha256, name
