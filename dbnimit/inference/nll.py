"""The one NLL every reproduction method reports: 0.5 · the sum of squared whitened errors of all factors.

This is −log p(q_{1:T}, x, r̃, r, z) up to a constant (thesis eq. 5.11, with the obstacle and
smoothness factors of docs/inference.md); the baselines score their trajectories with it too.
"""

from __future__ import annotations

import numpy as np

from .problem import Problem, StackedResidual

__all__ = ["nll", "nll_terms", "residuals", "nll_of"]


def nll_terms(problem: Problem, Q: np.ndarray) -> dict[str, float]:
    """The NLL split by term: each slice-term group, every prior and the smoothness."""
    Q = _check_q(problem, Q)
    out: dict[str, float] = {}
    r, rp = _rows(problem, Q)
    for label, rows in problem.groups().items():
        out[label] = 0.5 * float(np.sum(r.group_sumsq(rows)))
    if problem.pair_terms and problem.L > 1:
        for label, rows in problem.pair_groups().items():
            out[label] = 0.5 * float(np.sum(rp.group_sumsq(rows)))
    for term in problem.prior_terms:
        out[term.name] = out.get(term.name, 0.0) + 0.5 * float(np.sum(term.residual(Q) ** 2))
    for term in problem.difference_terms:
        out[term.name] = out.get(term.name, 0.0) + 0.5 * float(np.sum(term.residual(Q) ** 2))
    if problem.graph_terms:
        values = _values(Q)
        for term in problem.graph_terms:
            out[term.name] = out.get(term.name, 0.0) + sum(float(f.error(values)) for f in term.factors())
    return out


def _rows(problem: Problem, Q: np.ndarray) -> tuple[StackedResidual, StackedResidual]:
    """Slice rows (L, rows) and pair rows (L−1, pair_rows) of ``Q`` from one kinematics pass, without Jacobians (dense
    obstacle Jacobians (L, S·O, n) per term were most of a scored plan's cost), the obstacle rows sparse."""
    blocks = problem.residual_blocks(Q, jacobians=False)
    return blocks.rows, blocks.pair_rows


def _values(Q: np.ndarray):
    """gtsam Values of a trajectory, for the error of the gtsam-native terms (:class:`dbnimit.factors.GraphTerm`)."""
    import gtsam

    from .gtsam_graph import q_key

    values = gtsam.Values()
    for t, q in enumerate(Q):
        values.insert(q_key(t), np.asarray(q, dtype=float))
    return values


def nll(problem: Problem, Q: np.ndarray) -> float:
    """Negative log-likelihood of the joint trajectory ``Q`` (L, n) under ``problem``."""
    Q = _check_q(problem, Q)
    blocks = problem.residual_blocks(Q, jacobians=False)
    total = blocks.rows.sumsq() + blocks.pair_rows.sumsq()
    total += sum(float(np.sum(term.residual(Q) ** 2)) for term in problem.prior_terms)
    total += sum(float(np.sum(term.residual(Q) ** 2)) for term in problem.difference_terms)
    if problem.graph_terms:  # gtsam's error() is already 0.5 · ‖whitened‖²
        values = _values(Q)
        return 0.5 * total + sum(float(f.error(values)) for term in problem.graph_terms for f in term.factors())
    return 0.5 * total


def residuals(problem: Problem, Q: np.ndarray) -> dict[str, np.ndarray]:
    """Per-constraint whitened residual norm per slice, (L,) each (e.g. 'task:mug', 'joints', 'obstacle:o0';
    pair rows such as 'obstacle_between:o0' and 'smoothness' at entry t for the interval t−1 → t, 0 at t = 0)."""
    Q = _check_q(problem, Q)
    r, rp = _rows(problem, Q)
    out = {label: np.sqrt(r.group_sumsq(rows)) for label, rows in problem.groups().items()}
    if problem.pair_terms and problem.L > 1:
        for label, rows in problem.pair_groups().items():
            per = np.zeros(problem.L)  # entry t: the interval (t−1, t)
            per[1:] = np.sqrt(rp.group_sumsq(rows))
            out[label] = per
    for term in problem.difference_terms:
        per = np.zeros(problem.L)
        per[1:] = np.linalg.norm(term.residual(Q), axis=1)
        out[term.name] = per
    return out


def nll_of(skill, scene, q: np.ndarray, robot=None, settings=None) -> float:
    """NLL of a joint (or point-mode effector) trajectory ``q`` (L, n) for a Skill in a Scene."""
    from .adapter import from_skill

    return nll(from_skill(skill, scene, robot=robot, settings=settings), q)


def _check_q(problem: Problem, Q: np.ndarray) -> np.ndarray:
    from ..errors import DataError

    Q = np.asarray(Q, dtype=float)
    if Q.shape != (problem.L, problem.n):
        raise DataError(f"trajectory q: expected shape ({problem.L}, {problem.n}), got {Q.shape}")
    if not np.all(np.isfinite(Q)):
        raise DataError("trajectory q: contains NaN or infinite values")
    return Q
