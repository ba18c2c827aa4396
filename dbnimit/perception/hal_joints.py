"""Joint angles of the human-arm-like (HAL) chain from segment rotations (thesis §3.3.1, §4.1.3).

The HAL chain has a 3-DoF ball joint at the shoulder (torso -> upper arm) and one at the elbow
(upper arm -> forearm), each three revolute joints about z, then y, then x of the moving frame
(the cardan sequence z-y-x): parent_R_child = Rz(q1) Ry(q2) Rx(q3), i.e. scipy's intrinsic
``"ZYX"``. A joint's rotation is the child segment's orientation seen from its parent,
parent_R_child = world_R_parent^T world_R_child. (The thesis writes rot(J_i) = rot(M_{i+1})^-1 rot(M_i),
which is the inverse, child_R_parent; with forward kinematics world_R_child = world_R_parent R_joint
the parent-first product is the consistent one.) Each segment's orientation is its marker
compound's (the compound frame is the segment frame); translations are ignored, as in the thesis.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import DataError

__all__ = ["joint_rotation", "ball_joint_angles", "ball_joint_rotation", "hal_joint_angles", "hal_segment_rotations"]


def joint_rotation(world_R_parent: Rotation, world_R_child: Rotation) -> Rotation:
    """The joint rotation parent_R_child = world_R_parent^-1 world_R_child (per time step)."""
    return world_R_parent.inv() * world_R_child


def ball_joint_angles(parent_R_child: Rotation, sequence: str = "ZYX", unwrap: bool = True) -> np.ndarray:
    """Cardan angles (T, 3) of a ball joint, in the order the three joints come along the chain.

    ``sequence`` is scipy's (upper case = intrinsic, about the moving axes). With ``unwrap`` the
    angles are made continuous over time (no jumps of 2 pi). Near the middle angle's singularity
    (±pi/2 for z-y-x) the first and last angle are not separable; scipy then sets the last to 0.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Gimbal lock detected")
        angles = np.atleast_2d(parent_R_child.as_euler(sequence))
    return np.unwrap(angles, axis=0) if unwrap and angles.shape[0] > 1 else angles


def ball_joint_rotation(angles: np.ndarray, sequence: str = "ZYX") -> Rotation:
    """The rotation of a ball joint from its cardan angles (T, 3) (inverse of :func:`ball_joint_angles`)."""
    return Rotation.from_euler(sequence, np.asarray(angles, float))


def _as_rotation(quats: np.ndarray | None, T: int, name: str) -> Rotation:
    if quats is None:
        return Rotation.identity(T)
    q = np.asarray(quats, float)
    if q.shape != (T, 4) or not np.all(np.isfinite(q)):
        raise DataError(f"hal_joint_angles: {name} orientation: expected finite (T={T}, 4) xyzw quaternions, got shape {q.shape}")
    return Rotation.from_quat(q)


def hal_joint_angles(upper_arm: np.ndarray, forearm: np.ndarray, torso: np.ndarray | None = None,
                     sequence: str = "ZYX", unwrap: bool = True) -> np.ndarray:
    """HAL joint angles (T, 6): shoulder (3) then elbow (3), from world orientations (T, 4) xyzw.

    ``torso`` is the shoulder's parent frame; ``None`` means the world (camera) frame.
    """
    upper = np.asarray(upper_arm, float)
    T = upper.shape[0] if upper.ndim == 2 else -1
    world_R_upper = _as_rotation(upper, T, "upper_arm")
    world_R_fore = _as_rotation(forearm, T, "forearm")
    world_R_torso = _as_rotation(torso, T, "torso") if torso is not None else Rotation.identity(T)
    shoulder = ball_joint_angles(joint_rotation(world_R_torso, world_R_upper), sequence, unwrap)
    elbow = ball_joint_angles(joint_rotation(world_R_upper, world_R_fore), sequence, unwrap)
    return np.hstack([shoulder, elbow])


def hal_segment_rotations(q: np.ndarray, torso: Rotation | None = None,
                          sequence: str = "ZYX") -> tuple[Rotation, Rotation]:
    """Forward kinematics of the rotations: (world_R_upper_arm, world_R_forearm) from joint angles (T, 6)."""
    q = np.atleast_2d(np.asarray(q, float))
    if q.shape[1] != 6:
        raise DataError(f"hal_segment_rotations: expected joint angles (T, 6), got shape {q.shape}")
    world_R_torso = Rotation.identity(q.shape[0]) if torso is None else torso
    world_R_upper = world_R_torso * ball_joint_rotation(q[:, 0:3], sequence)
    return world_R_upper, world_R_upper * ball_joint_rotation(q[:, 3:6], sequence)
