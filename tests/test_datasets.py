"""``dbnimit data fetch pbdlib``: download from a local HTTP mirror (no network), checksums, resume,
corrupt files refused, offline install from a folder or archive, and the conversion of the real files."""

from __future__ import annotations

import http.server
import shutil
import tarfile
import threading
from pathlib import Path

import numpy as np
import pytest

from dbnimit import pbdlib
from dbnimit.cli import main
from dbnimit.datasets import pbdlib_source as src
from dbnimit.datasets.download import download, sha256_of
from dbnimit.errors import ConfigError, DataError

FIXTURE = Path(__file__).parent / "data" / "pbdlib"
LETTERS = "AG"                 # the letters whose upstream files the fixture holds


class _Mirror(http.server.BaseHTTPRequestHandler):
    """Serves FIXTURE with Range support; ``cut_after`` bytes per response then drops the connection,
    ``corrupt`` flips a byte of every file served; every request's Range header is recorded."""

    root: Path = FIXTURE
    cut_after: int | None = None
    corrupt = False
    ranges: list = []

    def do_GET(self):
        path = self.root / self.path.lstrip("/")
        if not path.is_file():
            self.send_error(404)
            return
        data = bytearray(path.read_bytes())
        if self.corrupt:
            data[len(data) // 2] ^= 0xFF
        start = 0
        header = self.headers.get("Range")
        type(self).ranges.append(header)
        if header:
            start = int(header.removeprefix("bytes=").split("-")[0])
            if start >= len(data):
                self.send_error(416)
                return
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        else:
            self.send_response(200)
        body = bytes(data[start:])
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if self.cut_after is not None:
            body = body[:self.cut_after]
        self.wfile.write(body)

    def log_message(self, *args):
        pass


@pytest.fixture
def mirror():
    handler = type("Handler", (_Mirror,), {"ranges": [], "cut_after": None, "corrupt": False})
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield handler, f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()


def test_pinned_checksums_are_those_of_the_fixture_files():
    for path in (src.REACH_TARGET, "pbdlib/data/2Dletters/A.mat", "pbdlib/data/2Dletters/G.mat"):
        sha, size = src.FILES[path]
        assert sha256_of(FIXTURE / path) == sha
        assert (FIXTURE / path).stat().st_size == size


def test_fetch_from_mirror_converts_to_the_documented_format(mirror, tmp_path):
    handler, url = mirror
    assert main(["data", "fetch", "pbdlib", "--mirror", url, "--cache", str(tmp_path), "--letters", LETTERS,
                 "--quiet"]) == 0
    folder = tmp_path / "pbdlib"
    assert src.is_complete(folder)
    reach = pbdlib.load_reach_target(folder / "reach_target")
    # lengths and first sample read independently from the upstream file (20 Hz GUI recording)
    assert [d.length for d in reach] == [72, 80, 82, 90, 92, 78, 86, 83, 84]
    np.testing.assert_allclose(reach[0].effector.position[0], [-9.07933298, -36.7361371], atol=1e-8)
    np.testing.assert_allclose(reach[0].t[:3], [0.0, 0.05, 0.1])
    letters = pbdlib.load_letters(folder / "letters")
    assert sorted({d.metadata["letter"] for d in letters}) == ["A", "G"]
    assert sum(d.metadata["letter"] == "A" for d in letters) == 10 and letters[0].length == 200
    np.testing.assert_allclose(letters[0].effector.position[0], [-7.73480663, -8.0910683], atol=1e-8)
    # a second fetch finds every file verified in place and asks the server for nothing
    before = len(handler.ranges)
    src.fetch(tmp_path, letters=LETTERS, mirror=url, progress=False)
    assert len(handler.ranges) == before


def test_interrupted_download_resumes_where_it_stopped(mirror, tmp_path):
    handler, url = mirror
    sha, size = src.FILES[src.REACH_TARGET]
    dest = tmp_path / "reach_target.npy"
    handler.cut_after = 40_000
    with pytest.raises(DataError, match="run the command again to resume"):
        download(url + src.REACH_TARGET, dest, sha, size, progress=False)
    part = dest.with_name(dest.name + ".part")
    assert part.stat().st_size == 40_000 and not dest.exists()
    handler.cut_after = None
    download(url + src.REACH_TARGET, dest, sha, size, progress=False)
    assert handler.ranges == [None, "bytes=40000-"]          # the second request asked only for the rest
    assert sha256_of(dest) == sha and not part.exists()


def test_corrupt_file_is_refused_and_removed(mirror, tmp_path):
    handler, url = mirror
    handler.corrupt = True
    with pytest.raises(DataError, match="checksum mismatch"):
        src.fetch(tmp_path, letters="A", mirror=url, progress=False)
    raw = tmp_path / "downloads" / "pbdlib" / src.COMMIT / src.REACH_TARGET
    assert not raw.exists() and not raw.with_name(raw.name + ".part").exists()
    assert not src.is_complete(tmp_path / "pbdlib")


def test_missing_file_on_the_mirror_is_a_clear_error(mirror, tmp_path):
    _, url = mirror
    with pytest.raises(DataError, match="HTTP 404"):
        src.fetch(tmp_path, letters="B", mirror=url, progress=False)   # B.mat is not in the fixture


def test_offline_install_from_folder_and_archive(tmp_path):
    from_folder = src.fetch(tmp_path / "a", letters=LETTERS, source=FIXTURE, progress=False)
    archive = tmp_path / "pbdlib-python.tar.gz"
    with tarfile.open(archive, "w:gz") as tar:
        tar.add(FIXTURE / "pbdlib", arcname=f"pbdlib-python-{src.COMMIT}/pbdlib")
    from_archive = src.fetch(tmp_path / "b", letters="A", source=archive, progress=False)
    zipped = Path(shutil.make_archive(str(tmp_path / "pbdlib-python"), "zip", FIXTURE))
    from_zip = src.fetch(tmp_path / "c", letters="G", source=zipped, progress=False)
    a = np.load(from_folder / "letters" / "A.npz")
    b = np.load(from_archive / "letters" / "A.npz")
    np.testing.assert_array_equal(a["pos"], b["pos"])
    assert not (from_archive / "letters" / "G.npz").exists()
    np.testing.assert_array_equal(np.load(from_zip / "letters" / "G.npz")["pos"],
                                  np.load(from_folder / "letters" / "G.npz")["pos"])


def test_offline_install_refuses_a_modified_file(tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(FIXTURE, copy)
    target = copy / "pbdlib" / "data" / "2Dletters" / "A.mat"
    data = bytearray(target.read_bytes())
    data[-1] ^= 1
    target.write_bytes(bytes(data))
    with pytest.raises(DataError, match="A.mat: checksum mismatch"):
        src.fetch(tmp_path / "cache", letters="A", source=copy, progress=False)


def test_unknown_letter_and_unknown_data_set_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="--letters"):
        src.fetch(tmp_path, letters="a1", source=FIXTURE, progress=False)
    assert main(["data", "fetch", "nope", "--cache", str(tmp_path)]) == 2


def test_default_data_folder_is_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DBNIMIT_DATA", str(tmp_path))
    assert pbdlib.default_data_folder() is None
    src.fetch(tmp_path, letters="A", source=FIXTURE, progress=False)
    assert pbdlib.default_data_folder() == tmp_path / "pbdlib"


def test_list_names_source_and_state(tmp_path, capsys):
    assert main(["data", "fetch", "--list", "--cache", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert src.COMMIT[:12] in out and "not installed" in out
