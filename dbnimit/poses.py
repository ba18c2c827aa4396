"""The one pose convention of dbnimit, and conversions at the library boundaries.

A pose is a position ``p`` (3,) in metres and a unit quaternion ``quat`` (4,) in scipy's
scalar-last order ``(x, y, z, w)``; as a matrix it is the homogeneous ``world_T_frame`` (4, 4)
that maps frame coordinates to world coordinates. Arrays are time-major: a trajectory of poses
is ``(T, 3)`` + ``(T, 4)`` or ``(T, 4, 4)``. gtsam's ``Pose3`` is converted at its boundary only
(its tangent order is rotation first, then translation). All rotation algebra goes through
:class:`scipy.spatial.transform.Rotation`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "pose_to_matrix",
    "matrix_to_pose",
    "invert_transform",
    "to_gtsam_pose3",
    "from_gtsam_pose3",
]


def pose_to_matrix(p: np.ndarray, quat: np.ndarray | None = None) -> np.ndarray:
    """Homogeneous transform(s) ``(..., 4, 4)`` from position(s) ``(..., 3)`` and xyzw quaternion(s)."""
    p = np.asarray(p, dtype=float)
    T = np.zeros(p.shape[:-1] + (4, 4))
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    if quat is None:
        T[..., :3, :3] = np.eye(3)
    else:
        quat = np.asarray(quat, dtype=float)
        T[..., :3, :3] = Rotation.from_quat(quat.reshape(-1, 4)).as_matrix().reshape(quat.shape[:-1] + (3, 3))
    return T


def matrix_to_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position ``(..., 3)`` and xyzw quaternion ``(..., 4)`` of homogeneous transform(s) ``(..., 4, 4)``."""
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3]
    quat = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat().reshape(R.shape[:-2] + (4,))
    return T[..., :3, 3].copy(), quat


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transform(s) ``a_T_b -> b_T_a`` without a general matrix inverse."""
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def to_gtsam_pose3(T: np.ndarray):
    """gtsam ``Pose3`` of a homogeneous transform (4, 4)."""
    import gtsam

    return gtsam.Pose3(np.asarray(T, dtype=float))


def from_gtsam_pose3(pose) -> np.ndarray:
    """Homogeneous transform (4, 4) of a gtsam ``Pose3``."""
    return np.asarray(pose.matrix(), dtype=float)
