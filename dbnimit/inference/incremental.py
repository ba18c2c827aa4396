"""MAP by iSAM2 as time advances (thesis §5.4.1's incremental view, with smoothing of the past).

Slices enter one at a time (:meth:`IncrementalSolver.step`): the slice's CustomFactor, its priors
and the smoothness factor to the previous slice are passed to iSAM2 as *new* factors only. New
observations are taken in by removing and re-adding the CustomFactor of every affected slice
(:meth:`add_obstacle`, :meth:`move_object`) followed by :meth:`replan`. iSAM2 runs Gauss–Newton
with a small relinearisation threshold (1e-3): without step control GN can settle far from the
optimum with a coarse threshold (DESIGN.md), and iSAM2's Dogleg evaluates the error of the whole
graph for its trust region whenever the estimate is read — O(L) per slice. Its solution is
checked against a batch solve (:meth:`check`): when its NLL exceeds ``fallback_ratio`` × the batch
NLL or it collides, the batch solution replaces it (the fallback rate goes into the Plan).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import gtsam
import numpy as np

from .gtsam_graph import linearize_slices, q_key, slice_factor, slice_rows
from .nll import nll
from .problem import ObstacleData, Problem, check_start, make_obstacle

__all__ = ["IncrementalSolver", "CheckResult"]


@dataclass
class CheckResult:
    """Outcome of comparing the iSAM2 solution with a batch solve."""

    nll_incremental: float
    nll_batch: float
    collided: bool
    fell_back: bool
    seconds: float


@dataclass
class _Bookkeeping:
    slice_factor: dict[int, int] = field(default_factory=dict)  # slice -> iSAM2 factor index
    slice_problem: dict[int, Problem] = field(default_factory=dict)  # slice -> the problem its factor was built from


class IncrementalSolver:
    """iSAM2 over the slices of ``problem``; ``init`` (L, n) gives the initial guess of each new slice.

    Every ``update`` is preceded by a prediction of what iSAM2 will relinearize — the variables
    whose linear delta reaches the threshold (gtsam's full relinearization check, ‖δ_j‖∞ ≥ threshold)
    and the new factors — and those slice factors are linearized together in one vectorised
    evaluation (:func:`.gtsam_graph.linearize_slices`); iSAM2's per-factor Python calls then read
    the results. A wrong prediction only costs the normal per-factor evaluation.
    """

    def __init__(self, problem: Problem, init: np.ndarray | None = None, relinearize_threshold: float = 0.01) -> None:
        if init is None:
            from .seeds import initial_trajectory

            init = initial_trajectory(problem)
        self.problem = problem
        self.init = np.array(init, dtype=float)
        self.relinearize_threshold = relinearize_threshold
        self.checks: list[CheckResult] = []
        self.cache: dict = {}
        self._reset()

    def _reset(self) -> None:
        params = gtsam.ISAM2Params()
        params.setOptimizationParams(gtsam.ISAM2GaussNewtonParams())
        params.setRelinearizeThreshold(self.relinearize_threshold)
        params.relinearizeSkip = 1
        self.isam = gtsam.ISAM2(params)
        self.slices = 0
        self.book = _Bookkeeping()
        self.cache = {}

    @property
    def done(self) -> bool:
        """True once every slice of the horizon has been added."""
        return self.slices >= self.problem.L

    def _predicted_points(self, new_points: dict[int, np.ndarray], new_slices: list[int] = ()
                          ) -> tuple[set[int], dict[int, np.ndarray]]:
        """Variables iSAM2 will relinearize in the next update and the linearization point of each
        variable a relinearized or new factor touches (θ + δ for those, θ otherwise, new values as given)."""
        relin: set[int] = set()
        if self.slices:
            delta = np.asarray(self.isam.getDelta().vector(), dtype=float).reshape(self.slices, self.problem.n)
            relin = set(np.flatnonzero(np.max(np.abs(delta), axis=1) >= self.relinearize_threshold).tolist())
        else:
            delta = None
        theta = self.isam.getLinearizationPoint() if self.slices else None
        points: dict[int, np.ndarray] = dict(new_points)

        def point(t: int) -> np.ndarray:
            if t not in points:
                q = np.asarray(theta.atVector(q_key(t)), dtype=float)
                points[t] = q + delta[t] if t in relin else q
            return points[t]

        for t in relin:
            point(t)
            if t > 0:
                point(t - 1)
            if t + 1 < self.slices:
                point(t + 1)
        for t in [*new_points, *new_slices]:
            point(t)
            if t > 0:
                point(t - 1)
        return relin, points

    def _update(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, remove: list[int] = (),
                slice_of: list[int | None] = (), new_points: dict[int, np.ndarray] | None = None,
                new_slices: list[int] = ()) -> gtsam.ISAM2Result:
        """One iSAM2 update with the relinearizations it will do computed beforehand, all at once."""
        removed = set(remove)
        present = {t for t, index in self.book.slice_factor.items() if index not in removed}
        relin, _ = self._predicted_points({}, ())
        factors = set(new_slices)
        if relin:
            # measured on gtsam 4.3: an update that relinearizes any variable re-linearizes every factor of
            # the chain (the re-eliminated part of the Bayes tree reaches back to the first slice)
            factors |= present
        relin, points = self._predicted_points(dict(new_points or {}), sorted(factors))
        self.cache.clear()
        by_problem: dict[int, tuple[Problem, list[int]]] = {}
        for t in sorted(factors):
            owner = self.problem if t in new_slices else self.book.slice_problem.get(t, self.problem)
            by_problem.setdefault(id(owner), (owner, []))[1].append(t)
        for owner, slices in by_problem.values():
            self.cache.update(linearize_slices(owner, slices, points))
        result = self.isam.update(graph, values, list(remove))
        indices = list(result.getNewFactorsIndices())
        for t, index in zip(slice_of, indices):
            if t is not None:
                self.book.slice_factor[t] = int(index)
                self.book.slice_problem[t] = self.problem
        return result

    def _slice_factors(self, t: int, graph: gtsam.NonlinearFactorGraph, slice_of: list) -> None:
        """Append slice t's factors (CustomFactor, priors, smoothness to t−1) to ``graph``."""
        p = self.problem
        if slice_rows(p, t):
            graph.add(slice_factor(p, t, cache=self.cache))
            slice_of.append(t)
        for term in p.prior_terms:
            for k in np.flatnonzero(term.idx == t):
                graph.add(gtsam.PriorFactorVector(q_key(t), term.mean[k], gtsam.noiseModel.Diagonal.Sigmas(term.sigma[k])))
                slice_of.append(None)
        if t > 0:
            for term in p.difference_terms:
                graph.add(gtsam.BetweenFactorVector(q_key(t - 1), q_key(t), np.zeros(p.n),
                                                    gtsam.noiseModel.Diagonal.Sigmas(term.sigma[t - 1])))
                slice_of.append(None)

    def step(self) -> int:
        """Add the next slice (its factors and initial guess) and update; returns the slice index added."""
        if self.done:
            raise IndexError("IncrementalSolver.step: every slice is already in the graph")
        t = self.slices
        graph, values, slice_of = gtsam.NonlinearFactorGraph(), gtsam.Values(), []
        if t == 0:
            guess = self.init[0]
        else:
            q_prev = self._estimate_at(t - 1)
            guess = self.init[t] + (q_prev - self.init[t - 1])
        values.insert(q_key(t), guess)
        self._slice_factors(t, graph, slice_of)
        self._update(graph, values, (), slice_of, {t: guess}, [t])
        self.slices += 1
        return t

    def run(self, max_refine: int = 30, tolerance: float = 1e-7) -> np.ndarray:
        """Add every remaining slice, then iterate iSAM2 until the NLL settles; returns q (L, n)."""
        while not self.done:
            self.step()
        return self.converge(max_refine, tolerance)

    def converge(self, max_refine: int = 30, tolerance: float = 1e-7) -> np.ndarray:
        """iSAM2 iterations until the relative NLL change is below ``tolerance`` (at most ``max_refine``)."""
        Q = self.estimate()
        cost = nll(self.problem, Q)
        for _ in range(max_refine):
            self._update(gtsam.NonlinearFactorGraph(), gtsam.Values())
            Q_new = self.estimate()
            new = nll(self.problem, Q_new)
            settled = abs(cost - new) <= tolerance * max(cost, 1e-12)
            Q, cost = Q_new, new
            if settled:
                break
        return Q

    def _estimate_at(self, t: int) -> np.ndarray:
        return np.asarray(self.isam.calculateEstimateVector(q_key(t)), dtype=float)


    def estimate(self) -> np.ndarray:
        """Current q (L, n): iSAM2's estimate for the slices added, the initial guess beyond."""
        Q = self.init.copy()
        if self.slices:
            values = self.isam.calculateEstimate()
            for t in range(self.slices):
                Q[t] = values.atVector(q_key(t))
        return Q

    def _swap_slice_factors(self, problem: Problem, slices: list[int]) -> None:
        """Replace the CustomFactor of ``slices`` (those already in the graph) by ``problem``'s."""
        self.problem = problem
        present = [t for t in slices if t in self.book.slice_factor]
        graph = gtsam.NonlinearFactorGraph()
        for t in present:
            graph.add(slice_factor(problem, t, cache=self.cache))
        remove = [self.book.slice_factor[t] for t in present]
        self._update(graph, gtsam.Values(), remove, present, None, present)

    def add_obstacle(self, obstacle, from_slice: int = 0, influence: float = 0.15) -> list[int]:
        """Take in a new obstacle (Sphere/Box/ObstacleData) from ``from_slice`` on; returns the slices re-added.

        Only slices whose current trajectory passes within ``influence`` m (+ margin) of the
        obstacle get a new CustomFactor; the others' hinge rows would be zero at the current
        estimate. A replanned path that still hits the obstacle elsewhere is caught by :meth:`check`.
        """
        from ..factors.obstacle import signed_distance

        o = obstacle if isinstance(obstacle, ObstacleData) else make_obstacle(
            obstacle, self.problem.kin.dim, f"obstacle{len(self.problem.obstacles)}")
        problem = self.problem.with_obstacles([*self.problem.obstacles, o])
        check_start(problem)
        centers = problem.kin.centers(self.estimate())
        d = signed_distance(o, centers)[0] - problem.kin.sphere_radii
        near = np.min(d, axis=1) < problem.settings.obstacle_margin + influence
        affected = [t for t in range(from_slice, problem.L) if near[t]]
        self._swap_slice_factors(problem, affected)
        return affected

    def move_object(self, name: str, position: np.ndarray, from_slice: int = 0) -> None:
        """Take in a new observation of object ``name`` valid from ``from_slice`` on."""
        problem = self.problem.with_object_position(name, position, from_slice)
        affected = [t for t in range(from_slice, problem.L)]
        self._swap_slice_factors(problem, affected)

    def replan(self, iterations: int = 3) -> np.ndarray:
        """A few more iSAM2 iterations (relinearising where needed); returns q (L, n)."""
        for _ in range(iterations):
            self._update(gtsam.NonlinearFactorGraph(), gtsam.Values())
        return self.estimate()

    def reset_to(self, Q: np.ndarray) -> None:
        """Restart iSAM2 linearised at trajectory ``Q`` (after a batch fallback), same slices, one update."""
        slices = self.slices
        self.init = np.array(Q, dtype=float)
        self._reset()
        graph, values, slice_of = gtsam.NonlinearFactorGraph(), gtsam.Values(), []
        for t in range(slices):
            values.insert(q_key(t), self.init[t])
            self._slice_factors(t, graph, slice_of)
        self._update(graph, values, (), slice_of, {t: self.init[t] for t in range(slices)}, list(range(slices)))
        self.slices = slices

    def check(self, batch_q: np.ndarray | None = None, ratio: float | None = None) -> CheckResult:
        """Compare with a batch solve; on degradation (NLL ratio or collision) adopt the batch solution."""
        from .batch import BatchSolver
        from .reproduce_support import collision_free, multi_start

        t0 = time.perf_counter()
        p = self.problem
        ratio = p.settings.fallback_ratio if ratio is None else ratio
        Q = self.estimate()
        mine = nll(p, Q)
        if batch_q is None:
            batch_q = multi_start(p, BatchSolver(), extra_inits=[Q]).q
        theirs = nll(p, batch_q)
        collided = not collision_free(p, Q)
        fell_back = collided or mine > ratio * max(theirs, 1e-12)
        if fell_back:
            self.reset_to(batch_q)
        result = CheckResult(mine, theirs, collided, fell_back, time.perf_counter() - t0)
        self.checks.append(result)
        return result

    @property
    def fallback_rate(self) -> float:
        """Fraction of checks that fell back to the batch solution (0 without checks)."""
        return float(np.mean([c.fell_back for c in self.checks])) if self.checks else 0.0
