"""Task-space constraint r_i: relation object ↔ effector ~ N(μ_i(t), diag σ_i²(t)) (thesis §5.1.2 eq. 5.6, §5.2.1).

The kinematic factor e_t = FK(q_t) is folded into this residual (lean design, docs/inference.md):
the effector is not a variable, FK is evaluated inside. Position part: world frame
p_ee − p_obj, object frame R_objᵀ (p_ee − p_obj). Rotation part (``dims: pose``):
log(R_meanᵀ R_objᵀ R_ee) − μ_rot, with Jacobian J_r⁻¹(φ) R_eeᵀ J_ω. The object pose is
conditioned on its observation (see :mod:`dbnimit.factors.observation`). Infinite variance → weight 0.
"""

from __future__ import annotations

import numpy as np

from ._so3 import log_map, right_jacobian_inverse
from ._terms import SliceContext, SliceTerm

NAME = "task_constraint"
DESCRIPTION = "object-effector relation r_i ~ N(mu_i(t), Sigma_i(t)), world or object frame"


def weights(var: np.ndarray, min_variance: float) -> np.ndarray:
    """Whitening weights 1/σ of learned variances: infinite variance → 0, variances floored."""
    var = np.asarray(var, dtype=float)
    w = 1.0 / np.sqrt(np.maximum(np.where(np.isfinite(var), var, 1.0), min_variance))
    return np.where(np.isfinite(var), w, 0.0)


def relation_residual(rel, w: np.ndarray, ctx: SliceContext) -> tuple[np.ndarray, np.ndarray]:
    """Whitened residual (K, d) and Jacobian (K, d, n) of one relation at the context's slices."""
    idx, kin = ctx.idx, ctx.kin
    D = kin.p.shape[1]
    obj_p, obj_R = rel.obj_p[idx], rel.obj_R[idx]
    diff = kin.p - obj_p
    if rel.frame == "object":
        RT = np.swapaxes(obj_R, -1, -2)
        e_pos = np.einsum("kij,kj->ki", RT, diff)
        J_pos = RT @ kin.Jp
    else:
        e_pos, J_pos = diff, kin.Jp
    wk = w[idx]
    r_parts = [(e_pos - rel.mean[idx, :D]) * wk[:, :D]]
    J_parts = [J_pos * wk[:, :D, None]]
    if rel.dims == "pose":
        mean_R = rel.rot_mean_R[idx]
        E = np.swapaxes(mean_R, -1, -2) @ np.swapaxes(obj_R, -1, -2) @ kin.R
        phi = log_map(E)
        J_rot = right_jacobian_inverse(phi) @ np.swapaxes(kin.R, -1, -2) @ kin.Jw
        r_parts.append((phi - rel.mean[idx, D:]) * wk[:, D:])
        J_parts.append(J_rot * wk[:, D:, None])
    return np.concatenate(r_parts, axis=1), np.concatenate(J_parts, axis=1)


def build(problem) -> list:
    """One slice term stacking every relation of the problem (none when the skill has no relations)."""
    rels = list(problem.relations)
    if not rels:
        return []
    ws = [weights(rel.var, problem.settings.min_variance) for rel in rels]
    groups, start = {}, 0
    for rel in rels:
        d = rel.mean.shape[1]
        groups[f"task:{rel.label}"] = slice(start, start + d)
        start += d

    def evaluate(ctx: SliceContext):
        parts = [relation_residual(rel, w, ctx) for rel, w in zip(rels, ws)]
        return np.concatenate([p[0] for p in parts], axis=1), np.concatenate([p[1] for p in parts], axis=1)

    return [SliceTerm(NAME, start, evaluate, groups)]
