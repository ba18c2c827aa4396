"""IK targets: position (3,) or pose (4, 4), their task error and task Jacobian, for a batch of targets.

Position task: e = p_target − p_tip (m), Jacobian = the linear rows of the geometric Jacobian.
Pose task: e = [p_target − p_tip, w · rotvec(R_target R_tipᵀ)] with w = orientation weight (m/rad);
the rotation vector of R_target R_tipᵀ lives in the world frame, as do the angular Jacobian rows,
which are scaled by the same w so that e ≈ J Δq holds to first order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError

__all__ = ["TaskTargets", "parse_targets"]

_ROTATION_TOLERANCE = 1e-6


@dataclass(frozen=True)
class TaskTargets:
    """A batch of B targets: positions (B, 3) and, for a pose task, rotations (B, 3, 3)."""

    position: np.ndarray
    rotation: np.ndarray | None
    orientation_weight: float

    @property
    def dims(self) -> int:
        """Task-space dimension m: 3 for position targets, 6 for poses."""
        return 3 if self.rotation is None else 6

    def __len__(self) -> int:
        return len(self.position)

    def subset(self, index: np.ndarray) -> "TaskTargets":
        """The targets at ``index`` (an integer or boolean index array)."""
        rotation = None if self.rotation is None else self.rotation[index]
        return TaskTargets(self.position[index], rotation, self.orientation_weight)

    def error(self, world_T_tip: np.ndarray) -> np.ndarray:
        """Task error e (B, m) of tip poses (B, 4, 4) against these targets."""
        e_pos = self.position - world_T_tip[:, :3, 3]
        if self.rotation is None:
            return e_pos
        R_err = self.rotation @ np.swapaxes(world_T_tip[:, :3, :3], -1, -2)
        e_rot = Rotation.from_matrix(R_err).as_rotvec()
        return np.concatenate([e_pos, self.orientation_weight * e_rot], axis=1)

    def jacobian(self, J6: np.ndarray) -> np.ndarray:
        """Task Jacobian (B, m, n) from geometric Jacobians (B, 6, n), linear rows first."""
        if self.rotation is None:
            return J6[:, :3, :]
        return np.concatenate([J6[:, :3, :], self.orientation_weight * J6[:, 3:, :]], axis=1)


def parse_targets(target: np.ndarray, orientation_weight: float, batched: bool) -> TaskTargets:
    """Check and convert a target (3,) / (4, 4), or a batch (B, 3) / (B, 4, 4); bad shapes are ConfigErrors."""
    try:
        arr = np.asarray(target, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"ik target: could not be read as numbers; expected a (3,) position or a (4, 4) pose") from None
    shape = arr.shape[1:] if batched else arr.shape
    expected = "(B, 3) positions or (B, 4, 4) poses" if batched else "a (3,) position or a (4, 4) pose"
    if (batched and arr.ndim < 2) or shape not in ((3,), (4, 4)):
        raise ConfigError(f"ik target: shape {arr.shape}; expected {expected}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError("ik target: contains NaN or infinity; expected finite numbers")
    if not batched:
        arr = arr[None]
    if shape == (3,):
        return TaskTargets(arr.copy(), None, orientation_weight)
    R = arr[:, :3, :3]
    orthonormal = np.abs(R @ np.swapaxes(R, -1, -2) - np.eye(3)).max(axis=(1, 2)) < _ROTATION_TOLERANCE
    proper = np.linalg.det(R) > 0.0
    if not np.all(orthonormal & proper):
        raise ConfigError("ik target: the (4, 4) pose's upper-left 3x3 block is not a rotation matrix")
    return TaskTargets(arr[:, :3, 3].copy(), R.copy(), orientation_weight)
