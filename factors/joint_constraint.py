"""Configuration-space constraint r̃: q_t ~ N(μ̃(t), diag σ̃²(t)) with a wrap-around residual (thesis §5.2.2).

Revolute joints take the residual wrap(q − μ̃) ∈ [−π, π) (means are circular means), prismatic
joints and point mode the plain difference; infinite variance → weight 0.
"""

from __future__ import annotations

import numpy as np

from ._terms import SliceContext, SliceTerm
from .task_constraint import weights

NAME = "joint_constraint"
DESCRIPTION = "joint relation q_t ~ N(mu~(t), Sigma~(t)), wrap-around for revolute joints"
JUDGED = False  # a learned habit (soft), not a request


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [−π, π)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def build(problem) -> list:
    """One slice term of n rows, or nothing when the skill has no joint constraint."""
    if problem.joint_mean is None:
        return []
    mean, w, wrap = problem.joint_mean, weights(problem.joint_var, problem.settings.min_variance), problem.kin.wrap
    n = mean.shape[1]

    def evaluate(ctx: SliceContext):
        diff = ctx.Q - mean[ctx.idx]
        diff = np.where(wrap, wrap_angle(diff), diff)
        wk = w[ctx.idx]
        J = np.zeros((len(ctx.idx), n, n))
        J[:, np.arange(n), np.arange(n)] = wk
        return diff * wk, J

    return [SliceTerm(NAME, n, evaluate, {"joints": slice(0, n)})]
