"""Camera intrinsics (pinhole + OpenCV distortion) and the per-marker noise model.

The camera follows the OpenCV convention: x right, y down, z forward (optical axis). The noise
model gives the standard deviation of a marker pose estimate from its distance to the camera and
its viewing angle (angle between the marker normal and the marker-to-camera direction); see
docs/perception.md for the formula and how its constants were fitted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import nnls

from ..errors import ConfigError, where
from ..fileio import load_yaml
from ..poses import pose_to_matrix

__all__ = ["CameraIntrinsics", "MarkerNoiseModel", "CornerNoiseModel", "load_camera", "load_ink_spread",
           "load_corner_noise", "parse_pose", "fit_noise_model"]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics with OpenCV distortion coefficients (k1, k2, p1, p2[, k3, ...])."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_dict(cls, data: Any, source: str | None = None) -> "CameraIntrinsics":
        """Intrinsics from a mapping with fx, fy, cx, cy, width, height and optional dist; checks every field."""
        if not isinstance(data, dict):
            raise ConfigError(f"{where(source, 'intrinsics')}: expected a mapping with fx, fy, cx, cy, width, height")
        values = {}
        for key in ("fx", "fy", "cx", "cy"):
            values[key] = _positive_float(data, key, source, allow_zero=key in ("cx", "cy"))
        for key in ("width", "height"):
            value = data.get(key)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ConfigError(f"{where(source, key)}: expected a positive integer (pixels), got {value!r}")
            values[key] = value
        dist = data.get("dist", data.get("dist_coeffs", [0.0] * 5))
        try:
            dist_arr = np.asarray(dist, dtype=float).ravel()
        except (TypeError, ValueError):
            raise ConfigError(f"{where(source, 'dist')}: expected a list of 4, 5, 8, 12 or 14 numbers, got {dist!r}") from None
        if dist_arr.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(dist_arr)):
            raise ConfigError(f"{where(source, 'dist')}: expected 4, 5, 8, 12 or 14 finite numbers, got {dist!r}")
        return cls(dist=dist_arr, **values)

    def to_dict(self) -> dict[str, Any]:
        """A YAML-ready mapping (inverse of :meth:`from_dict`)."""
        return {"fx": float(self.fx), "fy": float(self.fy), "cx": float(self.cx), "cy": float(self.cy),
                "width": int(self.width), "height": int(self.height), "dist": [float(v) for v in self.dist]}


def _positive_float(data: dict, key: str, source: str | None, allow_zero: bool = False) -> float:
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ConfigError(f"{where(source, key)}: expected a number (pixels), got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        raise ConfigError(f"{where(source, key)}: expected a positive number (pixels), got {value!r}")
    return float(value)


def load_camera(path: str | Path) -> tuple[CameraIntrinsics, np.ndarray]:
    """Intrinsics and ``world_T_camera`` (4x4; identity when the file has no ``world_T_camera``) from YAML.

    The optional pose is ``world_T_camera: {position: [x, y, z], orientation: [x, y, z, w]}`` or a
    4x4 nested list, in the OpenCV camera convention (z forward, y down).
    """
    source = str(path)
    data = load_yaml(path)
    intrinsics = CameraIntrinsics.from_dict(data, source)
    return intrinsics, parse_pose(data.get("world_T_camera"), source, "world_T_camera")


def load_ink_spread(path: str | Path) -> float | None:
    """The ``ink_spread`` (m) a camera YAML carries (``dbnimit calibrate`` measures it on a ChArUco board), or None."""
    data = load_yaml(path)
    value = data.get("ink_spread") if isinstance(data, dict) else None
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not -0.01 < value < 0.01:
        raise ConfigError(f"{where(str(path), 'ink_spread')}: expected a length in metres (|x| < 0.01), got {value!r}")
    return float(value)


def parse_pose(value: Any, source: str | None, key: str) -> np.ndarray:
    """A 4x4 transform from ``None`` (identity), a 4x4 nested list, or ``{position, orientation (xyzw)}``."""
    if value is None:
        return np.eye(4)
    if isinstance(value, dict):
        unknown = set(value) - {"position", "orientation"}
        if unknown:
            raise ConfigError(f"{where(source, key)}: unknown keys {sorted(unknown)}; expected position, orientation (xyzw)")
        p = _vector(value.get("position", [0.0, 0.0, 0.0]), 3, source, f"{key}.position")
        q = _vector(value.get("orientation", [0.0, 0.0, 0.0, 1.0]), 4, source, f"{key}.orientation (xyzw)")
        norm = np.linalg.norm(q)
        if norm < 1e-9:
            raise ConfigError(f"{where(source, key + '.orientation')}: expected a unit quaternion (x, y, z, w), got zeros")
        return pose_to_matrix(p, q / norm)
    T = _vector(value, 16, source, f"{key} (4x4 matrix)").reshape(4, 4)
    R = T[:3, :3]
    if not np.allclose(T[3], [0, 0, 0, 1]) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ConfigError(f"{where(source, key)}: expected a rigid 4x4 transform (orthonormal rotation, last row 0 0 0 1)")
    return T


def _vector(value: Any, size: int, source: str | None, key: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ConfigError(f"{where(source, key)}: expected {size} numbers, got {value!r}") from None
    if arr.size != size or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{where(source, key)}: expected {size} finite numbers, got {value!r}")
    return arr


@dataclass(frozen=True)
class MarkerNoiseModel:
    """Per-axis standard deviation of a single-marker pose estimate.

    sigma(d, theta) = (a + b * (d / L)^2) / max(cos(theta), cos_min), for position (m) and
    rotation (rad), with d the camera distance, L the marker side length and theta the viewing
    angle. Error grows with the square of distance (the marker's image shrinks with 1/d, depth
    error grows with d^2 / (f L)) and with 1/cos(theta) (foreshortening). Defaults fitted by
    ``dbnimit bench perception`` on synthetic 640x480 images, f = 554 px, L = 0.05 m
    (docs/benchmarks.md, "Perception").
    """

    position_a: float = 0.0
    position_b: float = 1.37e-5
    rotation_a: float = 0.0
    rotation_b: float = 1.07e-4
    reference_length: float = 0.05
    cos_min: float = 0.2

    def sigmas(self, distance: np.ndarray | float, cos_angle: np.ndarray | float,
               marker_length: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(sigma_position [m], sigma_rotation [rad]) for marker(s) at ``distance`` seen at ``cos_angle``."""
        length = self.reference_length if marker_length is None else marker_length
        d2 = (np.asarray(distance, dtype=float) / length) ** 2
        inv_cos = 1.0 / np.maximum(np.asarray(cos_angle, dtype=float), self.cos_min)
        # position error also scales with the marker size for a fixed d / L ratio
        scale = length / self.reference_length
        sigma_p = (self.position_a + self.position_b * d2) * inv_cos * scale
        sigma_r = (self.rotation_a + self.rotation_b * d2) * inv_cos
        return sigma_p, sigma_r


@dataclass(frozen=True)
class CornerNoiseModel:
    """Per-axis σ of one marker's pose from the noise of its detected corners, through the camera.

    A corner's pixel σ is ``corner_sigma / cos(θ)^angle_power`` (a marker seen at a grazing angle is a thin sliver
    whose edges are fitted over fewer pixels); the pose covariance is σ_c² (JᵀJ)⁻¹ with J the Jacobian of the four
    corners' projections with respect to the pose (``cv2.projectPoints``), so distance, viewing angle, marker
    size, focal length and lens distortion all enter as they act, and the calibration's own uncertainty
    (``focal_sigma``, ``principal_sigma``) adds d σ at distance d. ``corner_sigma`` is the one number to measure:
    ``dbnimit calibrate`` writes it (``marker_corner_sigma``, the markers' corner residuals against the pose the
    ChArUco chessboard corners give). ``angle_power`` 1.5: the ratio error / σ came out flattest over 0–75° on
    synthetic renders (docs/perception.md, "Errors that match the model").

    ``edge_scale``: with it, a marker whose detection measured its own corner σ in the image (the scatter of its
    edge fits, :func:`dbnimit.perception.edge_refine.edge_corners`: noise, blur, a smeared print and the marker's
    size in pixels all widen it) has the corner σ ``edge_scale`` × that, instead of the one-number model;
    ``dbnimit calibrate`` measures the scale on the ChArUco markers (``edge_sigma_scale``).

    ``translation_ratio`` κ: the corner covariance of one marker is σ² (κ² P_t + P_d), with P_t the projector onto
    the marker's image translation (all four corners moving alike) and P_d onto its deformations about its centre;
    κ = 1 (the default) is four independent corners. Measured on rendered ChArUco boards against exact truth, a
    marker's centroid is 1.5–3× more precise than that (κ 0.35–0.7 under the six effects of ``bench perception``),
    but a board's pose is *not* predicted better with it: neighbouring markers' centroid errors are alike (blur and
    the print's surroundings shift them together), and with κ 0.5 the board's error / σ came out 0.6–2.3 against
    0.3–1.3 with independent corners (docs/perception.md). A camera file's ``marker_translation_ratio`` sets it.
    """

    corner_sigma: float = 0.11
    angle_power: float = 1.5
    cos_min: float = 0.1
    focal_sigma: float = 0.0      # relative σ of the focal length (calibration's std of fx / fx): depth σ = d · this
    principal_sigma: float = 0.0  # σ of the principal point / f (RMS of cx's and cy's std): lateral σ = d · this
    edge_scale: float | None = None   # corner σ / edge-fit σ (calibrate's edge_sigma_scale); None: corner_sigma only
    translation_ratio: float = 1.0    # κ: σ of a marker's translation mode / σ of its deformations (1: independent)

    def marker_corner_covariance(self) -> np.ndarray:
        """(8, 8) one marker's corner covariance in units of its corner σ², rows (u0, v0, u1, v1, ...) as
        ``cv2.projectPoints`` orders them: κ² P_t + P_d."""
        P_t = np.kron(np.full((4, 4), 0.25), np.eye(2))
        return self.translation_ratio ** 2 * P_t + (np.eye(8) - P_t)

    def focal_term(self, distance: float) -> float:
        """m²: the per-axis variance the calibration's own uncertainty adds at ``distance``: depth d σ_f along the
        ray and d σ_c across it, on each of the two lateral axes (over 3 axes)."""
        return distance ** 2 * (self.focal_sigma ** 2 + 2.0 * self.principal_sigma ** 2) / 3.0

    def corner_px(self, cos_angle: float, edge_sigma: float | None = None) -> float:
        """px: σ of one corner of a marker seen at ``cos_angle``: ``edge_scale`` × its measured ``edge_sigma`` when
        both are known, else ``corner_sigma / cos(θ)^angle_power``."""
        if self.edge_scale is not None and edge_sigma is not None and np.isfinite(edge_sigma) and edge_sigma > 0:
            return float(self.edge_scale * edge_sigma)
        return float(self.corner_sigma / max(cos_angle, self.cos_min) ** self.angle_power)

    def marker_sigmas(self, camera_T_marker: np.ndarray, marker_length: float, cos_angle: float,
                      intrinsics: CameraIntrinsics, edge_sigma: float | None = None) -> tuple[float, float]:
        """(σ position m, σ rotation rad), RMS per axis, of a marker at ``camera_T_marker``; ``edge_sigma``: the
        corner σ its edge fits measured (px, ``MarkerDetection.corner_sigma``), used with ``edge_scale``."""
        import cv2

        rvec = cv2.Rodrigues(np.asarray(camera_T_marker, float)[:3, :3])[0]
        J = cv2.projectPoints(marker_corner_points(marker_length), rvec, np.asarray(camera_T_marker, float)[:3, 3],
                              intrinsics.K, np.asarray(intrinsics.dist, float))[1][:, :6]
        sigma_c = self.corner_px(cos_angle, edge_sigma)
        try:
            A = np.linalg.inv(J.T @ J)
        except np.linalg.LinAlgError:
            return 1.0, np.pi
        cov = sigma_c ** 2 * (A @ J.T @ self.marker_corner_covariance() @ J @ A)
        distance = float(np.linalg.norm(np.asarray(camera_T_marker, float)[:3, 3]))
        sigma_p = np.sqrt(max(np.trace(cov[3:, 3:]), 0.0) / 3.0 + self.focal_term(distance))
        return float(sigma_p), float(min(np.sqrt(max(np.trace(cov[:3, :3]), 0.0) / 3.0), np.pi))


def load_corner_noise(path: str | Path) -> "CornerNoiseModel":
    """The :class:`CornerNoiseModel` of a camera YAML: its ``marker_corner_sigma`` (px) and the relative σ of fx
    and of the principal point (``calibration.std_px`` / fx), as ``dbnimit calibrate`` writes them; the defaults
    (and no calibration uncertainty) where they are absent."""
    data = load_yaml(path)
    data = data if isinstance(data, dict) else {}
    value = data.get("marker_corner_sigma", CornerNoiseModel.corner_sigma)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < 100:
        raise ConfigError(f"{where(str(path), 'marker_corner_sigma')}: expected a positive number of pixels, "
                          f"got {value!r}")
    std = (data.get("calibration") or {}).get("std_px", {}) if isinstance(data.get("calibration"), dict) else {}
    std = std if isinstance(std, dict) else {}
    fx = data.get("fx")
    relative = {}
    for key in ("fx", "cx", "cy"):
        v = std.get(key, 0.0)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not isinstance(fx, (int, float)) or fx <= 0 \
                or not 0 <= v < fx:
            raise ConfigError(f"{where(str(path), f'calibration.std_px.{key}')}: expected a standard deviation "
                              f"(px, below fx), got {v!r}")
        relative[key] = float(v) / float(fx)
    scale = data.get("edge_sigma_scale")
    if scale is not None and (isinstance(scale, bool) or not isinstance(scale, (int, float)) or not 0 < scale < 1000):
        raise ConfigError(f"{where(str(path), 'edge_sigma_scale')}: expected a positive number, got {scale!r}")
    ratio = data.get("marker_translation_ratio", CornerNoiseModel.translation_ratio)
    if isinstance(ratio, bool) or not isinstance(ratio, (int, float)) or not 0 < ratio <= 10:
        raise ConfigError(f"{where(str(path), 'marker_translation_ratio')}: expected a positive number (at most 10; "
                          f"1 for independent corners), got {ratio!r}")
    return CornerNoiseModel(corner_sigma=float(value), focal_sigma=relative["fx"],
                            edge_scale=None if scale is None else float(scale), translation_ratio=float(ratio),
                            principal_sigma=float(np.sqrt(0.5 * (relative["cx"] ** 2 + relative["cy"] ** 2))))


def fit_noise_model(distance: np.ndarray, cos_angle: np.ndarray, position_error: np.ndarray,
                    rotation_error: np.ndarray, marker_length: float, cos_min: float = 0.2) -> MarkerNoiseModel:
    """Fit the constants of :class:`MarkerNoiseModel` to measured errors by non-negative least squares.

    ``position_error`` (m) and ``rotation_error`` (rad) are error norms of single estimates. For an
    isotropic 3-D Gaussian error of per-axis sigma the norm has mean sigma * sqrt(8 / pi), so the
    linear model sigma = (a + b d2) / cos is fitted to norm * sqrt(pi / 8).
    """
    d2 = (np.asarray(distance, float) / marker_length) ** 2
    inv_cos = 1.0 / np.maximum(np.asarray(cos_angle, float), cos_min)
    scale = marker_length / MarkerNoiseModel.reference_length
    A = np.column_stack([inv_cos, d2 * inv_cos])
    to_sigma = np.sqrt(np.pi / 8.0)
    (pa, pb), _ = nnls(A * scale, np.asarray(position_error, float) * to_sigma)
    (ra, rb), _ = nnls(A, np.asarray(rotation_error, float) * to_sigma)
    return MarkerNoiseModel(position_a=float(pa), position_b=float(pb), rotation_a=float(ra),
                            rotation_b=float(rb), cos_min=cos_min)


def marker_corner_points(length: float) -> np.ndarray:
    """The four corners (4, 3) of a marker of side ``length`` in its own frame, in OpenCV's order
    (top-left, top-right, bottom-right, bottom-left as printed), as SOLVEPNP_IPPE_SQUARE expects."""
    h = 0.5 * float(length)
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
