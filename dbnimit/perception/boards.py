"""Printed boards: ChArUco, chessboard and ArUco grid boards, for calibration and as bodies in the marker map.

A board is declared by its kind, its squares (columns × rows, as OpenCV counts them), the square and marker
sizes (m) and, for boards with markers, the ArUco dictionary. OpenCV's board objects do the detection.

**Frames.** The board frame is OpenCV's: origin at the board's top-left outer corner as printed (the
chessboard's outer corner for ChArUco and chessboard boards, the first marker's top-left corner for a
grid), x along the columns, y *down* the rows, z *into* the print — so a pose from OpenCV's board
functions (``solvePnP`` over ``board.getObjPoints()``) is a ``camera_T_board`` in this frame as it is.
dbnimit's marker frame (:mod:`.markers`) has y *up* and z *out of* the print: each of a board's markers sits
at ``board_T_marker`` = its centre, turned 180° about x (checked by the tests: the marker's corners in
dbnimit's order land on ``board.getObjPoints()``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from ..errors import ConfigError, where
from .compounds import Compound
from .markers import get_dictionary

__all__ = ["BOARD_KINDS", "BoardSpec", "board_compound", "board_T_marker_from_corners", "FLIP_X"]

BOARD_KINDS = ("charuco", "chessboard", "grid")
_KEYS = {"type", "dictionary", "squares", "square_length", "marker_length", "separation", "first_id", "legacy"}
FLIP_X = np.diag([1.0, -1.0, -1.0])
"""Rotation from dbnimit's marker frame (y up, z out of the print) to OpenCV's board frame (y down, z in)."""


@dataclass(frozen=True)
class BoardSpec:
    """A printed board: ``kind`` (charuco | chessboard | grid), ``squares`` (columns, rows) — for a grid the
    markers across and down — square side (charuco, chessboard), marker side (charuco, grid), the gap between a
    grid's markers, the dictionary and the first marker id (charuco, grid), and OpenCV's legacy ChArUco layout
    (boards printed by OpenCV before 4.6 with an even number of rows start with a marker, not a black square)."""

    kind: str
    squares: tuple[int, int]
    square_length: float | None = None
    marker_length: float | None = None
    dictionary: str | None = None
    separation: float | None = None
    first_id: int = 0
    legacy: bool = False

    @classmethod
    def from_dict(cls, data: Any, source: str | None = None, key: str = "board",
                  default_dictionary: str | None = None) -> "BoardSpec":
        """Parse and check a board declaration; every problem is a ConfigError naming the key."""
        if not isinstance(data, dict):
            raise ConfigError(f"{where(source, key)}: expected a mapping with type, squares, square_length, ...")
        unknown = set(data) - _KEYS
        if unknown:
            raise ConfigError(f"{where(source, key)}: unknown keys {sorted(unknown)}; expected {sorted(_KEYS)}")
        kind = data.get("type")
        if kind not in BOARD_KINDS:
            raise ConfigError(f"{where(source, key + '.type')}: expected one of {', '.join(BOARD_KINDS)}, got {kind!r}")
        squares = data.get("squares")
        if (not isinstance(squares, (list, tuple)) or len(squares) != 2
                or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 2 for n in squares)):
            raise ConfigError(f"{where(source, key + '.squares')}: expected [columns, rows], two integers >= 2, "
                              f"got {squares!r}")
        needs = {"charuco": ("square_length", "marker_length"), "chessboard": ("square_length",),
                 "grid": ("marker_length", "separation")}[kind]
        lengths = {}
        for name in ("square_length", "marker_length", "separation"):
            value = data.get(name)
            if value is None:
                if name in needs:
                    raise ConfigError(f"{where(source, f'{key}.{name}')}: missing; a {kind} board needs "
                                      f"{', '.join(needs)} (m)")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < 10:
                raise ConfigError(f"{where(source, f'{key}.{name}')}: expected a length in metres (0 < L < 10), "
                                  f"got {value!r}")
            lengths[name] = float(value)
        if kind == "charuco" and lengths["marker_length"] >= lengths["square_length"]:
            raise ConfigError(f"{where(source, key + '.marker_length')}: expected less than square_length "
                              f"({lengths['square_length']}), got {lengths['marker_length']}")
        dictionary = data.get("dictionary", default_dictionary)
        if kind != "chessboard":
            if dictionary is None:
                raise ConfigError(f"{where(source, key + '.dictionary')}: missing; expected a name such as DICT_4X4_50")
            get_dictionary(dictionary, source, f"{key}.dictionary")
        first_id = data.get("first_id", 0)
        if isinstance(first_id, bool) or not isinstance(first_id, int) or first_id < 0:
            raise ConfigError(f"{where(source, key + '.first_id')}: expected a marker id >= 0, got {first_id!r}")
        legacy = data.get("legacy", False)
        if not isinstance(legacy, bool):
            raise ConfigError(f"{where(source, key + '.legacy')}: expected true or false, got {legacy!r}")
        spec = cls(kind=kind, squares=(int(squares[0]), int(squares[1])), dictionary=dictionary,
                   first_id=int(first_id), legacy=legacy, **lengths)
        if spec.kind != "chessboard":
            n_ids = get_dictionary(dictionary).bytesList.shape[0]
            if spec.first_id + spec.marker_count > n_ids:
                raise ConfigError(f"{where(source, key)}: the board needs marker ids {spec.first_id}.."
                                  f"{spec.first_id + spec.marker_count - 1}, but {dictionary} has only {n_ids}")
        return spec

    def to_dict(self) -> dict[str, Any]:
        """A YAML-ready mapping (inverse of :meth:`from_dict`)."""
        out: dict[str, Any] = {"type": self.kind, "squares": list(self.squares)}
        for name in ("square_length", "marker_length", "separation"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        if self.kind != "chessboard":
            out.update(dictionary=self.dictionary, first_id=self.first_id)
        if self.legacy:
            out["legacy"] = True
        return out

    @property
    def marker_count(self) -> int:
        """Number of ArUco markers on the board (0 for a chessboard)."""
        cols, rows = self.squares
        return {"charuco": (cols * rows) // 2, "grid": cols * rows, "chessboard": 0}[self.kind]

    @property
    def marker_ids(self) -> list[int]:
        """The board's marker ids, in OpenCV's order."""
        return list(range(self.first_id, self.first_id + self.marker_count))

    def opencv_board(self) -> cv2.aruco.Board | None:
        """The OpenCV board object (``CharucoBoard`` / ``GridBoard``); None for a plain chessboard."""
        if self.kind == "chessboard":
            return None
        dictionary = get_dictionary(self.dictionary)
        ids = np.array(self.marker_ids, dtype=np.int32)
        if self.kind == "charuco":
            board = cv2.aruco.CharucoBoard(self.squares, self.square_length, self.marker_length, dictionary, ids)
            board.setLegacyPattern(self.legacy)
            return board
        return cv2.aruco.GridBoard(self.squares, self.marker_length, self.separation, dictionary, ids)

    def corner_points(self) -> np.ndarray:
        """(n, 3) the board's calibration corners in the board frame: the chessboard's inner corners (charuco,
        chessboard; row by row, as ``findChessboardCorners`` and ChArUco corner ids order them) or every
        marker corner (grid)."""
        if self.kind == "grid":
            return np.concatenate(self.opencv_board().getObjPoints()).astype(float)
        cols, rows = self.squares
        jj, ii = np.mgrid[1:rows, 1:cols]
        return np.column_stack([ii.ravel(), jj.ravel(), np.zeros(ii.size)]) * self.square_length

    def image(self, pixels_per_square: int = 100, margin_squares: float = 0.5) -> np.ndarray:
        """A printable grey image of the board with a white margin (``margin_squares`` squares wide)."""
        cols, rows = self.squares
        px = int(pixels_per_square)
        size = (int(round(cols * px)), int(round(rows * px)))
        if self.kind == "chessboard":
            jj, ii = np.mgrid[0:size[1], 0:size[0]]
            image = np.where(((ii // px) + (jj // px)) % 2 == 0, 0, 255).astype(np.uint8)
        else:
            image = self.opencv_board().generateImage(size, marginSize=0, borderBits=1)
        pad = int(round(margin_squares * px))
        return cv2.copyMakeBorder(image, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)


def board_T_marker_from_corners(corners: np.ndarray) -> np.ndarray:
    """``board_T_marker`` (4x4) of a marker whose corners (4, 3) OpenCV's board lists (top-left, top-right,
    bottom-right, bottom-left as printed): at their centre, dbnimit's marker frame turned 180° about x."""
    corners = np.asarray(corners, float)
    T = np.eye(4)
    x = corners[1] - corners[0]
    y_down = corners[3] - corners[0]
    x /= np.linalg.norm(x)
    y_down /= np.linalg.norm(y_down)
    # a board's markers lie in its plane with its axes: the marker's y (up as printed) is the board's -y
    T[:3, :3] = np.column_stack([x, -y_down, np.cross(x, -y_down)])
    T[:3, 3] = corners.mean(axis=0)
    return T


def board_compound(name: str, spec: BoardSpec) -> Compound:
    """The board as one body of the marker map: its markers at their place on the print, in the board frame."""
    board = spec.opencv_board()
    if board is None:
        raise ConfigError(f"compounds.{name}.board: a plain chessboard has no markers; expected a charuco or grid board")
    transforms, lengths = {}, {}
    for marker_id, corners in zip(np.asarray(board.getIds()).ravel(), board.getObjPoints()):
        corners = np.asarray(corners, float).reshape(4, 3)
        transforms[int(marker_id)] = board_T_marker_from_corners(corners)
        lengths[int(marker_id)] = float(spec.marker_length)
    return Compound(name, transforms, lengths)
