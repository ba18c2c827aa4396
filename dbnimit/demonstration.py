"""One recorded demonstration: timestamps, effector, objects, joint angles and grasp over time.

A :class:`Demonstration` is validated on construction (shapes, finite values, strictly increasing
time, one spatial dimension for every trajectory, unit quaternions) and is read-only afterwards.
Its on-disk format (one NPZ file per demonstration, no pickle, versioned) is described in
docs/data_format.md.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from .errors import DataError
from .fileio import load_npz, save_npz, write_json

__all__ = [
    "Trajectory",
    "Demonstration",
    "save_demonstrations",
    "load_demonstrations",
    "wrap_angle",
    "written_together",
    "MANIFEST_NAME",
    "FORMAT_NAME",
    "FORMAT_VERSION",
]

FORMAT_NAME = "dbnimit.demonstration"
FORMAT_VERSION = 1
_QUAT_MIN_NORM = 1e-6
MAX_DEMONSTRATIONS = 1000
"""Most demonstration files one folder may hold (the thesis used 2–8)."""
MANIFEST_NAME = "demonstrations.json"
"""File :func:`save_demonstrations` writes next to the demonstrations: which files it wrote together
(so older demonstrations left in the folder can be reported, :func:`dbnimit.checks.stale_demonstrations`)."""
_NAME_PATTERN = re.compile(r"^[A-Za-z0-9_.\-]+$")


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi) (element-wise)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Position (T, dim) and optional orientation of a frame over time.

    Orientation is an angle per step (T,) in rad in 2-D and an xyzw unit quaternion per step
    (T, 4) in 3-D. Given to a :class:`Demonstration`, a constant position (dim,) and a single
    orientation (a scalar angle or a (4,) quaternion) are broadcast over time.
    """

    position: np.ndarray
    orientation: np.ndarray | None = None

    @property
    def dim(self) -> int:
        """Spatial dimension (2 or 3)."""
        return int(np.shape(self.position)[-1])

    @property
    def length(self) -> int:
        """Number of time steps."""
        return int(np.shape(self.position)[0])

    def rotation_matrices(self) -> np.ndarray | None:
        """Rotation matrices (T, dim, dim) of the orientation (columns = frame axes in world), or None."""
        if self.orientation is None:
            return None
        if self.dim == 2:
            c, s = np.cos(self.orientation), np.sin(self.orientation)
            return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
        return Rotation.from_quat(self.orientation).as_matrix()


def _check_array(value: Any, where: str, *, ndim_shape: tuple[int | None, ...]) -> np.ndarray:
    """A finite float array of the given shape (None = any length) or a DataError naming ``where``."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"{where}: expected a numeric array of shape {_shape_text(ndim_shape)}") from None
    if a.ndim != len(ndim_shape) or any(e is not None and e != g for e, g in zip(ndim_shape, a.shape)):
        raise DataError(f"{where}: expected shape {_shape_text(ndim_shape)}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise DataError(f"{where}: expected finite values, found NaN/inf at index {bad}")
    return a


def _shape_text(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("N" if e is None else str(e) for e in shape) + ("," if len(shape) == 1 else "") + ")"


def _normalised_quaternions(q: np.ndarray, where: str) -> np.ndarray:
    norms = np.linalg.norm(q, axis=-1)
    bad = np.flatnonzero(norms < _QUAT_MIN_NORM)
    if bad.size:
        raise DataError(f"{where}: expected unit xyzw quaternions, found a near-zero quaternion at step {bad[0]}")
    unit = np.abs(norms - 1.0) <= 8 * np.finfo(float).eps   # already unit: keep the bits (exact round trips)
    return np.where(unit[:, None], q, q / norms[:, None])


def _validated_trajectory(traj: Any, T: int, dim: int | None, where: str) -> Trajectory:
    """The trajectory broadcast to T steps and checked (position (T, dim), orientation (T,) or (T, 4))."""
    if not isinstance(traj, Trajectory):
        raise DataError(f"{where}: expected a Trajectory, got {type(traj).__name__}")
    p = np.asarray(traj.position, dtype=float) if _is_numeric(traj.position) else None
    if p is None:
        raise DataError(f"{where}.position: expected a numeric array of shape (T, 2) or (T, 3)")
    if p.ndim == 1:
        p = np.broadcast_to(p, (T, p.shape[0]))
    got_dim = p.shape[-1] if p.ndim == 2 else None
    if got_dim not in (2, 3):
        raise DataError(f"{where}.position: expected shape ({T}, 2) or ({T}, 3), got {np.shape(traj.position)}")
    if dim is not None and got_dim != dim:
        raise DataError(
            f"{where}.position: expected shape ({T}, {dim}) (the effector's dimension), got {np.shape(traj.position)}"
        )
    p = _check_array(p, f"{where}.position", ndim_shape=(T, got_dim))
    o = traj.orientation
    if o is not None:
        if not _is_numeric(o):
            raise DataError(f"{where}.orientation: expected a numeric array")
        o = np.asarray(o, dtype=float)
        if got_dim == 2:
            if o.ndim == 0:
                o = np.full(T, float(o))
            o = _check_array(o, f"{where}.orientation", ndim_shape=(T,))
        else:
            if o.ndim == 1:
                o = np.broadcast_to(o, (T, o.shape[0]))
            o = _check_array(o, f"{where}.orientation", ndim_shape=(T, 4))
            o = _normalised_quaternions(o, f"{where}.orientation")
        o = _readonly(o)
    return Trajectory(position=_readonly(p), orientation=o)


def _keep_samples(out: np.ndarray, values: np.ndarray, index: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """``out`` with queries that hit a sample exactly set to that sample (so resampling is exact there)."""
    at_left, at_right = frac == 0.0, frac == 1.0
    out[at_left] = values[index[at_left]]
    out[at_right] = values[index[at_right] + 1]
    return out


def _is_numeric(value: Any) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


@dataclass(frozen=True, eq=False)
class Demonstration:
    """A demonstration: timestamps (T,) s, effector and object trajectories, joints (T, n), grasp (T,).

    ``grasp`` is 1 where the gripper is closed (or the probability that it is); ``metadata`` is a
    JSON-serialisable mapping saved with the demonstration (e.g. its source file).
    """

    t: np.ndarray
    effector: Trajectory
    objects: Mapping[str, Trajectory] = field(default_factory=dict)
    joints: np.ndarray | None = None
    grasp: np.ndarray | None = None
    name: str = "demo"
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        name = self.name
        if not isinstance(name, str) or not name:
            raise DataError(f"name: expected a non-empty string, got {name!r}")
        t = _check_array(self.t, f"{name}: t", ndim_shape=(None,))
        T = t.shape[0]
        if T < 2:
            raise DataError(f"{name}: t: expected at least 2 time steps, got {T}")
        steps = np.diff(t)
        if np.any(steps <= 0):
            i = int(np.flatnonzero(steps <= 0)[0])
            raise DataError(f"{name}: t: expected strictly increasing time, t[{i + 1}] = {t[i + 1]} <= t[{i}] = {t[i]}")
        effector = _validated_trajectory(self.effector, T, None, f"{name}: effector")
        if not isinstance(self.objects, Mapping):
            raise DataError(f"{name}: objects: expected a mapping name -> Trajectory")
        objects = {}
        for obj_name, traj in self.objects.items():
            if not isinstance(obj_name, str) or not _NAME_PATTERN.match(obj_name):
                raise DataError(f"{name}: objects: expected names of letters, digits, '_', '.', '-', got {obj_name!r}")
            objects[obj_name] = _validated_trajectory(traj, T, effector.dim, f"{name}: objects[{obj_name!r}]")
        joints = self.joints
        if joints is not None:
            joints = _readonly(_check_array(joints, f"{name}: joints", ndim_shape=(T, None)))
            if joints.shape[1] == 0:
                raise DataError(f"{name}: joints: expected shape ({T}, n) with n >= 1, got {joints.shape}")
        grasp = self.grasp
        if grasp is not None:
            grasp = _check_array(grasp, f"{name}: grasp", ndim_shape=(T,))
            if np.any((grasp < 0) | (grasp > 1)):
                raise DataError(f"{name}: grasp: expected values in [0, 1] (1 = closed), got range "
                                f"[{grasp.min()}, {grasp.max()}]")
            grasp = _readonly(grasp)
        try:
            metadata = json.loads(json.dumps(dict(self.metadata)))
        except (TypeError, ValueError) as exc:
            raise DataError(f"{name}: metadata: expected a JSON-serialisable mapping ({exc})") from None
        set_ = object.__setattr__
        set_(self, "t", _readonly(t))
        set_(self, "effector", effector)
        set_(self, "objects", MappingProxyType(objects))
        set_(self, "joints", joints)
        set_(self, "grasp", grasp)
        set_(self, "metadata", MappingProxyType(metadata))

    # ----------------------------------------------------------------------------------- queries
    @property
    def dim(self) -> int:
        """Spatial dimension of every trajectory (2 or 3)."""
        return self.effector.dim

    @property
    def length(self) -> int:
        """Number of time steps T."""
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """t[-1] - t[0] in seconds."""
        return float(self.t[-1] - self.t[0])

    def normalized_time(self) -> np.ndarray:
        """Time mapped linearly onto [0, 1] (T,)."""
        return (self.t - self.t[0]) / self.duration

    # -------------------------------------------------------------------------------- resampling
    def resample(self, t_new: np.ndarray, at: np.ndarray | None = None) -> Demonstration:
        """The demonstration interpolated at times ``at`` (default ``t_new``) and stamped ``t_new``.

        Positions and joints are interpolated linearly (joints along the shorter way around ±pi),
        3-D orientations by Slerp, 2-D angles along the shorter arc, a 0/1 grasp signal by the
        nearest sample and a probability linearly. ``at`` may repeat values (a warp that holds a
        sample, as alignment produces) but must not decrease and must lie within [t[0], t[-1]].
        """
        t_new = np.asarray(t_new, dtype=float)
        query = t_new if at is None else np.asarray(at, dtype=float)
        if query.ndim != 1 or query.shape != t_new.shape:
            raise DataError(f"{self.name}: resample: expected 'at' of shape {t_new.shape}, got {query.shape}")
        tol = 1e-9 * max(self.duration, 1.0)
        if query.size and (query.min() < self.t[0] - tol or query.max() > self.t[-1] + tol):
            raise DataError(f"{self.name}: resample: expected times within [{self.t[0]}, {self.t[-1]}], "
                            f"got [{query.min()}, {query.max()}]")
        if np.any(np.diff(query) < 0):
            raise DataError(f"{self.name}: resample: expected non-decreasing query times")
        query = np.clip(query, self.t[0], self.t[-1])
        index, frac = self._brackets(query)

        def traj(tr: Trajectory) -> Trajectory:
            return Trajectory(self._lerp(tr.position, index, frac), self._interp_orientation(tr, query, index, frac))

        grasp = None
        if self.grasp is not None:
            if np.all((self.grasp == 0) | (self.grasp == 1)):
                grasp = np.where(frac < 0.5, self.grasp[index], self.grasp[index + 1])
            else:
                grasp = self._lerp(self.grasp, index, frac)
        joints = None
        if self.joints is not None:
            step = wrap_angle(self.joints[index + 1] - self.joints[index])
            joints = _keep_samples(self.joints[index] + frac[:, None] * step, self.joints, index, frac)
        return Demonstration(
            t_new,
            effector=traj(self.effector),
            objects={k: traj(v) for k, v in self.objects.items()},
            joints=joints,
            grasp=grasp,
            name=self.name,
            metadata=dict(self.metadata),
        )

    def _brackets(self, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Index i with t[i] <= q <= t[i+1] (i <= T-2) and the fraction of the way from t[i] to t[i+1]."""
        index = np.clip(np.searchsorted(self.t, query, side="right") - 1, 0, self.length - 2)
        frac = (query - self.t[index]) / (self.t[index + 1] - self.t[index])
        return index, np.clip(frac, 0.0, 1.0)

    @staticmethod
    def _lerp(values: np.ndarray, index: np.ndarray, frac: np.ndarray) -> np.ndarray:
        f = frac.reshape((-1,) + (1,) * (values.ndim - 1))
        return _keep_samples(values[index] + f * (values[index + 1] - values[index]), values, index, frac)

    def _interp_orientation(self, tr: Trajectory, query: np.ndarray, index: np.ndarray,
                            frac: np.ndarray) -> np.ndarray | None:
        if tr.orientation is None:
            return None
        if tr.dim == 2:
            out = tr.orientation[index] + frac * wrap_angle(tr.orientation[index + 1] - tr.orientation[index])
        else:
            out = Slerp(self.t, Rotation.from_quat(tr.orientation))(query).as_quat()
        return _keep_samples(out, tr.orientation, index, frac)

    # ------------------------------------------------------------------------------------- files
    def to_arrays(self) -> dict[str, np.ndarray]:
        """The NPZ fields of this demonstration (see docs/data_format.md)."""
        arrays: dict[str, np.ndarray] = {
            "format": np.array(FORMAT_NAME),
            "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
            "name": np.array(self.name),
            "metadata": np.array(json.dumps(dict(self.metadata), sort_keys=True)),
            "object_names": np.array(list(self.objects), dtype=str).reshape(-1),
            "t": np.asarray(self.t),
        }
        for prefix, tr in [("effector", self.effector)] + [(f"objects/{k}", v) for k, v in self.objects.items()]:
            arrays[f"{prefix}/position"] = np.asarray(tr.position)
            if tr.orientation is not None:
                arrays[f"{prefix}/orientation"] = np.asarray(tr.orientation)
        if self.joints is not None:
            arrays["joints"] = np.asarray(self.joints)
        if self.grasp is not None:
            arrays["grasp"] = np.asarray(self.grasp)
        return arrays

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], source: str = "<arrays>") -> Demonstration:
        """A demonstration from NPZ fields; a missing field or unknown version is a DataError naming ``source``."""

        def get(key: str, required: bool = True) -> np.ndarray | None:
            if key not in arrays:
                if required:
                    raise DataError(f"{source}: missing field {key!r}")
                return None
            return arrays[key]

        fmt = get("format")
        if fmt.dtype.kind != "U" or str(fmt) != FORMAT_NAME:
            raise DataError(f"{source}: format: expected {FORMAT_NAME!r}, got {fmt!r}")
        version = get("format_version")
        if version.dtype.kind not in "iu" or version.shape != () or int(version) != FORMAT_VERSION:
            raise DataError(f"{source}: format_version: expected {FORMAT_VERSION} (this dbnimit reads version "
                            f"{FORMAT_VERSION} only), got {version!r}")
        texts = {}
        for key in ("name", "metadata"):
            value = get(key)
            if value.dtype.kind != "U" or value.shape != ():
                raise DataError(f"{source}: {key}: expected a string, got {value.dtype} array of shape {value.shape}")
            texts[key] = str(value)
        try:
            metadata = json.loads(texts["metadata"])
        except json.JSONDecodeError as exc:
            raise DataError(f"{source}: metadata: expected a JSON object ({exc})") from None
        if not isinstance(metadata, dict):
            raise DataError(f"{source}: metadata: expected a JSON object, got {type(metadata).__name__}")
        names = get("object_names")
        if names.ndim != 1 or (names.size and names.dtype.kind != "U"):
            raise DataError(f"{source}: object_names: expected a 1-D string array")

        def traj(prefix: str) -> Trajectory:
            return Trajectory(get(f"{prefix}/position"), get(f"{prefix}/orientation", required=False))

        try:
            return cls(
                get("t"),
                effector=traj("effector"),
                objects={str(n): traj(f"objects/{n}") for n in names},
                joints=get("joints", required=False),
                grasp=get("grasp", required=False),
                name=texts["name"],
                metadata=metadata,
            )
        except DataError as exc:
            raise DataError(f"{source}: {exc}") from None

    def save(self, path: str | os.PathLike) -> Path:
        """Write this demonstration to one NPZ file atomically (format in docs/data_format.md)."""
        return save_npz(path, self.to_arrays())

    @classmethod
    def load(cls, path: str | os.PathLike) -> Demonstration:
        """Read a demonstration written by :meth:`save`; corrupted files and unknown versions are DataErrors."""
        return cls.from_arrays(load_npz(path), source=str(path))


def save_demonstrations(folder: str | os.PathLike, demos: Sequence[Demonstration]) -> list[Path]:
    """Write each demonstration to ``folder/<name>.npz`` (names must be unique file names)."""
    folder = Path(folder)
    names = [d.name for d in demos]
    for d in demos:
        if not isinstance(d, Demonstration):
            raise DataError(f"{folder}: expected Demonstration objects, got {type(d).__name__}")
        if not _NAME_PATTERN.match(d.name):
            raise DataError(f"{folder}: {d.name!r}: name: expected letters, digits, '_', '.', '-' (it is the file name)")
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise DataError(f"{folder}: name: expected unique demonstration names, duplicated {duplicates}")
    paths = [d.save(folder / f"{d.name}.npz") for d in demos]
    write_json(folder / MANIFEST_NAME, {"format": "dbnimit.demonstrations", "format_version": 1,
                                        "files": [p.name for p in paths]})
    return paths


def written_together(folder: str | os.PathLike) -> set[str] | None:
    """File names the last :func:`save_demonstrations` into ``folder`` wrote (its manifest), or None
    when there is no readable manifest (folders written by hand or by other tools)."""
    path = Path(folder) / MANIFEST_NAME
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("format") != "dbnimit.demonstrations" or \
            not isinstance(data.get("files"), list):
        return None
    return {str(n) for n in data["files"]}


def load_demonstrations(folder: str | os.PathLike) -> list[Demonstration]:
    """Every ``*.npz`` demonstration of ``folder``, sorted by file name; empty or missing folder is a DataError."""
    folder = Path(folder)
    if folder.is_file():
        raise DataError(f"{folder}: expected a folder of demonstration .npz files, got a file")
    if not folder.is_dir():
        raise DataError(f"{folder}: expected a folder of demonstration .npz files, not found")
    files = sorted(folder.glob("*.npz"))
    if not files:
        raise DataError(f"{folder}: expected demonstration .npz files, found none")
    if len(files) > MAX_DEMONSTRATIONS:
        raise DataError(f"{folder}: expected at most {MAX_DEMONSTRATIONS} demonstration files, found {len(files)}")
    return [Demonstration.load(f) for f in files]
