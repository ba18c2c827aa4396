"""The marker map: which ArUco dictionary, marker sizes, and which markers make up which compound.

YAML layout (docs/perception.md has a full example)::

    dictionary: DICT_4X4_50
    marker_length: 0.05                 # default side of the black square (m)
    compounds:
      hand:                             # markers on the faces of a box around the body frame
        box: {half_extents: [0.03, 0.03, 0.03], faces: {"+x": 0, "-x": 1, "+y": 2, "-y": 3}}
      mug:                              # or explicit compound_T_marker offsets
        marker_length: 0.04
        markers:
          5: {position: [0, 0.04, 0.05], orientation: [0, 0, 0, 1]}
      table:                            # or a printed board (boards.py: OpenCV's board frame)
        board: {type: charuco, squares: [7, 5], square_length: 0.04, marker_length: 0.03}
    effector: hand                      # compound tracked as the effector (optional: without it, poses only)
    arm: {torso: null, upper_arm: upper, forearm: fore}   # optional: HAL joint angles
    ink_spread: 0.0004                  # optional (m): print's white spread into each black edge (calibrate)
    world: table                        # optional: a static compound whose frame is the world (moving camera)

A marker may belong to a board and to one other compound (a marker of the board also read alone); it
must have the same side in both.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import ConfigError, where
from ..fileio import load_yaml
from .camera_model import parse_pose
from .boards import BoardSpec, board_compound
from .compounds import Compound, face_T_marker
from .markers import get_dictionary

__all__ = ["MarkerMap", "load_marker_map"]

_TOP_KEYS = {"format_version", "dictionary", "marker_length", "compounds", "effector", "arm", "ink_spread", "world"}
_ARM_KEYS = ("torso", "upper_arm", "forearm")


@dataclass(frozen=True)
class MarkerMap:
    """Dictionary, compounds (with their marker offsets and sizes), the effector and the arm segments."""

    dictionary_name: str
    compounds: dict[str, Compound]
    effector: str | None                # None: the map names no effector (record writes poses, no demonstration)
    arm: dict[str, str | None] = field(default_factory=dict)   # torso/upper_arm/forearm -> compound name
    default_length: float = 0.05
    ink_spread: float | None = None     # m; None: not stated (record then uses the camera file's, if any)
    boards: tuple[str, ...] = ()        # the compounds that are printed boards
    world: str | None = None            # a compound fixed in the world, whose frame is the world frame

    @property
    def dictionary(self) -> cv2.aruco.Dictionary:
        """The OpenCV dictionary object."""
        return get_dictionary(self.dictionary_name)

    @property
    def marker_lengths(self) -> dict[int, float]:
        """Side length of every mapped marker id (m)."""
        return {i: c.marker_lengths.get(i, self.default_length) for c in self.compounds.values() for i in c.compound_T_markers}

    @property
    def object_names(self) -> list[str]:
        """Compounds that are neither the effector nor an arm segment: the demonstration's objects."""
        used = {self.effector, *(v for v in self.arm.values() if v)}
        return [name for name in self.compounds if name not in used]

    @classmethod
    def from_dict(cls, data: Any, source: str | None = None) -> "MarkerMap":
        """Parse and check a marker map mapping; every problem is a ConfigError naming the key."""
        if not isinstance(data, dict):
            raise ConfigError(f"{where(source, 'marker map')}: expected a mapping with dictionary, compounds, effector")
        unknown = set(data) - _TOP_KEYS
        if unknown:
            raise ConfigError(f"{where(source, str(sorted(unknown)))}: unknown keys; expected {sorted(_TOP_KEYS)}")
        if data.get("format_version", 1) != 1:
            raise ConfigError(f"{where(source, 'format_version')}: expected 1, got {data.get('format_version')!r}")
        if "dictionary" not in data:
            raise ConfigError(f"{where(source, 'dictionary')}: missing; expected a name such as DICT_4X4_50")
        dictionary = get_dictionary(data["dictionary"], source)
        default_length = _length(data.get("marker_length", 0.05), source, "marker_length")
        raw = data.get("compounds")
        if not isinstance(raw, dict) or not raw:
            raise ConfigError(f"{where(source, 'compounds')}: expected a non-empty mapping name -> compound")
        n_ids = dictionary.bytesList.shape[0]
        compounds: dict[str, Compound] = {}
        owners: dict[int, list[str]] = {}
        boards = []
        for name, spec in raw.items():
            compound = _compound(str(name), spec, default_length, n_ids, source, str(data["dictionary"]))
            if isinstance(spec, dict) and "board" in spec:
                boards.append(str(name))
            for marker_id in compound.compound_T_markers:
                previous = owners.setdefault(marker_id, [])
                if previous:
                    # a board's marker may also be read alone by one other compound (same side)
                    if len(previous) > 1 or (previous[0] in boards) == (str(name) in boards):
                        raise ConfigError(f"{where(source, f'compounds.{name}')}: marker id {marker_id} already "
                                          f"belongs to compound {previous[0]!r}; expected each id in one compound "
                                          "(or in one board and one other compound)")
                    other = compounds[previous[0]].marker_lengths[marker_id]
                    if abs(other - compound.marker_lengths[marker_id]) > 1e-7:
                        raise ConfigError(f"{where(source, f'compounds.{name}')}: marker id {marker_id} is "
                                          f"{compound.marker_lengths[marker_id]} m here but {other} m in "
                                          f"{previous[0]!r}; expected one side length per marker")
                previous.append(str(name))
            compounds[str(name)] = compound
        effector = data.get("effector")
        if effector is not None and effector not in compounds:
            raise ConfigError(f"{where(source, 'effector')}: expected the name of a compound "
                              f"({', '.join(compounds)}) or no effector key, got {effector!r}")
        arm = data.get("arm") or {}
        if not isinstance(arm, dict) or set(arm) - set(_ARM_KEYS):
            raise ConfigError(f"{where(source, 'arm')}: expected a mapping with keys {list(_ARM_KEYS)}")
        if arm:
            for key in ("upper_arm", "forearm"):
                if arm.get(key) not in compounds:
                    raise ConfigError(f"{where(source, f'arm.{key}')}: expected a compound name, got {arm.get(key)!r}")
            if arm.get("torso") is not None and arm["torso"] not in compounds:
                raise ConfigError(f"{where(source, 'arm.torso')}: expected a compound name or null, got {arm['torso']!r}")
        arm = {key: arm.get(key) for key in _ARM_KEYS} if arm else {}
        spread = data.get("ink_spread")
        if spread is not None and (isinstance(spread, bool) or not isinstance(spread, (int, float))
                                   or not 0 <= spread < 0.5 * min(min(c.marker_lengths.values()) for c in compounds.values())):
            raise ConfigError(f"{where(source, 'ink_spread')}: expected a length in metres, at least 0 and less than "
                              f"half the smallest marker, got {spread!r}")
        world = data.get("world")
        if world is not None and (world not in compounds or world == effector or world in arm.values()):
            raise ConfigError(f"{where(source, 'world')}: expected the name of a static compound (not the effector "
                              f"or an arm segment), got {world!r}")
        return cls(dictionary_name=str(data["dictionary"]), compounds=compounds, effector=effector,
                   arm=arm, default_length=default_length, ink_spread=None if spread is None else float(spread),
                   boards=tuple(boards), world=world)


def load_marker_map(path: str | Path) -> MarkerMap:
    """Read a marker map YAML file (see the module docstring for its layout)."""
    return MarkerMap.from_dict(load_yaml(path), str(path))


def _length(value: Any, source: str | None, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < 10:
        raise ConfigError(f"{where(source, key)}: expected a marker side length in metres (0 < L < 10), got {value!r}")
    return float(value)


def _marker_id(value: Any, n_ids: int, source: str | None, key: str) -> int:
    try:
        marker_id = int(value)
    except (TypeError, ValueError):
        marker_id = -1
    if isinstance(value, bool) or str(marker_id) != str(value).strip() or not 0 <= marker_id < n_ids:
        raise ConfigError(f"{where(source, key)}: expected a marker id 0..{n_ids - 1} of the dictionary, got {value!r}")
    return marker_id


def _compound(name: str, spec: Any, default_length: float, n_ids: int, source: str | None,
              dictionary: str) -> Compound:
    key = f"compounds.{name}"
    if not isinstance(spec, dict) or not ({"markers", "box", "board"} & set(spec)):
        raise ConfigError(f"{where(source, key)}: expected a mapping with 'markers' (id -> pose), 'box' or 'board'")
    if "board" in spec:
        if set(spec) != {"board"}:
            raise ConfigError(f"{where(source, key)}: a board compound has only 'board' (its marker sizes are the "
                              f"board's), got {sorted(spec)}")
        board = BoardSpec.from_dict(spec["board"], source, f"{key}.board", default_dictionary=dictionary)
        if board.kind == "chessboard":
            raise ConfigError(f"{where(source, key + '.board.type')}: expected charuco or grid (a chessboard has "
                              "no markers to read)")
        if get_dictionary(board.dictionary).bytesList.tobytes() != get_dictionary(dictionary).bytesList.tobytes():
            raise ConfigError(f"{where(source, key + '.board.dictionary')}: expected the map's dictionary "
                              f"{dictionary}, got {board.dictionary}")
        return board_compound(name, board)
    unknown = set(spec) - {"markers", "box", "marker_length"}
    if unknown:
        raise ConfigError(f"{where(source, key)}: unknown keys {sorted(unknown)}; expected markers, box, marker_length")
    length = _length(spec.get("marker_length", default_length), source, f"{key}.marker_length")
    transforms: dict[int, np.ndarray] = {}
    box = spec.get("box")
    if box is not None:
        if not isinstance(box, dict) or not isinstance(box.get("faces"), dict) or "half_extents" not in box:
            raise ConfigError(f"{where(source, key + '.box')}: expected {{half_extents: [x, y, z], faces: {{'+x': id, ...}}}}")
        half = np.asarray(box["half_extents"], dtype=float) if _is_vector(box["half_extents"], 3) else None
        if half is None or np.any(half <= 0):
            raise ConfigError(f"{where(source, key + '.box.half_extents')}: expected 3 positive numbers (m)")
        for face, marker_id in box["faces"].items():
            try:
                T = face_T_marker(str(face), half)
            except ConfigError as exc:
                raise ConfigError(f"{where(source, f'{key}.box.faces')}: {exc}") from None
            transforms[_marker_id(marker_id, n_ids, source, f"{key}.box.faces.{face}")] = T
    markers = spec.get("markers") or {}
    if not isinstance(markers, dict):
        raise ConfigError(f"{where(source, key + '.markers')}: expected a mapping marker id -> {{position, orientation}}")
    for marker_id, pose in markers.items():
        mid = _marker_id(marker_id, n_ids, source, f"{key}.markers.{marker_id}")
        if mid in transforms:
            raise ConfigError(f"{where(source, f'{key}.markers.{marker_id}')}: marker id given twice in this compound")
        transforms[mid] = parse_pose(pose if pose is not None else {}, source, f"{key}.markers.{marker_id}")
    if not transforms:
        raise ConfigError(f"{where(source, key)}: expected at least one marker")
    return Compound(name, transforms, {i: length for i in transforms})


def _is_vector(value: Any, size: int) -> bool:
    try:
        return np.asarray(value, dtype=float).shape == (size,)
    except (TypeError, ValueError):
        return False
