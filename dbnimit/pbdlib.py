"""Loaders for the 2-D human demonstrations of the PbDlib project (converted to plain NPZ).

Formats (docs/data_format.md; ``dbnimit data fetch pbdlib`` downloads and converts them):
``reach_target/demo_NN.npz`` holds ``t`` (T,),
``x`` (T, 2) and two constant frames ``start_*``/``target_*`` (origin (2,), rotation (2, 2)
whose columns are the frame axes in world coordinates); ``letters/X.npz`` holds ``t`` (200,)
and ``pos`` (N, 200, 2), N demonstrations of one letter.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .demonstration import Demonstration, Trajectory
from .errors import DataError
from .fileio import load_npz

__all__ = ["load_reach_target", "load_letters", "rotation_angle", "default_data_folder"]

_ROTATION_TOL = 1e-6


def default_data_folder() -> Path | None:
    """The converted pbdlib data in the user cache (``dbnimit data fetch pbdlib`` puts it there:
    $DBNIMIT_DATA/pbdlib, else $XDG_CACHE_HOME/dbnimit/pbdlib), or None when it was not fetched."""
    from .datasets import cache_folder
    from .datasets.pbdlib_source import converted_folder, is_complete

    folder = converted_folder(cache_folder())
    return folder if is_complete(folder) else None


def rotation_angle(R: np.ndarray, where: str) -> float:
    """Angle (rad) of a 2x2 rotation matrix R = [[c, -s], [s, c]]; anything else is a DataError."""
    R = np.asarray(R, dtype=float)
    if R.shape != (2, 2) or not np.all(np.isfinite(R)):
        raise DataError(f"{where}: expected a finite 2x2 rotation matrix, got shape {R.shape}")
    if not np.allclose(R.T @ R, np.eye(2), atol=_ROTATION_TOL) or np.linalg.det(R) <= 0:
        raise DataError(f"{where}: expected a rotation matrix (orthonormal, det +1), got {R.tolist()}")
    return float(np.arctan2(R[1, 0], R[0, 0]))


def _field(arrays: dict[str, np.ndarray], key: str, shape: tuple[int | None, ...], source: Path) -> np.ndarray:
    if key not in arrays:
        raise DataError(f"{source}: missing field {key!r}")
    a = arrays[key]
    if a.dtype.kind not in "fiu" or a.ndim != len(shape) or any(e is not None and e != g for e, g in zip(shape, a.shape)):
        wanted = "(" + ", ".join("N" if e is None else str(e) for e in shape) + ")"
        raise DataError(f"{source}: {key}: expected a numeric array of shape {wanted}, got {a.dtype} {a.shape}")
    return a.astype(float)


def _frame(arrays: dict[str, np.ndarray], prefix: str, source: Path) -> Trajectory:
    origin = _field(arrays, f"{prefix}_origin", (2,), source)
    angle = rotation_angle(_field(arrays, f"{prefix}_rotation", (2, 2), source), f"{source}: {prefix}_rotation")
    return Trajectory(position=origin, orientation=np.array(angle))


def _wrap_errors(source: Path, make):
    try:
        return make()
    except DataError as exc:
        if str(exc).startswith(str(source)):
            raise
        raise DataError(f"{source}: {exc}") from None


def load_reach_target(folder: str | os.PathLike) -> list[Demonstration]:
    """The reach-target demos of ``folder/demo_*.npz`` (sorted): effector ``x``, constant 2-D frames
    "start" and "target" (orientation = angle of the rotation matrix), named after the file."""
    folder = Path(folder)
    files = sorted(folder.glob("demo_*.npz")) if folder.is_dir() else []
    if not files:
        raise DataError(f"{folder}: expected reach_target files demo_*.npz, found none")
    demos = []
    for path in files:
        arrays = load_npz(path)
        t = _field(arrays, "t", (None,), path)
        x = _field(arrays, "x", (t.shape[0], 2), path)
        objects = {"start": _frame(arrays, "start", path), "target": _frame(arrays, "target", path)}
        demos.append(_wrap_errors(path, lambda: Demonstration(
            t, effector=Trajectory(x), objects=objects, name=path.stem,
            metadata={"source": "pbdlib/reach_target", "file": path.name})))
    return demos


def load_letters(path_or_folder: str | os.PathLike, letter: str | None = None) -> list[Demonstration]:
    """Handwritten-letter demos (no objects) named ``<letter>_NN``, from one ``X.npz`` or a folder of them.

    For a folder, ``letter`` picks one letter (default: every ``*.npz`` in name order). The
    evaluation protocol's start and end points are ``d.effector.position[0]`` and ``[-1]``.
    """
    path = Path(path_or_folder)
    if path.is_dir():
        files = [path / f"{letter}.npz"] if letter is not None else sorted(path.glob("*.npz"))
        if not files:
            raise DataError(f"{path}: expected letter files X.npz, found none")
    else:
        if letter is not None and path.stem != letter:
            raise DataError(f"{path}: letter: the file holds letter {path.stem!r}, asked for {letter!r}")
        files = [path]
    demos = []
    for file in files:
        arrays = load_npz(file)
        t = _field(arrays, "t", (None,), file)
        pos = _field(arrays, "pos", (None, t.shape[0], 2), file)
        for i, x in enumerate(pos):
            demos.append(_wrap_errors(file, lambda: Demonstration(
                t, effector=Trajectory(x), name=f"{file.stem}_{i:02d}",
                metadata={"source": "pbdlib/letters", "file": file.name, "letter": file.stem, "index": i})))
    return demos
