"""The pbdlib 2-D human demonstrations: the pinned upstream files and their conversion to plain NPZ.

Source: the data files of the public pbdlib-python repository (S. Calinon's group at the Idiap
Research Institute; ``license='MIT'`` in its setup.py) at one pinned commit. Every file is checked
against the SHA-256 pinned here before it is read. ``pbdlib/data/2Dletters/X.mat`` (MATLAB v5,
read with scipy.io) become ``letters/X.npz``; ``pbdlib/data/gui/reach_target.npy`` (a pickled
dict of lists of arrays, written by Python 2) becomes ``reach_target/demo_NN.npz``. That one file
is unpickled only after its checksum matched, and by an unpickler that builds nothing but numpy
arrays (any other class in it is refused). The converted format is the one :mod:`dbnimit.pbdlib`
reads (docs/data_format.md).
"""

from __future__ import annotations

import io
import json
import os
import pickle
import tarfile
import tempfile
import zipfile
from pathlib import Path
from typing import Iterable

import numpy as np

from ..errors import ConfigError, DataError
from ..fileio import save_npz, write_json
from .download import copy_verified, download, sha256_of

__all__ = ["NAME", "REPOSITORY", "COMMIT", "LICENSE", "FILES", "LETTERS", "ALL_LETTERS", "MIRROR_ENV",
           "required_files", "fetch", "converted_folder", "is_complete", "convert_letter", "convert_reach_target"]

NAME = "pbdlib"
REPOSITORY = "emmanuelpignat/pbdlib-python"
COMMIT = "476655261d566ac59197aee5ff72d8be8f8d3461"
LICENSE = "MIT (pbdlib-python setup.py)"
BASE_URL = f"https://raw.githubusercontent.com/{REPOSITORY}/{COMMIT}/"
MIRROR_ENV = "DBNIMIT_PBDLIB_MIRROR"
"""Environment variable: a base URL serving the same paths as the upstream repository (a mirror)."""

REACH_TARGET = "pbdlib/data/gui/reach_target.npy"
FILES: dict[str, tuple[str, int]] = {
    REACH_TARGET: ("8e8ddcfe7a581cef7fe1ca78ddb90ef95a6afdab94b8b90b011fbc9c320d8341", 109470),
    "pbdlib/data/2Dletters/A.mat": ("f8559c2ddd915b426b7fd76aab11f9323fa10e9a71fbc67c7cde646732c88750", 93754),
    "pbdlib/data/2Dletters/B.mat": ("6d5693143751500ffa527aafe21e8d4d6237c523b7727f43d9f4670143cc73d6", 111479),
    "pbdlib/data/2Dletters/C.mat": ("517dd49765e3fc80c0640a492c3cd2d81e83607c5abeafefd14d3bf7f3f4cdbb", 128002),
    "pbdlib/data/2Dletters/D.mat": ("dce8b02741689eca12c8b81493e41c5d17465bd91a824ae9a96794764c52c3cc", 129855),
    "pbdlib/data/2Dletters/E.mat": ("06a0ac8055271569340b749f00baa23f1e7c080629e9e700be87f06992183fd5", 140394),
    "pbdlib/data/2Dletters/F.mat": ("13803e783acc4dfefc7cf6c4dd8ce46469f09d84caf1a2aa93f7463b525a94a7", 131098),
    "pbdlib/data/2Dletters/G.mat": ("d8b467d0d08e1d35998cde9d3bb1b5a3f714f9d501a7358ac6995f5478b8a061", 121105),
    "pbdlib/data/2Dletters/H.mat": ("ec000c54f0b5a18259d58558006511e8e2fac57a1309a904ca5db431ae28d35e", 121198),
    "pbdlib/data/2Dletters/I.mat": ("c292a491b760ccbf1628a2c33661ca4654c0df21ae534cc87a0d5efec5aa0728", 118537),
    "pbdlib/data/2Dletters/J.mat": ("57786b660b2e66b9cbeba773e7c41aed10e8bf7220b6400a99e739d2db4029f8", 130061),
    "pbdlib/data/2Dletters/K.mat": ("6cdccef26075b95e8b9f0eb159bcbf620e64f0cfda5e4bc35000623a8ee43d78", 103278),
    "pbdlib/data/2Dletters/L.mat": ("ca858fc78df57c378f0022253b27912977275bfdde82c4e886fb61e1f0256d83", 138663),
    "pbdlib/data/2Dletters/M.mat": ("8dafce8ab30d3db594b630e1201a5f173e7555434ba3edb8d3061e1268073b6b", 112069),
    "pbdlib/data/2Dletters/N.mat": ("1d0ce45df943e047a84a06affa28fb405cf551293fdbbe116808ac6f6a11738f", 120906),
    "pbdlib/data/2Dletters/O.mat": ("3723183d22d71dfb8bbdec27bc9c12f710cfe7ac0361edf43d220f174351b720", 149561),
    "pbdlib/data/2Dletters/P.mat": ("372c07bfa684a3bafd18ee9d5020c1394f81c7d0673b561b55f085b19743a5af", 120435),
    "pbdlib/data/2Dletters/Q.mat": ("c97e9c8dbd6892dca560a25c65bf54daede2c58ba4365c9534f2a9c4978851c9", 130946),
    "pbdlib/data/2Dletters/R.mat": ("fb56dab7f8c0837380c75ec5f6f885b66940b81d9de48a924a4c17b5ae1b5857", 102731),
    "pbdlib/data/2Dletters/S.mat": ("f91278fc438c25dfdf163a1861e050798ed2d7578a7ba8dc89eab6683efad1fc", 139538),
    "pbdlib/data/2Dletters/T.mat": ("99955b2d9f727a09308911768e52e32b2bf96b4491dc0c27f36fea6704dd7250", 119655),
    "pbdlib/data/2Dletters/U.mat": ("6ad63205337cd27c37a69d477ea5a5ddf8e20043bdab20514b45a7b15934b2bb", 101808),
    "pbdlib/data/2Dletters/V.mat": ("8dddac610482657afe81e8f6e03cda04b22a94be36156ff0e5a43ce2b1572edb", 129888),
    "pbdlib/data/2Dletters/W.mat": ("b3b15b8a10168b7e33c4934475ce9f325186712549e386d55d01f474b9bc5141", 121925),
    "pbdlib/data/2Dletters/X.mat": ("07de84160ab0dd3014ece968f7eaf52435ca1ccf794b75fec21932264db97ec1", 121866),
    "pbdlib/data/2Dletters/Y.mat": ("44a94a8d3a9818db058ce4b16a13b588235a1e4785fcc875f2a172ea4347015f", 121746),
    "pbdlib/data/2Dletters/Z.mat": ("89bb6188411b20c4341f1219776c3f3fc6f963ab5b884589aff69f07f8ff0dd6", 101970),
}
"""Upstream path -> (SHA-256, size in bytes), computed from the files at :data:`COMMIT`."""

ALL_LETTERS = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"
LETTERS = "ABCDEFGHIJKLM"
"""The letters converted by default: the set every figure of docs/benchmarks.md was measured on."""

REACH_DT_S = 0.05     # the GUI recorded at 20 Hz
LETTER_DT_S = 0.01    # 200 samples, time-normalized to 2 s
SOURCE_FILE = "SOURCE.json"
"""Written last into the converted folder: the commit, the files and their checksums (marks it complete)."""


def _letter_path(letter: str) -> str:
    return f"pbdlib/data/2Dletters/{letter}.mat"


def required_files(letters: Iterable[str] = LETTERS) -> list[str]:
    """The upstream paths needed for ``letters`` (and reach_target), in a fixed order."""
    letters = "".join(letters).upper()
    bad = sorted(set(letters) - set(ALL_LETTERS))
    if bad or not letters:
        raise ConfigError(f"--letters: expected letters among {ALL_LETTERS}, got {letters!r}")
    return [REACH_TARGET] + [_letter_path(c) for c in ALL_LETTERS if c in letters]


def converted_folder(cache: Path) -> Path:
    """Where the converted data set lives inside a cache folder."""
    return Path(cache) / NAME


def is_complete(folder: Path) -> bool:
    """True when ``folder`` holds a finished conversion (its SOURCE.json was written last)."""
    return (Path(folder) / SOURCE_FILE).is_file()


# ------------------------------------------------------------------------------------- reading
class _ArraysOnly(pickle.Unpickler):
    """An unpickler that rebuilds numpy arrays and builtin containers, and refuses every other class."""

    def find_class(self, module: str, name: str):
        core = getattr(np, "_core", None) or np.core
        allowed = {("numpy.core.multiarray", "_reconstruct"): core.multiarray._reconstruct,
                   ("numpy._core.multiarray", "_reconstruct"): core.multiarray._reconstruct,
                   ("numpy", "ndarray"): np.ndarray, ("numpy", "dtype"): np.dtype}
        if (module, name) not in allowed:
            raise pickle.UnpicklingError(f"refused class {module}.{name} (only numpy arrays are read)")
        return allowed[(module, name)]


def _read_pickled_npy(path: Path) -> object:
    data = path.read_bytes()
    if data[:6] != b"\x93NUMPY":
        raise DataError(f"{path}: expected a .npy file")
    major = data[6]
    header_len = int.from_bytes(data[8:10], "little") if major == 1 else int.from_bytes(data[8:12], "little")
    start = (10 if major == 1 else 12) + header_len
    try:
        obj = _ArraysOnly(io.BytesIO(data[start:]), encoding="latin1").load()
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError) as exc:
        raise DataError(f"{path}: not the pbdlib reach_target file ({exc})") from None
    return obj[()] if isinstance(obj, np.ndarray) and obj.shape == () else obj


def convert_reach_target(path: Path) -> list[dict[str, np.ndarray]]:
    """The demos of ``reach_target.npy`` as dicts of the NPZ format (t, x, start_*, target_*).

    Upstream keys: ``x`` (T, 2) effector, ``A`` (T, 2, 2, 2) and ``b`` (T, 2, 2) the two frames
    (index 0 start, 1 target) per time step, constant within a demo.
    """
    raw = _read_pickled_npy(path)
    if not isinstance(raw, dict) or not {"x", "A", "b"} <= set(raw):
        raise DataError(f"{path}: expected a dict with keys x, A, b")
    demos = []
    for i, (x, A, b) in enumerate(zip(raw["x"], raw["A"], raw["b"])):
        x, A, b = (np.asarray(v, dtype=float) for v in (x, A, b))
        T = x.shape[0]
        if x.shape != (T, 2) or A.shape != (T, 2, 2, 2) or b.shape != (T, 2, 2):
            raise DataError(f"{path}: demo {i}: expected x (T, 2), A (T, 2, 2, 2), b (T, 2, 2), "
                            f"got {x.shape}, {A.shape}, {b.shape}")
        demos.append({"t": np.arange(T) * REACH_DT_S, "x": x,
                      "start_origin": b[0, 0], "start_rotation": A[0, 0],
                      "target_origin": b[0, 1], "target_rotation": A[0, 1]})
    return demos


def convert_letter(path: Path) -> dict[str, np.ndarray]:
    """One letter's ``X.mat`` (struct array ``demos`` with ``pos`` (2, 200)) as ``t`` and ``pos`` (N, 200, 2)."""
    import scipy.io

    try:
        demos = scipy.io.loadmat(path)["demos"]
        pos = np.stack([np.asarray(demos[0, i]["pos"][0, 0], dtype=float).T for i in range(demos.shape[1])])
    except (KeyError, IndexError, ValueError, TypeError, OSError) as exc:
        raise DataError(f"{path}: not a pbdlib 2Dletters file ({exc})") from None
    if pos.ndim != 3 or pos.shape[2] != 2:
        raise DataError(f"{path}: demos.pos: expected (2, T) per demo, got {pos.shape[1:]}")
    return {"t": np.arange(pos.shape[1]) * LETTER_DT_S, "pos": pos}


# ------------------------------------------------------------------------------------ fetching
_BASENAMES = {Path(p).name for p in FILES}


def _best(names: list[str]) -> dict[str, str]:
    """upstream path -> the member name that is that file: the one ending in its upstream path, else the first
    of its base name (a folder of loose files)."""
    chosen = {}
    for path in FILES:
        exact = [n for n in names if n.replace("\\", "/").endswith(path)]
        loose = [n for n in names if Path(n).name == Path(path).name]
        if exact or loose:
            chosen[path] = (exact or loose)[0]
    return chosen


def _members(source: Path):
    """(upstream path -> member) for the files of a folder, a zip or a tar archive, and the open archive."""
    if source.is_dir():
        files = {str(p): p for p in sorted(source.rglob("*")) if p.name in _BASENAMES and p.is_file()}
        return {path: files[name] for path, name in _best(list(files)).items()}, None
    if zipfile.is_zipfile(source):
        z = zipfile.ZipFile(source)
        return _best([n for n in z.namelist() if not n.endswith("/")]), z
    if tarfile.is_tarfile(source):
        t = tarfile.open(source)
        members = {m.name: m for m in t.getmembers() if m.isfile()}
        return {path: members[name] for path, name in _best(list(members)).items()}, t
    raise ConfigError(f"{source}: --from: expected a folder, a .zip or a .tar(.gz) archive of pbdlib-python")


def _install_local(source: Path, paths: list[str], raw: Path) -> None:
    """Copy the pinned files out of a local folder or archive into ``raw`` (checksums checked)."""
    if not source.exists():
        raise ConfigError(f"{source}: --from: no such file or folder")
    found, archive = _members(source)
    try:
        for path in paths:
            name = Path(path).name
            if path not in found:
                raise DataError(f"{source}: {path}: not found (expected the pbdlib-python files at commit {COMMIT})")
            member = found[path]
            if archive is None:
                copy_verified(member, raw / path, FILES[path][0])
                continue
            data = archive.read(member) if isinstance(archive, zipfile.ZipFile) else archive.extractfile(member).read()
            with tempfile.TemporaryDirectory() as tmp:
                tmp_file = Path(tmp) / name
                tmp_file.write_bytes(data)
                try:
                    copy_verified(tmp_file, raw / path, FILES[path][0])
                except DataError as exc:
                    raise DataError(f"{source}: {path}: {str(exc).split(': ', 1)[1]}") from None
    finally:
        if archive is not None:
            archive.close()


def fetch(cache: Path, *, letters: Iterable[str] = LETTERS, mirror: str | None = None, source: Path | None = None,
          progress: bool = True) -> Path:
    """Download (or copy from ``source``) the pinned files into ``cache/downloads``, convert them into
    ``cache/pbdlib`` and return that folder. Files already downloaded and verified are not fetched again;
    interrupted downloads resume. ``mirror`` (or $DBNIMIT_PBDLIB_MIRROR) replaces the upstream base URL."""
    cache = Path(cache)
    paths = required_files(letters)
    raw = cache / "downloads" / NAME / COMMIT
    if source is not None:
        _install_local(Path(source), paths, raw)
    else:
        base = mirror or os.environ.get(MIRROR_ENV) or BASE_URL
        base = base if base.endswith("/") else base + "/"
        for path in paths:
            sha256, size = FILES[path]
            download(base + path, raw / path, sha256, size, progress=progress)
    out = converted_folder(cache)
    (out / SOURCE_FILE).unlink(missing_ok=True)
    for i, demo in enumerate(convert_reach_target(raw / REACH_TARGET)):
        _save(out / "reach_target", f"demo_{i:02d}.npz", demo)
    wanted = {Path(p).stem + ".npz" for p in paths[1:]}
    for stale in (out / "letters").glob("*.npz"):     # letters of an earlier, larger fetch
        if stale.name not in wanted:
            stale.unlink()
    for path in paths[1:]:
        _save(out / "letters", Path(path).stem + ".npz", convert_letter(raw / path))
    write_json(out / SOURCE_FILE, {
        "repository": REPOSITORY, "commit": COMMIT, "license": LICENSE,
        "files": {p: sha256_of(raw / p) for p in paths},
        "letters": [Path(p).stem for p in paths[1:]],
    })
    return out


def _save(folder: Path, name: str, arrays: dict[str, np.ndarray]) -> Path:
    """Save one converted file (the folder is made when missing)."""
    folder.mkdir(parents=True, exist_ok=True)
    return save_npz(folder / name, arrays)


def describe(cache: Path) -> dict:
    """What ``dbnimit data fetch --list`` prints for this data set."""
    folder = converted_folder(cache)
    info = {"name": NAME, "repository": REPOSITORY, "commit": COMMIT, "license": LICENSE,
            "files": len(FILES), "bytes": sum(size for _, size in FILES.values()),
            "folder": str(folder), "installed": is_complete(folder)}
    if info["installed"]:
        info["letters"] = "".join(json.loads((folder / SOURCE_FILE).read_text()).get("letters", []))
    return info
