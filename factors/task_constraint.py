"""Task-space constraint r_i: relation object ↔ effector ~ N(μ_i(t), diag σ_i²(t)) (thesis §5.1.2 eq. 5.6, §5.2.1).

The kinematic factor e_t = FK(q_t) is folded into this residual (lean design, docs/inference.md):
the effector is not a variable, FK is evaluated inside. Position part: world frame
p_ee − p_obj, object frame R_objᵀ (p_ee − p_obj). Rotation part (``dims: pose``):
log(R_meanᵀ R_objᵀ R_ee) − μ_rot, with Jacobian J_r⁻¹(φ) R_eeᵀ J_ω. The object pose is
conditioned on its observation (see :mod:`dbnimit.factors.observation`). Infinite variance → weight 0.

Every relation of a problem is evaluated in one vectorised pass (:class:`StackedRelations`): the
per-slice constants — the whitened position maps diag(w) R_objᵀ, the whitened means, and
M = R_meanᵀ R_objᵀ of the rotation rows — are formed once in :func:`build`, so a call is a handful
of batched products plus the closed-form SO(3) log and J_r⁻¹ of :mod:`._so3`.
"""

from __future__ import annotations

import numpy as np

from ._so3 import log_map_with_angle, right_jacobian_inverse
from ._terms import SliceContext, SliceTerm

NAME = "task_constraint"
DESCRIPTION = "object-effector relation r_i ~ N(mu_i(t), Sigma_i(t)), world or object frame"
JUDGED = False  # learned rows: the fused test of inference/judge.py judges them


def weights(var: np.ndarray, min_variance: float) -> np.ndarray:
    """Whitening weights 1/σ of learned variances: infinite variance → 0, variances floored."""
    var = np.asarray(var, dtype=float)
    w = 1.0 / np.sqrt(np.maximum(np.where(np.isfinite(var), var, 1.0), min_variance))
    return np.where(np.isfinite(var), w, 0.0)


class StackedRelations:
    """Every relation's rows of a problem, evaluated together; constants per slice precomputed.

    Rows are relation by relation, each [position (D), rotation (3) for pose relations]. Position rows
    of relation i: G_i (p − p_obj) − wμ with G_i = diag(w) A_i, A_i = R_objᵀ (object frame) or I,
    held per slice (L, D, D) with wμ (L, D). Rotation rows:
    w ⊙ (log(M_i R_ee) − μ_rot) with M_i = R_meanᵀ R_objᵀ (L, 3, 3), Jacobian diag(w) J_r⁻¹(φ) R_eeᵀ J_ω.
    """

    def __init__(self, relations: list, min_variance: float) -> None:
        rels = list(relations)
        self.rows = sum(rel.mean.shape[1] for rel in rels)
        D = rels[0].obj_p.shape[1]
        self.D = D
        pos_cols, rot_cols, G, obj_p, w_mean_p = [], [], [], [], []
        M, w_rot, w_mean_rot = [], [], []
        start = 0
        for rel in rels:
            w = weights(rel.var, min_variance)
            pos_cols.extend(range(start, start + D))
            A = np.swapaxes(rel.obj_R, -1, -2) if rel.frame == "object" else np.broadcast_to(np.eye(D), rel.obj_R.shape)
            G.append(w[:, :D, None] * A)
            obj_p.append(rel.obj_p)
            w_mean_p.append(w[:, :D] * rel.mean[:, :D])
            if rel.dims == "pose":
                rot_cols.extend(range(start + D, start + D + 3))
                M.append(np.swapaxes(rel.rot_mean_R, -1, -2) @ np.swapaxes(rel.obj_R, -1, -2))
                w_rot.append(w[:, D:])
                w_mean_rot.append(w[:, D:] * rel.mean[:, D:])
            start += rel.mean.shape[1]
        R, L = len(rels), len(rels[0].obj_p)
        self.n_pos = R
        G = np.stack(G, axis=1).reshape(L, R * D, D)  # (L, R·D, D)
        obj_p = np.stack(obj_p, axis=1)  # (L, R, D)
        self.G = np.ascontiguousarray(G)
        self.obj_p = np.ascontiguousarray(obj_p)
        self.w_mean_p = np.stack(w_mean_p, axis=1).reshape(L, R * D)  # (L, R·D)
        self._every = np.arange(L)
        self.pos_cols = np.array(pos_cols)
        self.rot_cols = np.array(rot_cols, dtype=int)
        self.pos_contiguous = self.pos_cols.size == self.rows  # no rotation rows: positions fill the block
        self.n_rot = P = len(M)
        if M:
            self.M = np.ascontiguousarray(np.stack(M, axis=1).reshape(L, 3 * P, 3))  # (L, 3P, 3): rows of every M_i
            self.w_rot = np.stack(w_rot, axis=1)  # (L, P, 3)
            self.w_mean_rot = np.stack(w_mean_rot, axis=1).reshape(L, 3 * P)  # (L, 3P)

    def evaluate(self, ctx: SliceContext) -> tuple[np.ndarray, np.ndarray | None]:
        """Whitened rows (K, rows) and Jacobian (K, rows, n) at the context's slices (J None when
        ``ctx.jacobians`` is False)."""
        idx, kin = ctx.idx, ctx.kin
        K, D = len(idx), self.D
        if K == len(self._every) and np.array_equal(idx, self._every):
            idx = slice(None)  # the whole horizon (the solvers' case): views instead of gathered copies
        G = self.G[idx]  # (K, R·D, D)
        diff = kin.p[:, None, :] - self.obj_p[idx]  # (K, R, D): p − p_obj first (no cancellation of G p − G p_obj)
        r_pos = (G.reshape(K, -1, D, D) * diff[:, :, None, :]).sum(axis=3).reshape(K, -1) - self.w_mean_p[idx]
        want_J = ctx.jacobians
        if want_J:
            J_pos = G @ kin.Jp  # (K, R·D, n)
            n = J_pos.shape[2]
        if self.pos_contiguous:
            return r_pos, (J_pos if want_J else None)
        r = np.empty((K, self.rows))
        r[:, self.pos_cols] = r_pos
        Rot = kin.R  # (K, 3, 3)
        P = self.n_rot
        E = (self.M[idx] @ Rot).reshape(K, P, 3, 3)  # M_i R_ee
        phi, theta = log_map_with_angle(E)
        w_rot = self.w_rot[idx]
        r[:, self.rot_cols] = (phi * w_rot).reshape(K, 3 * P) - self.w_mean_rot[idx]
        if not want_J:
            return r, None
        J = np.empty((K, self.rows, n))
        J[:, self.pos_cols] = J_pos
        body = np.swapaxes(Rot, -1, -2) @ kin.Jw  # R_eeᵀ J_ω (K, 3, n), shared by every pose relation
        A = w_rot[..., None] * right_jacobian_inverse(phi, theta)  # diag(w) J_r⁻¹(φ) (K, P, 3, 3)
        J[:, self.rot_cols] = (A @ body[:, None]).reshape(K, 3 * P, n)
        return r, J


def build(problem) -> list:
    """One slice term stacking every relation of the problem (none when the skill has no relations)."""
    rels = list(problem.relations)
    if not rels:
        return []
    groups, start = {}, 0
    for rel in rels:
        d = rel.mean.shape[1]
        groups[f"task:{rel.label}"] = slice(start, start + d)
        start += d
    stacked = StackedRelations(rels, problem.settings.min_variance)
    return [SliceTerm(NAME, start, stacked.evaluate, groups)]
