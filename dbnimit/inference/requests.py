"""The rows a plan is asked to meet beside the learned relations: priors the scene or a factor adds.

A factor type's rows are a *request* unless its module says otherwise (``JUDGED = False``: the shipped
smoothness, obstacle and joint-range hinges, which the collision and limit checks judge, and the learned
relation, joint and trajectory rows, which the fused test of :mod:`.judge` judges). Every prior on q (the measured
start, a user's goal configuration) and every row of a judged factor type (a user's own factor, ``upright_carry``)
must be within ``success_sigmas`` of its mean, as the learned rows are; a row beyond counts against "constraints
met" with cause "request". gtsam-native terms are judged per factor by their whitened error √(2·error).
"""

from __future__ import annotations

import numpy as np

from .problem import Problem
from .violations import Violation

__all__ = ["request_violations"]


def request_violations(problem: Problem, Q: np.ndarray) -> list:
    """Every row of a request (see the module docstring) beyond ``success_sigmas``, as :class:`.judge.Violation`
    with cause "request" (``row`` the row within its term, ``amount`` the unwhitened deviation where known)."""
    limit = problem.settings.success_sigmas
    ids = getattr(problem, "request_ids", set())
    if not ids:
        return []
    Q = np.asarray(Q, float)
    out: list = []
    for term in problem.prior_terms:
        if id(term) in ids:
            r = np.abs(term.residual(Q))
            for k, row in zip(*np.nonzero(r > limit)):
                out.append(Violation(term.name, int(term.idx[k]), int(row), float(r[k, row]), "request",
                                     float(r[k, row] * term.sigma[k, row])))
    slices = any(id(t) in ids for t in problem.slice_terms)
    pairs = problem.L > 1 and any(id(t) in ids for t in problem.pair_terms)
    # one evaluation of the rows, without Jacobians (a judged plan needs only its residuals)
    blocks = problem.residual_blocks(Q, jacobians=False) if slices or pairs else None
    if slices:
        r = blocks.r
        offset = 0
        for term in problem.slice_terms:
            if id(term) in ids:
                block = np.abs(r[:, offset:offset + term.rows])
                for t, row in zip(*np.nonzero(block > limit)):
                    out.append(Violation(term.name, int(t), int(row), float(block[t, row]), "request"))
            offset += term.rows
    if pairs:
        rp = blocks.rp
        offset = 0
        for term in problem.pair_terms:
            if id(term) in ids:
                block = np.abs(rp[:, offset:offset + term.rows])
                for t, row in zip(*np.nonzero(block > limit)):
                    out.append(Violation(term.name, int(t) + 1, int(row), float(block[t, row]), "request"))
            offset += term.rows
    graph = [t for t in problem.graph_terms if id(t) in ids]
    if graph:
        from .nll import _values

        values = _values(Q)
        for term in graph:
            for k, f in enumerate(term.factors()):
                sigmas = float(np.sqrt(2.0 * max(float(f.error(values)), 0.0)))
                if sigmas > limit:
                    out.append(Violation(term.name, -1, k, sigmas, "request"))
    return sorted(out, key=lambda v: -v.sigmas)
