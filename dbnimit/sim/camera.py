"""A pinhole camera in the OpenCV convention, and its OpenGL matrices for PyBullet's renderer.

The camera frame follows OpenCV: x right, y down, z forward (the optical axis). PyBullet (like
OpenGL) wants a view matrix of a camera looking along -z with y up, so the view matrix is
``diag(1, -1, -1, 1) @ camera_T_world``; the projection matrix comes from the vertical field of
view. Pixel coordinates follow OpenCV too: the centre of the pixel in row r, column c is (u, v) = (c, r).
The intrinsics follow from the projection matrix P: fx = P[0,0]·W/2, fy = P[1,1]·H/2; the
principal point of PyBullet's TinyRenderer images is (W/2, H/2 − 1) in that convention — measured
(docs/simulation.md): rendered sphere centroids sit 1.0 px above the nominal (W/2, H/2) at every
image size tried, and within 0.05 px of it horizontally.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from ..poses import invert_transform

__all__ = ["Camera"]

_GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])
# TinyRenderer draws the image one row higher than the nominal OpenGL viewport mapping (measured).
TINY_RENDERER_ROW_OFFSET = 1.0


def _check_transform(name: str, T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ConfigError(f"{name}: expected a finite (4, 4) homogeneous transform, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ConfigError(f"{name}: the upper-left 3x3 block is not a rotation matrix")
    return T


@dataclass
class Camera:
    """Pinhole camera: image size in pixels, vertical field of view ``fov`` (degrees), clip planes (m),
    and its pose ``world_T_camera`` (4, 4) in the OpenCV camera convention (x right, y down, z forward)."""

    width: int = 640
    height: int = 480
    fov: float = 60.0
    near: float = 0.01
    far: float = 10.0
    world_T_camera: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self) -> None:
        if int(self.width) != self.width or int(self.height) != self.height or self.width < 1 or self.height < 1:
            raise ConfigError(f"camera width/height: expected positive integers, got {self.width}x{self.height}")
        self.width, self.height = int(self.width), int(self.height)
        if not 0.0 < float(self.fov) < 180.0:
            raise ConfigError(f"camera fov: expected a vertical field of view in (0, 180) degrees, got {self.fov}")
        if not 0.0 < float(self.near) < float(self.far):
            raise ConfigError(f"camera near/far: expected 0 < near < far, got near={self.near}, far={self.far}")
        self.world_T_camera = _check_transform("camera world_T_camera", self.world_T_camera)

    @classmethod
    def look_at(
        cls,
        eye: np.ndarray,
        target: np.ndarray,
        up: np.ndarray = (0.0, 0.0, 1.0),
        **kwargs,
    ) -> Camera:
        """Camera at ``eye`` whose optical axis points at ``target``, image 'up' as close to ``up`` as possible."""
        eye = np.asarray(eye, dtype=float)
        z = np.asarray(target, dtype=float) - eye
        if np.linalg.norm(z) < 1e-12:
            raise ConfigError("camera look_at: eye and target coincide")
        z /= np.linalg.norm(z)
        x = np.cross(z, np.asarray(up, dtype=float))  # image right = forward x up
        if np.linalg.norm(x) < 1e-9:
            raise ConfigError("camera look_at: the viewing direction is parallel to 'up'; choose another up vector")
        x /= np.linalg.norm(x)
        y = np.cross(z, x)  # image down = -(up projected onto the image plane)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
        return cls(world_T_camera=T, **kwargs)

    @property
    def aspect(self) -> float:
        """Width over height."""
        return self.width / self.height

    @property
    def view_matrix(self) -> np.ndarray:
        """OpenGL view matrix (4, 4) (row-major here; PyBullet takes ``view_matrix.T.ravel()``)."""
        return _GL_FROM_CV @ invert_transform(self.world_T_camera)

    @property
    def projection_matrix(self) -> np.ndarray:
        """OpenGL perspective projection (4, 4), the same matrix as ``computeProjectionMatrixFOV``."""
        f = 1.0 / math.tan(math.radians(self.fov) / 2.0)
        n, fa = float(self.near), float(self.far)
        P = np.zeros((4, 4))
        P[0, 0] = f / self.aspect
        P[1, 1] = f
        P[2, 2] = (fa + n) / (n - fa)
        P[2, 3] = 2.0 * fa * n / (n - fa)
        P[3, 2] = -1.0
        return P

    @property
    def intrinsics(self) -> np.ndarray:
        """3x3 camera matrix K of the rendered images (OpenCV pixel convention): fx = P[0,0]·W/2,
        fy = P[1,1]·H/2, principal point (W/2, H/2 − 1) as measured on TinyRenderer output."""
        P = self.projection_matrix
        return np.array(
            [
                [P[0, 0] * self.width / 2.0, 0.0, self.width / 2.0],
                [0.0, P[1, 1] * self.height / 2.0, self.height / 2.0 - TINY_RENDERER_ROW_OFFSET],
                [0.0, 0.0, 1.0],
            ]
        )

    def project(self, points_world: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N, 2) ``(u, v)`` (OpenCV convention) of world points (N, 3); NaN behind the camera."""
        pts = np.atleast_2d(np.asarray(points_world, dtype=float))
        if pts.shape[-1] != 3:
            raise ConfigError(f"points_world: expected (N, 3) points, got shape {pts.shape}")
        camera_T_world = invert_transform(self.world_T_camera)
        pc = pts @ camera_T_world[:3, :3].T + camera_T_world[:3, 3]
        uvw = pc @ self.intrinsics.T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = uvw[:, :2] / uvw[:, 2:3]
        uv[pc[:, 2] <= 0] = np.nan
        return uv

    def depth_from_buffer(self, buffer: np.ndarray) -> np.ndarray:
        """Metric depth along the optical axis (m) from PyBullet's non-linear depth buffer in [0, 1]."""
        d = np.asarray(buffer, dtype=float)
        n, fa = float(self.near), float(self.far)
        return fa * n / (fa - (fa - n) * d)
