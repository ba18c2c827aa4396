"""Task-space relations between an object and the effector (thesis §5.2.1), sampled and regressed.

A relation's position part is the effector relative to the reference pose of the object: in the
world frame p_ee − p_obj, in the object's local frame R_objᵀ (p_ee − p_obj) (invariant to the
object's rotation). Its rotation part (``dims: pose``) is the relative rotation R_objᵀ R_ee,
regressed in the tangent space: the kernel-weighted chordal mean rotation (scipy
``Rotation.mean``) per time step, and the log map of each sample around it. In 2-D the relative
rotation is an angle, wrapped, with a circular mean. The reference pose is the object's live pose,
its pose at the start, or its pose a given number of seconds after the start (the reserved object
name ``effector`` refers to the effector's own pose at such a time).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..demonstration import Demonstration, Trajectory, wrap_angle
from ..errors import DataError
from ..task import EFFECTOR, RelationSpec
from .joints import circular_regression
from .regression import kernel_weights, nadaraya_watson

__all__ = [
    "reference_trajectory",
    "rotation_matrices",
    "relation_samples",
    "regress_rotation",
    "rotation_tangent",
    "angle_quaternions",
    "regress_position",
]


def rotation_matrices(traj: Trajectory) -> np.ndarray:
    """(T, dim, dim) rotations of a trajectory's orientation (identity when it has none)."""
    R = traj.rotation_matrices()
    if R is None:
        return np.broadcast_to(np.eye(traj.dim), (traj.length, traj.dim, traj.dim))
    return R


def _frame(demo: Demonstration, name: str) -> Trajectory:
    if name == EFFECTOR:
        return demo.effector
    if name not in demo.objects:
        raise DataError(
            f"{demo.name}: objects: expected an object {name!r} (named in the task), "
            f"found {', '.join(demo.objects) or 'none'}"
        )
    return demo.objects[name]


def _hold(traj: Trajectory, index: int, T: int) -> Trajectory:
    """The pose at ``index`` held constant over T steps."""
    o = None if traj.orientation is None else np.broadcast_to(traj.orientation[index], (T,) + traj.orientation.shape[1:])
    return Trajectory(np.broadcast_to(traj.position[index], (T, traj.dim)), o)


def reference_trajectory(original: Demonstration, aligned: Demonstration, relation: RelationSpec) -> Trajectory:
    """The reference pose of ``relation`` over the steps of ``aligned``.

    ``live``: the object's pose at each aligned step; ``initial``: its pose at the start of the
    original demonstration; seconds s: its pose at t0 + s of the original (clamped to its end).
    """
    T = aligned.length
    if relation.reference == "live":
        return _frame(aligned, relation.object)
    if relation.reference == "initial":
        return _hold(_frame(original, relation.object), 0, T)
    at = original.t[0] + min(float(relation.reference), original.duration)
    pose = _frame(original.resample(np.array([at])), relation.object)
    return _hold(pose, 0, T)


def relation_samples(
    effector: Trajectory, reference: Trajectory, relation: RelationSpec, demo_name: str = "demo"
) -> tuple[np.ndarray, Rotation | np.ndarray | None]:
    """Relation values per step: the position offset (T, dim) and, for ``dims: pose``, the relative rotation.

    Offset: world frame p_ee − p_obj; object frame R_objᵀ (p_ee − p_obj). Relative rotation
    R_objᵀ R_ee as a scipy Rotation (T,) in 3-D or a wrapped angle (T,) in 2-D.
    """
    offset = np.asarray(effector.position) - np.asarray(reference.position)
    if relation.frame == "object":
        R = rotation_matrices(reference)
        offset = np.einsum("tji,tj->ti", R, offset)
    if relation.dims == "position":
        return offset, None
    if effector.orientation is None:
        raise DataError(
            f"{demo_name}: effector.orientation: expected an orientation for relation {relation.key} (dims: pose)"
        )
    if effector.dim == 2:
        ref_angle = 0.0 if reference.orientation is None else np.asarray(reference.orientation)
        return offset, wrap_angle(np.asarray(effector.orientation) - ref_angle)
    R_ee = Rotation.from_quat(effector.orientation)
    if reference.orientation is None:
        return offset, R_ee
    return offset, Rotation.from_quat(reference.orientation).inv() * R_ee


def angle_quaternions(angles: np.ndarray) -> np.ndarray:
    """xyzw quaternions (L, 4) of 2-D rotation angles (about z)."""
    return Rotation.from_rotvec(np.outer(np.asarray(angles, dtype=float), [0.0, 0.0, 1.0])).as_quat()


def rotation_tangent(rot_mean: np.ndarray, rotations: Rotation | np.ndarray, dim: int) -> np.ndarray:
    """Log map of relative rotations around the mean rotations (both per step): (L, 3) in 3-D, (L, 1) in 2-D."""
    if dim == 2:
        mean_angle = Rotation.from_quat(rot_mean).as_rotvec()[:, 2]
        return wrap_angle(np.asarray(rotations) - mean_angle)[:, None]
    return (Rotation.from_quat(rot_mean).inv() * rotations).as_rotvec()


def regress_rotation(
    t_query: np.ndarray,
    t_samples: np.ndarray,
    rotations: Rotation | np.ndarray,
    dim: int,
    bandwidth: float,
    floor: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Kernel regression of relative rotations: mean rotation (L, 4) xyzw, tangent mean and variance.

    3-D: the kernel-weighted chordal L2 mean (``Rotation.mean(weights=...)``) per query time, then
    the weighted mean and variance of the rotation vectors log(R̄⁻¹ R_n) of the in-band samples
    (L, 3). 2-D: circular mean of the angles, weighted mean and variance of the wrapped residuals
    (L, 1). No sample within 3h → identity mean, variance inf.
    """
    t_query = np.asarray(t_query, dtype=float).reshape(-1)
    L = len(t_query)
    if dim == 2:
        mu, r_mean, var = circular_regression(t_query, t_samples, np.asarray(rotations)[:, None], bandwidth, floor,
                                              centred=True)
        return angle_quaternions(mu[:, 0]), r_mean, var
    weights = kernel_weights(t_query, t_samples, bandwidth)
    rot_mean = np.tile([0.0, 0.0, 0.0, 1.0], (L, 1))
    mean = np.zeros((L, 3))
    var = np.full((L, 3), np.inf)
    for l in range(L):
        band = np.flatnonzero(weights[l] > 0)
        if band.size == 0:
            continue
        w = weights[l, band]
        R_bar = rotations[band].mean(weights=w)
        tangent = (R_bar.inv() * rotations[band]).as_rotvec()
        m, v = _moments(w, tangent)
        rot_mean[l], mean[l], var[l] = R_bar.as_quat(), m, np.maximum(v, floor)
    return rot_mean, mean, var


def _moments(w: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m = w @ x / w.sum()
    return m, w @ (x - m) ** 2 / w.sum()


def regress_position(
    t_query: np.ndarray, t_samples: np.ndarray, offsets: np.ndarray, bandwidth: float, floor: float
) -> tuple[np.ndarray, np.ndarray]:
    """Kernel regression of position offsets (N, dim) → mean and variance (L, dim) (thesis §5.3.1)."""
    return nadaraya_watson(t_query, t_samples, offsets, bandwidth, floor)
