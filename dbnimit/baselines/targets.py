"""Where a skill wants the effector in a new scene: world-frame Gaussians per relation and step.

A learned relation (thesis §5.2.1, §5.3) is a Gaussian over the effector's offset from an object,
``N(μ_i(t), Σ_i(t))``, in the world or the object's frame. Placed in a scene it becomes a Gaussian
over the effector's world position, ``N(x_i(t) + R_i μ_i(t), R_i Σ_i(t) R_iᵀ)``. Both baselines work
with these, in information form (precision ``R diag(1/σ²) Rᵀ``) so that an infinite variance
(no information) is simply a zero precision. Only the position part of a relation is used; a
``pose`` relation's rotation rows are ignored by the baselines (docs/baselines.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from ..errors import SceneError
from ..task import EFFECTOR, RelationSpec

__all__ = ["EffectorTargets", "effector_targets", "wrap_angles", "product_of_gaussians"]

@dataclass(frozen=True)
class EffectorTargets:
    """Per time step and relation, the world-frame Gaussian the effector position should follow."""

    t: np.ndarray  # (L,) seconds since the start
    names: tuple[str, ...]  # one per relation
    mean: np.ndarray  # (L, R, 3) world positions
    precision: np.ndarray  # (L, R, 3, 3) inverse covariances (0 = no information)
    joint_mean: np.ndarray | None  # (L, n)
    joint_precision: np.ndarray | None  # (L, n) 1/σ̃², 0 where σ̃² is infinite

    @property
    def steps(self) -> int:
        """Number of time steps L."""
        return len(self.t)

    def combined(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Product of all relations' Gaussians per step: mean (L, 3), precision (L, 3, 3) and the
        least possible value of Σ_i (x − μ_i)ᵀ P_i (x − μ_i) over x (L,), attained at that mean."""
        return product_of_gaussians(self.mean, self.precision)


def product_of_gaussians(mean: np.ndarray, precision: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean, precision and minimal squared Mahalanobis sum of a product of Gaussians over the
    axis -3/-2 of ``mean (..., R, d)`` / ``precision (..., R, d, d)`` (pseudo-inverse where singular)."""
    total = precision.sum(axis=-3)
    info = np.einsum("...rij,...rj->...i", precision, mean)
    x = np.einsum("...ij,...j->...i", np.linalg.pinv(total, hermitian=True), info)
    diff = mean - x[..., None, :]
    residual = np.einsum("...ri,...rij,...rj->...", diff, precision, diff)
    return x, total, residual


def wrap_angles(a: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-π, π) (differences of circular joint means, §5.3)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def _reference_frames(scene: Any, rel: Any, t: np.ndarray, duration: float,
                      start_pose: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """World positions (L, 3) and rotations (L, 3, 3) of the frame a relation refers to
    (``scene.reference_pose``: live, initial or at a fixed time; the reserved ``effector`` is the start pose)."""
    L = len(t)
    if rel.object == EFFECTOR:
        p, R = start_pose
        return np.broadcast_to(p, (L, 3)), np.broadcast_to(R, (L, 3, 3))
    spec = RelationSpec(object=rel.object, reference=rel.reference, frame=rel.frame,
                        dims=getattr(rel, "dims", "position"))
    pose = scene.reference_pose(spec, t, duration)
    p = np.asarray(pose.position, dtype=float)
    if p.shape != (L, 3):
        raise SceneError(f"scene.objects[{rel.object!r}]: expected 3-D positions, got shape {p.shape[1:]}")
    R = pose.rotation_matrices()
    return p, (np.broadcast_to(np.eye(3), (L, 3, 3)) if R is None else R)


def effector_targets(skill: Any, scene: Any, start_pose: tuple[np.ndarray, np.ndarray],
                     use_joints: bool = True) -> EffectorTargets:
    """World-frame effector Gaussians of every relation of ``skill`` placed in ``scene``.

    ``start_pose`` (position, rotation matrix) is the effector's pose at the start; it is the
    object of relations to the reserved name ``"effector"``.
    """
    time = np.asarray(skill.time, dtype=float)
    t = time * float(skill.duration)
    L = len(t)
    relations = list(skill.relations)
    mean = np.zeros((L, len(relations), 3))
    precision = np.zeros((L, len(relations), 3, 3))
    names = []
    for r, rel in enumerate(relations):
        mu = np.asarray(rel.mean, dtype=float)[:, :3]
        var = np.asarray(rel.var, dtype=float)[:, :3]
        if mu.shape != (L, 3) or var.shape != (L, 3):
            raise SceneError(
                f"skill.relations[{r}] ({rel.object}): expected mean/var of shape ({L}, ≥3) for a 3-D "
                f"scene, got {np.shape(rel.mean)} / {np.shape(rel.var)}"
            )
        inv_var = np.where(np.isfinite(var) & (var > 0), 1.0 / np.where(var > 0, var, 1.0), 0.0)
        p_obj, R_obj = _reference_frames(scene, rel, t, float(skill.duration), start_pose)
        R = R_obj if rel.frame == "object" else np.broadcast_to(np.eye(3), (L, 3, 3))
        mean[:, r] = p_obj + np.einsum("lij,lj->li", R, mu)
        precision[:, r] = np.einsum("lij,lj,lkj->lik", R, inv_var, R)
        names.append(f"{rel.object}@{rel.reference}/{rel.frame}")
    joint_mean = joint_precision = None
    joints = getattr(skill, "joints", None)
    if use_joints and joints is not None:
        joint_mean = np.asarray(joints.mean, dtype=float)
        jvar = np.asarray(joints.var, dtype=float)
        joint_precision = np.where(np.isfinite(jvar) & (jvar > 0), 1.0 / np.where(jvar > 0, jvar, 1.0), 0.0)
    return EffectorTargets(t, tuple(names), mean, precision, joint_mean, joint_precision)
