"""Executing a plan slice by slice and replanning when the scene changes: one mechanism (docs/inference.md).

The thesis's setting: plan the whole horizon, execute it while observations arrive. :class:`Replanner` plans with
iSAM2 itself (:class:`.isam2.Isam2Solver` under the constraint strategy of :func:`.constraints.plan_batch`); each
executed slice enters as an observation z̃_t → q_t and one update re-solves the rest. A change — a new obstacle, an
object that moved — swaps the problem's factors in iSAM2 (the observations stay) and the constraint strategy
iterates on, warm from the current estimate and its multipliers. Executed slices are reported as measured.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import gtsam
import numpy as np

from .constraints import ConstrainedResult, Multipliers, augmented, plan_batch, solve_constrained
from .engines import solver_for
from .isam2 import Isam2Solver
from .judge import collision_free, constraints_met
from .problem import Problem, check_start

__all__ = ["Replanner", "ReplanResult"]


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
    """Plan ``problem`` with iSAM2, execute it slice by slice (:meth:`step`), take scene changes (:meth:`add_obstacle`,
    :meth:`move_object`) and replan (:meth:`replan`). ``plan_seconds`` is iSAM2's own planning time."""

    def __init__(self, problem: Problem) -> None:
        self.solver = Isam2Solver()
        self.problem = problem
        started = time.perf_counter()
        self.result: ConstrainedResult = plan_batch(problem, self.solver)
        self._hold(self.result)
        self.plan_seconds = time.perf_counter() - started
        self.plan_updates = self.solver.updates  # iSAM2 updates the plan took (update_seconds[plan_updates:] are steps)
        self.plan = np.array(self.result.q, dtype=float)
        self.multipliers = self.result.multipliers
        self.executed: dict[int, np.ndarray] = {}
        self.replans: list[ReplanResult] = []

    def _hold(self, result: ConstrainedResult) -> None:
        """Make iSAM2 hold ``result`` (plan_batch may keep a seed's plan other than the last one solved)."""
        if not np.array_equal(self.solver.estimate(), result.q) or self.solver.problem is not result.solved:
            self.solver.load(result.solved, result.q)

    @property
    def holder(self) -> Isam2Solver:
        """The iSAM2 solver holding the horizon."""
        return self.solver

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
        self.solver.observe(t, q)
        self.plan = self.estimate()
        return t

    def run(self) -> np.ndarray:
        """Execute every remaining slice as planned; the executed trajectory (L, n)."""
        while not self.done:
            self.step()
        return self.estimate()

    def estimate(self) -> np.ndarray:
        """The trajectory: executed slices as measured (they never move), the rest as iSAM2 estimates it."""
        Q = self.solver.estimate()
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
        """Re-solve after a change by the constraint strategy, warm from the current estimate and multipliers, on the
        engine of ``settings.replan_engine``: "isam2" iterates iSAM2 itself on the changed factors (the executed slices
        held by their observations); "batch" solves the remaining horizon from the last executed slice (fixed) with
        the batch engine and loads iSAM2 at the result. Returns the whole trajectory (L, n)."""
        started = time.perf_counter()
        if self.problem.settings.replan_engine == "isam2":
            res = solve_constrained(self.problem, self.solver, self.solver.estimate(), multipliers=self.multipliers)
            self.multipliers = res.multipliers
        else:
            res = self._replan_tail()
        Q = self.estimate()
        self.plan = Q
        start = max(self.time - 1, 0)
        self.replans.append(ReplanResult(start, time.perf_counter() - started, res.iterations, res.rounds,
                                         collision_free(self.problem, Q), constraints_met(self.problem, Q)))
        return Q

    def _replan_tail(self) -> ConstrainedResult:
        """The remaining horizon [start, L) (``Problem.tail``) by the batch engine, then iSAM2 loaded at the whole
        trajectory with the changed factors and the observations."""
        start = max(self.time - 1, 0)
        current = self.estimate()
        tail = self.problem.tail(start, current[start]) if self.executed else self.problem
        warm = None
        if self.multipliers is not None:
            warm = Multipliers(self.multipliers.slices[start:], self.multipliers.intervals[start:], self.multipliers.rho)
        res = solve_constrained(tail, solver_for(self.problem.settings), current[start:], multipliers=warm)
        Q = current.copy()
        Q[start:] = res.q
        for t, q in self.executed.items():
            Q[t] = q
        L, S, O = self.problem.L, len(self.problem.kin.sphere_radii), len(self.problem.obstacles)
        rho = res.multipliers.rho if res.multipliers is not None else 1.0 / self.problem.settings.constraint_sigma ** 2
        full = Multipliers(np.zeros((L, S, O)), np.zeros((max(L - 1, 0), S, O)), rho)
        if res.multipliers is not None:
            full.slices[start:] = res.multipliers.slices
            full.intervals[start:] = res.multipliers.intervals
        self.multipliers = full
        self.solver.load(augmented(self.problem, full) if self.problem.obstacles else self.problem, Q)
        return res
