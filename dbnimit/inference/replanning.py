"""Executing a plan slice by slice and replanning when the scene changes: one mechanism (docs/inference.md).

The thesis's setting: plan the whole horizon, execute it while observations arrive. :class:`Isam2Holder` keeps
the DBN over the whole horizon in iSAM2, linearised at the plan: each executed slice enters as an observation
z̃_t → q_t and one update re-solves the rest; an anchor prior N(plan_t, σ_a²) on every slice not yet executed is
a fixed Levenberg damping around the plan (iSAM2's Gauss–Newton has no step control: on the obstacle hinge an
undamped step can jump into an obstacle). :class:`Replanner` handles a change — a new obstacle, an object that
moved — by solving the *remaining* horizon, from the last executed slice on (which is fixed: executed slices never
move), with the same constraint strategy as the batch plan (:func:`.constraints.solve_constrained`), warm from the
current plan and its multipliers; iSAM2 then takes the changed factors and holds the new plan.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import gtsam
import numpy as np

from .batch import BatchSolver
from .constraints import ConstrainedResult, Multipliers, augmented, plan_batch, solve_constrained
from .gtsam_graph import build_graph, linearize_slices, q_key, trajectory_from_values
from .judge import collision_free, constraints_met
from .problem import Problem, check_start

__all__ = ["Isam2Holder", "Replanner", "ReplanResult"]


class Isam2Holder:
    """iSAM2 holding every slice of ``problem`` (its factors as built for gtsam), linearised at ``plan`` (L, n),
    with an anchor prior of σ ``anchor_sigma`` at the plan on every slice after ``executed``'s."""

    def __init__(self, problem: Problem, plan: np.ndarray, executed: dict[int, np.ndarray] | None = None,
                 anchor_sigma: float | None = None, relinearize_threshold: float = 0.01) -> None:
        self.problem = problem
        self.anchor_sigma = float(problem.settings.anchor_sigma if anchor_sigma is None else anchor_sigma)
        params = gtsam.ISAM2Params()
        params.setOptimizationParams(gtsam.ISAM2GaussNewtonParams())
        params.setRelinearizeThreshold(relinearize_threshold)
        self.isam = gtsam.ISAM2(params)
        self.threshold = float(relinearize_threshold)
        plan = np.asarray(plan, dtype=float)
        # iSAM2 linearizes factor by factor, one Python call each; the factors it is about to linearize are evaluated
        # beforehand in ONE vectorised call (gtsam_graph.linearize_slices) and its calls read them (column scene,
        # T = 100: load 245 -> 80 ms, the first 20 steps 282 -> 39 ms)
        self.cache: dict = {}
        build = build_graph(problem, plan, cache=self.cache)
        graph, values = build.graph, build.values
        executed = dict(executed or {})
        observed = gtsam.noiseModel.Isotropic.Sigma(problem.n, problem.settings.start_sigma)
        for t, q in executed.items():
            graph.add(gtsam.PriorFactorVector(q_key(t), np.asarray(q, dtype=float), observed))
        if self.anchor_sigma > 0:
            anchor = gtsam.noiseModel.Isotropic.Sigma(problem.n, self.anchor_sigma)
            for t in range(problem.L):
                if t not in executed:
                    graph.add(gtsam.PriorFactorVector(q_key(t), plan[t], anchor))
        self.cache.update(linearize_slices(problem, list(range(problem.L)), {t: plan[t] for t in range(problem.L)}))
        self.isam.update(graph, values)
        self.update_seconds: list[float] = []

    def _prefetch(self) -> None:
        """Evaluate, in one vectorised call, the slice factors the next update relinearizes: those touching a variable
        whose linear step reaches the threshold (gtsam's relinearization test), at θ + δ."""
        L, n = self.problem.L, self.problem.n
        delta = np.asarray(self.isam.getDelta().vector(), dtype=float).reshape(L, n)
        moved = np.flatnonzero(np.max(np.abs(delta), axis=1) >= self.threshold)
        if not len(moved):
            return
        theta = self.isam.getLinearizationPoint()
        points = {t: np.asarray(theta.atVector(q_key(t)), dtype=float) for t in range(L)}
        for t in moved:
            points[int(t)] = points[int(t)] + delta[t]
        slices = sorted({int(u) for t in moved for u in (t, t + 1) if u < L})
        self.cache.clear()
        self.cache.update(linearize_slices(self.problem, slices, points))

    def observe(self, t: int, q: np.ndarray) -> None:
        """Slice ``t`` was executed at ``q``: its observation z̃_t → q_t, one iSAM2 update."""
        started = time.perf_counter()
        graph = gtsam.NonlinearFactorGraph()
        graph.add(gtsam.PriorFactorVector(q_key(t), np.asarray(q, dtype=float),
                                          gtsam.noiseModel.Isotropic.Sigma(self.problem.n, self.problem.settings.start_sigma)))
        self._prefetch()
        self.isam.update(graph, gtsam.Values())
        self.update_seconds.append(time.perf_counter() - started)

    def estimate(self) -> np.ndarray:
        """The current MAP estimate of every slice (L, n)."""
        return trajectory_from_values(self.isam.calculateEstimate(), self.problem.L)


@dataclass(frozen=True)
class ReplanResult:
    """One replanning: from slice ``start`` on, in ``seconds`` (``iterations`` LM iterations, ``rounds`` multiplier
    updates), collision-free and constraints-met judged on the whole trajectory."""

    start: int
    seconds: float
    iterations: int
    rounds: int
    collision_free: bool
    constraints_met: bool


class Replanner:
    """Execute ``problem``'s plan slice by slice (:meth:`step`), take scene changes (:meth:`add_obstacle`,
    :meth:`move_object`) and replan the remaining horizon (:meth:`replan`). ``plan`` is a batch plan of ``problem``
    (default: :func:`.constraints.plan_batch`)."""

    def __init__(self, problem: Problem, plan: ConstrainedResult | None = None, solver: BatchSolver | None = None) -> None:
        self.solver = solver or BatchSolver()
        self.problem = problem
        started = time.perf_counter()
        self.result = plan if plan is not None else plan_batch(problem, self.solver)
        self.plan_seconds = time.perf_counter() - started
        self.plan = np.array(self.result.q, dtype=float)
        self.multipliers = self.result.multipliers
        self.executed: dict[int, np.ndarray] = {}
        self.replans: list[ReplanResult] = []
        self.holder = self._hold(self.problem, self.plan, self.multipliers)

    def _hold(self, problem: Problem, plan: np.ndarray, multipliers: Multipliers | None) -> Isam2Holder:
        """iSAM2 over the factors ``plan`` is the optimum of: ``problem`` with the hard-constraint rows at
        ``multipliers`` (the augmented problem), the executed slices observed."""
        held = augmented(problem, multipliers) if problem.obstacles and multipliers is not None else problem
        return Isam2Holder(held, plan, self.executed)

    @property
    def time(self) -> int:
        """Slices executed so far (the next :meth:`step` executes slice ``time``)."""
        return len(self.executed)

    @property
    def done(self) -> bool:
        """True once every slice has been executed."""
        return self.time >= self.problem.L

    def planned(self, t: int) -> np.ndarray:
        """The current plan's configuration at slice ``t``."""
        return self.plan[t].copy()

    def step(self, measured: np.ndarray | None = None) -> int:
        """Execute the next slice at ``measured`` (default: as planned); iSAM2 updates the rest. Returns its index."""
        t = self.time
        q = self.planned(t) if measured is None else np.asarray(measured, dtype=float).reshape(-1)
        self.executed[t] = q
        self.holder.observe(t, q)
        self.plan = self.estimate()
        return t

    def run(self) -> np.ndarray:
        """Execute every remaining slice as planned; the executed trajectory (L, n)."""
        while not self.done:
            self.step()
        return self.estimate()

    def estimate(self) -> np.ndarray:
        """The trajectory: executed slices as measured (they never move), the rest as iSAM2 estimates it."""
        Q = self.holder.estimate()
        for t, q in self.executed.items():
            Q[t] = q
        return Q

    def add_obstacle(self, obstacle) -> None:
        """A new obstacle (Sphere/Box-like or ObstacleData) seen now; :meth:`replan` makes the rest avoid it. It must not
        enclose the configuration the robot is at (SceneError)."""
        changed = self.problem.with_obstacle(obstacle)
        if self.executed:
            check_start(changed.tail(self.time - 1, self.executed[self.time - 1]))
        self.problem = changed
        self.multipliers = None  # the new obstacle's constraints start at λ = 0 (the others are re-learnt warm)

    def move_object(self, name: str, position: np.ndarray) -> None:
        """Object ``name`` observed at ``position`` from now on; :meth:`replan` follows it."""
        self.problem = self.problem.with_object_position(name, position, from_slice=self.time)

    def replan(self) -> np.ndarray:
        """Solve the remaining horizon (from the last executed slice, fixed, on) by the constraint strategy, warm
        from the current plan; iSAM2 then holds the new plan. Returns the whole trajectory (L, n)."""
        started = time.perf_counter()
        start = max(self.time - 1, 0)
        current = self.estimate()
        tail = self.problem.tail(start, current[start]) if self.executed else self.problem
        warm = None
        if self.multipliers is not None:
            warm = Multipliers(self.multipliers.slices[start:], self.multipliers.intervals[start:],
                               self.multipliers.rho)
        res = solve_constrained(tail, self.solver, current[start:], multipliers=warm)
        Q = current.copy()
        Q[start:] = res.q
        for t, q in self.executed.items():
            Q[t] = q
        L, S, O = self.problem.L, len(self.problem.kin.sphere_radii), len(self.problem.obstacles)
        full = Multipliers(np.zeros((L, S, O)), np.zeros((max(L - 1, 0), S, O)), res.multipliers.rho
                           if res.multipliers is not None else 1.0 / self.problem.settings.constraint_sigma ** 2)
        if res.multipliers is not None:
            full.slices[start:] = res.multipliers.slices
            full.intervals[start:] = res.multipliers.intervals
        self.multipliers = full
        self.plan = Q
        self.holder = self._hold(self.problem, Q, full)
        self.replans.append(ReplanResult(start, time.perf_counter() - started, res.iterations, res.rounds,
                                         collision_free(self.problem, Q), constraints_met(self.problem, Q)))
        return Q
