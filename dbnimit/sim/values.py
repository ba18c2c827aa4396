"""Checked conversions of the simulator's inputs: vectors of a given size and poses in any accepted form."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ConfigError
from ..poses import matrix_to_pose

__all__ = ["as_vector", "as_pose"]


def as_vector(field: str, value: Any, size: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"{field}: expected {size} numbers, got {value!r}") from None
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{field}: expected {size} finite numbers, got {np.asarray(value).tolist()}")
    return arr


def as_pose(field: str, pose: Any) -> tuple[np.ndarray, np.ndarray]:
    """Position and xyzw quaternion of a pose given as None, (3,) position, (4, 4) matrix,
    ``(position, quaternion)`` pair or ``{"position": ..., "orientation": ...}``."""
    if pose is None:
        return np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
    if isinstance(pose, dict):
        unknown = set(pose) - {"position", "orientation"}
        if unknown or "position" not in pose:
            raise ConfigError(f"{field}: expected keys 'position' and optional 'orientation', got {sorted(pose)}")
        pose = (pose["position"], pose.get("orientation"))
    if isinstance(pose, (tuple, list)) and len(pose) == 2 and np.size(pose[0]) == 3:
        position = as_vector(f"{field} position", pose[0], 3)
        if pose[1] is None:
            return position, np.array([0.0, 0.0, 0.0, 1.0])
        quat = as_vector(f"{field} orientation", pose[1], 4)
        norm = np.linalg.norm(quat)
        if norm < 1e-9:
            raise ConfigError(f"{field} orientation: expected a unit xyzw quaternion, got {quat.tolist()}")
        return position, quat / norm
    try:
        arr = np.asarray(pose, dtype=float) if not isinstance(pose, (str, bytes)) else np.zeros(0)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape == (3,):
        return as_vector(field, arr, 3), np.array([0.0, 0.0, 0.0, 1.0])
    if arr.shape == (4, 4):
        R = arr[:3, :3]
        if not np.all(np.isfinite(arr)) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6):
            raise ConfigError(f"{field}: the (4, 4) matrix is not a rigid transform")
        return matrix_to_pose(arr)
    raise ConfigError(
        f"{field}: expected a (3,) position, a (4, 4) transform, a (position, xyzw quaternion) pair "
        f"or {{'position', 'orientation'}}, got {pose!r}"
    )

