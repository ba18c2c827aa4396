"""Point-mode reproduction by fusion: the product of the relations' Gaussians per time step.

Each learned relation, placed at its reference pose in the new scene, predicts where the effector
should be: mean p_obj + μ (world frame) or p_obj + R_obj μ (object frame), covariance
Σ_world = R Σ_local Rᵀ. Their product (information form: Λ = Σ Λ_i, η = Σ Λ_i μ_i) is the
fused Gaussian — the reproduction of thesis §5.4.1 without kinematics (a free point effector),
as Calinon & Billard combine constraints. Only position parts are fused; orientation parts of
``dims: pose`` relations are ignored here.

When the skill holds the relations' joint covariance (``kernel.covariance: joint``), the relations
are not treated as independent: their predictions share errors (mid-motion, the offset to the
start and the offset to the goal both carry the demos' spread of start-to-goal displacements,
with opposite signs), so the product of independent Gaussians over-weights whichever frame is
nearer. The fused estimate is then the generalised least-squares one, the mean of the joint
Gaussian of the stacked relations conditioned on their all describing the same effector
(:func:`correlated_fusion`); with a block-diagonal covariance it equals the product.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SceneError
from .gaussians import correlated_fusion, product_of_gaussians
from .learning.relations import rotation_matrices
from .learning.skill import RelationConstraint, Skill
from .scene import Scene

__all__ = ["Fused", "fuse", "relation_gaussian", "product_of_gaussians", "correlated_fusion"]


@dataclass(frozen=True, eq=False)
class Fused:
    """The fused effector distribution: time ``t`` (L,) s, ``mean`` (L, dim), ``cov`` (L, dim, dim)."""

    t: np.ndarray
    mean: np.ndarray
    cov: np.ndarray


def relation_gaussian(
    rel: RelationConstraint, scene: Scene, seconds: np.ndarray, duration: float
) -> tuple[np.ndarray, np.ndarray]:
    """The effector mean (L, dim) and precision (L, dim, dim) one relation predicts in ``scene``.

    Object frame: mean p_obj + R μ, precision R diag(1/σ²) Rᵀ; world frame: p_obj + μ,
    diag(1/σ²). Infinite variance gives zero precision (no information).
    """
    ref = scene.reference_pose(rel.spec, seconds, duration)
    p_ref = np.asarray(ref.position, dtype=float)
    mu, var = rel.position_mean, rel.position_var
    info_local = np.where(np.isinf(var), 0.0, 1.0 / np.where(np.isinf(var), 1.0, var))
    if rel.frame == "object":
        R = rotation_matrices(ref)
        mean = p_ref + np.einsum("tij,tj->ti", R, mu)
        precision = np.einsum("tij,tj,tkj->tik", R, info_local, R)
    else:
        mean = p_ref + mu
        precision = np.einsum("tj,jk->tjk", info_local, np.eye(rel.dim))
    return mean, precision


def _fuse_correlated(skill: Skill, scene: Scene, seconds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rotations, origins, means = [], [], []
    L, dim = len(seconds), skill.dim
    for rel in skill.relations:
        ref = scene.reference_pose(rel.spec, seconds, skill.duration)
        R = rotation_matrices(ref) if rel.frame == "object" else np.broadcast_to(np.eye(dim), (L, dim, dim))
        rotations.append(np.asarray(R, dtype=float))
        origins.append(np.asarray(ref.position, dtype=float))
        means.append(rel.position_mean)
    P = dim * len(skill.relations)
    if skill.relation_covariance.shape != (L, P, P):
        raise SceneError(f"fusion: skill {skill.task.name!r}: relation_covariance: expected shape ({L}, {P}, {P}), "
                         f"got {skill.relation_covariance.shape}")
    return correlated_fusion(rotations, origins, means, skill.relation_covariance)


def fuse(skill: Skill, scene: Scene) -> Fused:
    """Reproduce a point-mode skill in ``scene`` by fusing all its relations.

    Product of Gaussians; generalised least squares over their joint covariance when the skill
    has one (``skill.relation_covariance``, learned with ``kernel.covariance: joint``).
    """
    if not isinstance(skill, Skill):
        raise SceneError(f"fuse: expected a dbnimit.Skill, got {type(skill).__name__}")
    if not isinstance(scene, Scene):
        raise SceneError(f"fuse: expected a dbnimit.Scene, got {type(scene).__name__}")
    if not skill.relations:
        raise SceneError(f"fusion: skill {skill.task.name!r} has no task-space relation to fuse")
    scene.require([r.object for r in skill.relations if r.object in skill.task.object_names],
                  dim=skill.dim, what=f"skill {skill.task.name!r}")
    seconds = skill.seconds
    if skill.relation_covariance is not None:
        mean, cov = _fuse_correlated(skill, scene, seconds)
        return Fused(t=seconds, mean=mean, cov=cov)
    gaussians = [relation_gaussian(r, scene, seconds, skill.duration) for r in skill.relations]
    mean, cov = product_of_gaussians([g[0] for g in gaussians], [g[1] for g in gaussians])
    return Fused(t=seconds, mean=mean, cov=cov)
