"""Observation factors: z̃ → q (the measured start configuration) and z → x (object poses).

Design (docs/inference.md, "objects: conditioned"): in the solve, object poses are conditioned
on their observations — perception σ (default 5 mm) is small against the constraint σ, and a
static object as a variable would couple every slice (an arrow-shaped Hessian). The "full"
gtsam graph (:func:`dbnimit.inference.gtsam_graph.build_graph` with ``full=True``) keeps static
objects as Point3 variables with PriorFactorPoint3 observations, for tests and the DBN figure.
"""

from __future__ import annotations

import numpy as np

from ._terms import PriorTerm

NAME = "observation"
DESCRIPTION = "observations: z~ -> q (start configuration), z -> x (object poses, conditioned in the solve)"
JUDGED = False  # observations are evidence (z, z~), not requests


def object_variables(problem) -> list[tuple[str, np.ndarray, float]]:
    """(object name, observed position (D,), σ) of each static object a relation refers to."""
    seen: dict[str, tuple[str, np.ndarray, float]] = {}
    for rel in problem.relations:
        if rel.static and rel.object not in seen:
            seen[rel.object] = (rel.object, rel.obj_p[0].copy(), float(rel.obs_sigma))
    return list(seen.values())


def build(problem) -> list:
    """A prior on q_0: the measured start configuration (σ = start_sigma), else a weak one."""
    s = problem.settings
    n = problem.kin.n
    if problem.start_q is not None:
        mean, sigma = problem.start_q, np.full(n, s.start_sigma)
    else:
        mean, sigma = problem.default_start, np.full(n, s.free_start_sigma)
    return [PriorTerm("start", np.array([0]), mean[None, :].astype(float), sigma[None, :])]
