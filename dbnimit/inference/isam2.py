"""Incremental MAP: iSAM2 over the DBN's factor graph, solving the horizon itself and taking factors as they arrive.

:class:`Isam2Solver` holds the whole horizon in gtsam's ISAM2 (the graph of :func:`.gtsam_graph.build_graph`, with
Powell's dogleg as its trust region: ``ISAM2DoglegParams``) and iterates updates until the NLL stops falling. It has
the solvers' ``solve(problem, init, damping, max_iterations)``, so the hard-constraint strategy of
:mod:`.constraints` runs on it: each multiplier round swaps the problem's factors for the augmented ones (removed by
index, added as new factors) and iterates on. Observations arrive as factors — :meth:`observe` puts z̃_t → q_t on an
executed slice, one update re-solves the rest — and a changed problem (an obstacle seen, an object that moved) is
another swap of the problem's factors, the observations kept. No anchor at a plan: the trust region is the step
control. Executing a converged plan is another regime (:meth:`Isam2Solver.load` with ``executing``): relinearisation
only of variables that moved more than ``isam2_execution_threshold`` and only every ``isam2_execution_skip`` updates,
so that an observation costs one partial re-elimination and almost no Python factor call. The dogleg stays: with
Gauss–Newton steps iSAM2 loaded at a replanned trajectory jumped 0.3 rad along a joint the task leaves free.
"""

from __future__ import annotations

import time

import gtsam
import numpy as np

from ..errors import engine_failure
from .batch import BatchResult
from .gtsam_graph import build_graph, q_key, trajectory_from_values
from .problem import Problem
from .settings import InferenceSettings

__all__ = ["Isam2Solver"]


class Isam2Solver:
    """iSAM2 holding one horizon: :meth:`solve` (the solver interface), :meth:`observe`, :meth:`estimate`,
    :meth:`marginals`. ``update_seconds`` lists the wall time of every update (loads included)."""

    def __init__(self, settings: InferenceSettings | None = None) -> None:
        self.settings = settings
        self.isam: gtsam.ISAM2 | None = None
        self.problem: Problem | None = None
        self.problem_factors: list[int] = []  # indices in iSAM2 of the held problem's factors
        self.observed: dict[int, np.ndarray] = {}
        self.update_seconds: list[float] = []
        self.updates = 0
        self.executing = False  # held in the execution regime (load(..., executing=True))

    def _params(self, s: InferenceSettings, executing: bool = False) -> gtsam.ISAM2Params:
        params = gtsam.ISAM2Params()
        dogleg = gtsam.ISAM2DoglegParams()
        dogleg.setInitialDelta(s.isam2_initial_delta)
        params.setOptimizationParams(dogleg)
        if executing:
            params.setRelinearizeThreshold(s.isam2_execution_threshold)
            params.relinearizeSkip = int(s.isam2_execution_skip)
        else:
            params.setRelinearizeThreshold(s.isam2_relinearize_threshold)
            params.relinearizeSkip = 1
        # QR, not Cholesky: the augmented-Lagrangian rows grow stiff (σ down to 1e-5 m) and the normal equations'
        # conditioning (squared) made Cholesky report an indeterminate system on the U-shape scene
        params.setFactorization("QR")
        return params

    def error(self) -> float:
        """The held graph's NLL at the current estimate."""
        return float(self.isam.getFactorsUnsafe().error(self.isam.calculateEstimate()))

    def _update(self, graph: gtsam.NonlinearFactorGraph | None = None, values: gtsam.Values | None = None,
                remove: list[int] | None = None) -> gtsam.ISAM2Result:
        started = time.perf_counter()
        graph = graph if graph is not None else gtsam.NonlinearFactorGraph()
        values = values if values is not None else gtsam.Values()
        try:
            result = self.isam.update(graph, values, [int(i) for i in remove or ()])
        except RuntimeError as error:
            raise engine_failure("iSAM2", error) from None
        self.update_seconds.append(time.perf_counter() - started)
        self.updates += 1
        return result

    def _observation(self, t: int, q: np.ndarray) -> gtsam.PriorFactorVector:
        n = len(q)
        return gtsam.PriorFactorVector(q_key(t), np.asarray(q, dtype=float),
                                       gtsam.noiseModel.Isotropic.Sigma(n, self.problem.settings.start_sigma))

    def load(self, problem: Problem, init: np.ndarray, executing: bool = False) -> None:
        """A fresh iSAM2 over ``problem`` linearised at ``init`` (L, n), with the observations made so far; in the
        execution regime when ``executing`` (``init`` is a converged plan: module docstring)."""
        s = self.settings or problem.settings
        self.isam = gtsam.ISAM2(self._params(s, executing))
        self.executing = bool(executing)
        self.problem = problem
        build = build_graph(problem, np.asarray(init, dtype=float))
        graph = build.graph
        for t, q in self.observed.items():
            graph.add(self._observation(t, q))
        result = self._update(graph, build.values)
        indices = list(result.getNewFactorsIndices())
        self.problem_factors = indices[:build.graph.size() - len(self.observed)]

    def swap(self, problem: Problem) -> None:
        """Replace the held problem's factors by ``problem``'s (same horizon), keeping the observations."""
        build = build_graph(problem, self.estimate())
        result = self._update(build.graph, gtsam.Values(), remove=self.problem_factors)
        self.problem = problem
        self.problem_factors = list(result.getNewFactorsIndices())

    def _iterate(self, s: InferenceSettings, cap: int) -> tuple[int, bool]:
        """Updates without new factors until the NLL decrease falls below the tolerances; (updates, converged). The
        optimum is found to within the relinearisation threshold (a variable moving less is not relinearised)."""
        before = self.error()
        for k in range(1, cap + 1):
            self._update()
            after = self.error()
            gain, before = before - after, after
            if abs(gain) < s.absolute_tolerance or abs(gain) <= s.tolerance * max(after, 1e-300):
                return k, True
        return cap, False

    def solve(self, problem: Problem, init: np.ndarray | None = None, damping: float | None = None,
              max_iterations: int | None = None) -> BatchResult:
        """MAP of ``problem`` by iSAM2 updates from ``init``: continued on the held iSAM2 when it holds the same horizon
        at ``init`` (a multiplier round, a replan) in the planning regime, else loaded fresh. ``damping`` is not used
        (the trust region adapts itself)."""
        s = self.settings or problem.settings
        started = time.perf_counter()
        if init is None:
            from .seeds import initial_trajectory

            init = initial_trajectory(problem)
        init = np.asarray(init, dtype=float)
        held = self.isam is not None and self.problem is not None and self.problem.L == problem.L
        if held and not self.executing and np.array_equal(self.estimate(), init):
            if problem is not self.problem:
                self.swap(problem)
        else:
            self.load(problem, init)
        cap = s.max_iterations if max_iterations is None else int(max_iterations)
        updates, converged = self._iterate(s, cap)
        Q = self.estimate()
        from .nll import nll

        return BatchResult(Q, nll(problem, Q), updates, converged, time.perf_counter() - started)

    def observe(self, t: int, q: np.ndarray) -> None:
        """Slice ``t`` was executed at ``q``: its observation z̃_t → q_t enters, one update re-solves the rest."""
        q = np.asarray(q, dtype=float).reshape(-1)
        self.observed[int(t)] = q
        graph = gtsam.NonlinearFactorGraph()
        graph.add(self._observation(t, q))
        self._update(graph)

    def estimate(self) -> np.ndarray:
        """The current MAP estimate of every slice (L, n)."""
        return trajectory_from_values(self.isam.calculateEstimate(), self.problem.L)

    def marginals(self) -> np.ndarray:
        """Marginal covariance (L, n, n) of every q_t from iSAM2's Bayes tree."""
        return np.stack([np.asarray(self.isam.marginalCovariance(q_key(t))) for t in range(self.problem.L)])
