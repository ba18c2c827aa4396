"""ArUco markers: printable marker images, detection and per-marker pose (thesis §4.1.1).

A marker frame has its origin at the marker centre, x to the right and y up in the printed
image, and z out of the printed face (towards a camera that sees it). Pose comes from the four
sub-pixel corners by ``cv2.solvePnP(..., SOLVEPNP_IPPE_SQUARE)``; corners are refined by
cornerSubPix and then by fitted edge lines (:mod:`.edge_refine`), which removes cornerSubPix's
inward bias on small markers (a pose too far from the camera).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import ConfigError, DataError, where
from ..poses import matrix_to_pose
from .camera_model import CameraIntrinsics, marker_corner_points
from .edge_refine import edge_corners

__all__ = [
    "dictionary_names",
    "get_dictionary",
    "generate_marker_image",
    "marker_corner_points",
    "MarkerDetection",
    "MarkerDetector",
    "CORNER_REFINEMENTS",
]

CORNER_REFINEMENTS = ("edges", "subpix", "none")


def dictionary_names() -> list[str]:
    """Names of the predefined ArUco/AprilTag dictionaries OpenCV provides (``DICT_4X4_50``, ...)."""
    return sorted(name for name in dir(cv2.aruco) if name.startswith("DICT_") and name.upper() == name)


def get_dictionary(name: str, source: str | None = None, key: str = "dictionary") -> cv2.aruco.Dictionary:
    """The predefined dictionary called ``name`` (``DICT_4X4_50`` or ``4x4_50``); unknown names are a ConfigError."""
    if not isinstance(name, str):
        raise ConfigError(f"{where(source, key)}: expected a dictionary name such as DICT_4X4_50, got {name!r}")
    canonical = name.strip().upper()
    if not canonical.startswith("DICT_"):
        canonical = "DICT_" + canonical
    if canonical not in dictionary_names():
        raise ConfigError(f"{where(source, key)}: unknown ArUco dictionary {name!r}; "
                          f"expected one of {', '.join(dictionary_names())}")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, canonical))


def generate_marker_image(dictionary: cv2.aruco.Dictionary, marker_id: int, pixels: int = 200,
                          margin: float = 0.25) -> np.ndarray:
    """A printable grey image of marker ``marker_id``: ``pixels`` wide black square plus a white margin.

    ``margin`` is the white border on each side as a fraction of the marker side (detection needs
    a light quiet zone around the black border).
    """
    n_ids = dictionary.bytesList.shape[0]
    if not 0 <= int(marker_id) < n_ids:
        raise ConfigError(f"marker id {marker_id}: expected 0 <= id < {n_ids} for this dictionary")
    marker = cv2.aruco.generateImageMarker(dictionary, int(marker_id), int(pixels))
    pad = int(round(margin * pixels))
    return cv2.copyMakeBorder(marker, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)


@dataclass(frozen=True)
class MarkerDetection:
    """One detected marker: its image corners and its pose in the camera and in the world."""

    marker_id: int
    corners: np.ndarray          # (4, 2) pixels, OpenCV corner order
    camera_T_marker: np.ndarray  # (4, 4)
    world_T_marker: np.ndarray   # (4, 4)
    distance: float              # m, camera centre to marker centre
    cos_angle: float             # cosine of the angle between the marker normal and the marker->camera ray
    reprojection_error: float    # px, RMS over the four corners
    marker_length: float         # m
    alternative_world_T_marker: np.ndarray | None = None  # the other IPPE solution (planar pose ambiguity)
    ambiguity: float = 0.0       # reprojection error of the best / the other solution: near 1 = cannot tell them apart
    corner_sigma: float | None = None  # px: the corners' σ their edge fits imply in this image (None: not refined)

    @property
    def visibility(self) -> float:
        """The thesis's visibility (§4.1.3): cosine of the viewing angle, clipped at 0."""
        return max(self.cos_angle, 0.0)

    def world_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), xyzw quaternion (4,)) of the marker in the world."""
        return matrix_to_pose(self.world_T_marker)


class MarkerDetector:
    """Detects markers of one dictionary in images and estimates each one's pose.

    ``marker_lengths`` maps marker ids to their black-square side (m); ids not in it use
    ``default_length``; ids for which neither applies (``default_length=None``) are ignored.
    ``refinement``: ``"edges"`` (default: cornerSubPix, then edge-line fit — unbiased), ``"subpix"``
    (OpenCV's CORNER_REFINE_SUBPIX alone) or ``"none"``; ``subpixel=False`` is ``"none"``.
    """

    def __init__(self, dictionary: cv2.aruco.Dictionary | str, intrinsics: CameraIntrinsics,
                 default_length: float | None = 0.05, marker_lengths: dict[int, float] | None = None,
                 subpixel: bool = True, refinement: str = "edges"):
        if isinstance(dictionary, str):
            dictionary = get_dictionary(dictionary)
        if refinement not in CORNER_REFINEMENTS:
            raise ConfigError(f"corner refinement {refinement!r}: expected one of {', '.join(CORNER_REFINEMENTS)}")
        self.refinement = refinement if subpixel else "none"
        params = cv2.aruco.DetectorParameters()
        if self.refinement != "none":
            params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self._cells = int(dictionary.markerSize) + 2 * int(params.markerBorderBits)
        self._detector = cv2.aruco.ArucoDetector(dictionary, params)
        self.intrinsics = intrinsics
        self.default_length = default_length
        self.marker_lengths = dict(marker_lengths or {})

    def detect(self, image: np.ndarray, world_T_camera: np.ndarray | None = None,
               source: str | None = None) -> list[MarkerDetection]:
        """All markers of known length in ``image`` (grey or BGR uint8), sorted by id."""
        gray = _to_gray(image, source)
        h, w = gray.shape
        if (w, h) != (self.intrinsics.width, self.intrinsics.height):
            raise DataError(f"{where(source, 'image size')}: image is {w}x{h} but the intrinsics are for "
                            f"{self.intrinsics.width}x{self.intrinsics.height}")
        world_T_camera = np.eye(4) if world_T_camera is None else np.asarray(world_T_camera, float)
        corners_list, ids, _ = self._detector.detectMarkers(gray)
        if ids is None:
            return []
        out = []
        gray_float = gray.astype(np.float32) if self.refinement == "edges" else None
        lens = (self.intrinsics.K, self.intrinsics.dist)      # edges are fitted undistorted (edge_refine)
        for corners, marker_id in zip(corners_list, ids.ravel()):
            length = self.marker_lengths.get(int(marker_id), self.default_length)
            if length is None:
                continue
            corners = corners.reshape(4, 2).astype(float)
            sigma = None
            if gray_float is not None:
                corners, sigma = edge_corners(gray_float, corners, self._cells, lens=lens)
            detection = self._pose(int(marker_id), corners, float(length), world_T_camera, sigma)
            if detection is not None:
                out.append(detection)
        return sorted(out, key=lambda d: d.marker_id)

    def _pose(self, marker_id: int, corners: np.ndarray, length: float, world_T_camera: np.ndarray,
              corner_sigma: float | None = None) -> MarkerDetection | None:
        obj = marker_corner_points(length)
        K, dist = self.intrinsics.K, self.intrinsics.dist
        # IPPE gives both poses a planar square can have; the second explains the image almost as well
        # when the marker is seen nearly frontally (the well-known flip ambiguity)
        n, rvecs, tvecs, errors = cv2.solvePnPGeneric(obj, corners, K, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if n < 1:
            return None
        poses = []
        for rvec, tvec in zip(rvecs, tvecs):
            T = np.eye(4)
            T[:3, :3] = cv2.Rodrigues(rvec)[0]
            T[:3, 3] = np.asarray(tvec).ravel()
            poses.append(T)
        errors = np.asarray(errors, float).ravel()
        camera_T_marker = poses[0]
        t = camera_T_marker[:3, 3]
        distance = float(np.linalg.norm(t))
        cos_angle = float(camera_T_marker[:3, 2] @ (-t / distance))
        alternative, ambiguity = None, 0.0
        if n > 1 and poses[1][2, 3] > 0:
            alternative = world_T_camera @ poses[1]
            ambiguity = float(errors[0] / errors[1]) if errors[1] > 0 else 1.0
        return MarkerDetection(marker_id=marker_id, corners=corners, camera_T_marker=camera_T_marker,
                               world_T_marker=world_T_camera @ camera_T_marker, distance=distance,
                               cos_angle=cos_angle, reprojection_error=float(errors[0]), marker_length=length,
                               alternative_world_T_marker=alternative, ambiguity=ambiguity,
                               corner_sigma=corner_sigma)


def _to_gray(image: np.ndarray, source: str | None) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise DataError(f"{where(source, 'image')}: expected an 8-bit image, got dtype {image.dtype}")
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY)
    raise DataError(f"{where(source, 'image')}: expected a grey, BGR or BGRA image, got shape {image.shape}")
