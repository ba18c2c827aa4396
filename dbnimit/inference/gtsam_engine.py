"""Whole-horizon MAP by gtsam's own optimisers (Levenberg–Marquardt or Dogleg) on the DBN's factor graph.

The graph is :func:`.gtsam_graph.build_graph`'s: one CustomFactor per slice stacking every FK-dependent row (all
evaluated at once by a shared :class:`.gtsam_graph.SliceEvaluator`), native PriorFactorVector / BetweenFactorVector
for the start prior and the smoothness. It minimises exactly the residuals of :class:`.batch.BatchSolver` (the numpy
engine) and has its interface, so the hard-constraint strategy (:mod:`.constraints`) runs on either engine
(``settings.solver``). gtsam's LM steps on the Gauss–Newton model; the numpy LM also uses the obstacle rows'
distance curvature, so the two follow different paths to their optima (tests compare the optima).
"""

from __future__ import annotations

import time

import gtsam
import numpy as np

from ..errors import engine_failure
from .batch import BatchResult
from .gtsam_graph import build_graph, trajectory_from_values
from .problem import Problem
from .settings import InferenceSettings

__all__ = ["GtsamSolver", "gtsam_marginals"]


class GtsamSolver:
    """gtsam's LM (``settings.gtsam_optimizer`` "lm") or Dogleg ("dogleg") over the whole horizon; the same
    ``solve(problem, init, damping, max_iterations)`` as :class:`.batch.BatchSolver`."""

    def __init__(self, settings: InferenceSettings | None = None) -> None:
        self.settings = settings

    def _optimizer(self, graph, values, s: InferenceSettings, damping: float | None, cap: int):
        if s.gtsam_optimizer == "dogleg":
            params = gtsam.DoglegParams()
        else:
            params = gtsam.LevenbergMarquardtParams()
            if damping is not None and np.isfinite(damping):
                params.setlambdaInitial(float(damping))
        params.setMaxIterations(cap)
        params.setRelativeErrorTol(s.tolerance)
        params.setAbsoluteErrorTol(s.absolute_tolerance)
        if s.gtsam_optimizer == "dogleg":
            return gtsam.DoglegOptimizer(graph, values, params)
        return gtsam.LevenbergMarquardtOptimizer(graph, values, params)

    def solve(self, problem: Problem, init: np.ndarray | None = None, damping: float | None = None,
              max_iterations: int | None = None) -> BatchResult:
        """MAP trajectory from ``init`` (L, n) (default: :func:`.seeds.initial_trajectory`); ``damping`` LM's
        initial λ (a continued solve passes the previous result's; Dogleg ignores it)."""
        s = self.settings or problem.settings
        started = time.perf_counter()
        if init is None:
            from .seeds import initial_trajectory

            init = initial_trajectory(problem)
        cap = s.max_iterations if max_iterations is None else int(max_iterations)
        build = build_graph(problem, np.asarray(init, dtype=float))
        optimizer = self._optimizer(build.graph, build.values, s, damping, cap)
        try:
            values = optimizer.optimize()
        except RuntimeError as error:
            raise engine_failure(f"gtsam {s.gtsam_optimizer}", error) from None
        Q = trajectory_from_values(values, problem.L)
        iterations = int(optimizer.iterations())
        lam = float(optimizer.lambda_()) if s.gtsam_optimizer == "lm" else float("nan")
        return BatchResult(Q, float(build.graph.error(values)), iterations, iterations < cap,
                           time.perf_counter() - started, lam)


def gtsam_marginals(problem: Problem, Q: np.ndarray) -> np.ndarray:
    """Marginal covariance (L, n, n) of every q_t by gtsam's ``Marginals`` on the factor graph linearised at ``Q``
    (the Laplace approximation at the MAP; the numpy engine's is :func:`.batch.banded_marginals`)."""
    from .gtsam_graph import q_key

    build = build_graph(problem, np.asarray(Q, dtype=float))
    marginals = gtsam.Marginals(build.graph, build.values)
    return np.stack([np.asarray(marginals.marginalCovariance(q_key(t))) for t in range(problem.L)])
