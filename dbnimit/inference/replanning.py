"""Executing a plan slice by slice and replanning when the scene changes: one mechanism (docs/inference.md).

The thesis's setting: plan the whole horizon, execute it while observations arrive. :class:`Replanner` plans with
iSAM2 itself (:class:`.isam2.Isam2Solver` under the constraint strategy of :func:`.constraints.plan_batch`); each
executed slice enters as an observation z̃_t → q_t and one update re-solves the rest. A change — a new obstacle, an
object that moved — swaps the problem's factors in iSAM2 (the observations stay) and the constraint strategy
iterates on, warm from the current estimate and its multipliers. Executed slices are reported as measured.

The batch replan re-solves only what the change reaches (``replan_window: window``): the run of slices from the
last executed one on where the current plan comes within the obstacle margin of the changed scene, padded
(:func:`.sampling.colliding_windows`), from a seed that goes around the new obstacle (the sampling planner's path
over that window, :func:`.sampling.sampled_seed`), with its first slice held by the start prior and its last by a
stiff joint constraint; the slices outside the window keep the plan. iSAM2 then holds the whole trajectory in its
execution regime (:meth:`.isam2.Isam2Solver.load`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import gtsam
import numpy as np

from .constraints import ConstrainedResult, Multipliers, augmented, plan_batch, solve_constrained
from .engines import solver_for
from .isam2 import Isam2Solver
from .judge import collision_free, constraints_met, min_clearance
from .nll import nll
from .problem import Problem, check_start
from .sampling import CollisionModel, colliding_windows
from .seeds import detour_seed

__all__ = ["Replanner", "ReplanResult", "window_problem"]


@dataclass(frozen=True)
class ReplanResult:
    """One replanning: from slice ``start`` on, in ``seconds`` (``iterations`` LM iterations, ``rounds`` multiplier
    updates), collision-free and constraints-met judged on the whole trajectory; ``window`` the slices [a, b] it
    re-solved (the rest kept the plan)."""

    start: int
    seconds: float
    iterations: int
    rounds: int
    collision_free: bool
    constraints_met: bool
    window: tuple[int, int] = (0, 0)


class Replanner:
    """Plan ``problem`` with iSAM2, execute it slice by slice (:meth:`step`), take scene changes (:meth:`add_obstacle`,
    :meth:`move_object`) and replan (:meth:`replan`). ``plan_seconds`` is iSAM2's own planning time."""

    def __init__(self, problem: Problem) -> None:
        self.solver = Isam2Solver()
        self.problem = problem
        started = time.perf_counter()
        self.result: ConstrainedResult = plan_batch(problem, self.solver)
        self.solver.load(self.result.solved, self.result.q, executing=True)
        self.plan_seconds = time.perf_counter() - started
        self.plan_updates = self.solver.updates  # iSAM2 updates the plan took (update_seconds[plan_updates:] are steps)
        self.plan = np.array(self.result.q, dtype=float)
        self.multipliers = self.result.multipliers
        self.executed: dict[int, np.ndarray] = {}
        self.replans: list[ReplanResult] = []
        self._appeared: list = []  # obstacles added since the last replan (what a window replan goes around)
        self._moved = False  # an object moved since the last replan (the tail is re-solved)
        self._kept: Multipliers | None = None  # the held multipliers, widened to the obstacles added since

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
        self._appeared.append(changed.obstacles[-1])
        if self.multipliers is not None:  # what a window replan keeps outside its window (the new column at 0)
            self._kept = _widened(self.multipliers, len(changed.obstacles))
        elif self._kept is not None:
            self._kept = _widened(self._kept, len(changed.obstacles))
        self.multipliers = None  # the new obstacle's constraints start at λ = 0 (the others are re-learnt warm)

    def move_object(self, name: str, position: np.ndarray) -> None:
        """Object ``name`` observed at ``position`` from now on; :meth:`replan` follows it."""
        self.problem = self.problem.with_object_position(name, position, from_slice=self.time)
        self._moved = True

    def replan(self) -> np.ndarray:
        """Re-solve after a change by the constraint strategy, warm from the current estimate, on the engine of
        ``settings.replan_engine``: "isam2" iterates iSAM2 itself on the changed factors (the executed slices held by
        their observations); "batch" solves the window the change reaches (module docstring; ``replan_window:
        tail`` the whole remaining horizon) with the batch engine and loads iSAM2 at the result. Returns the whole
        trajectory (L, n)."""
        started = time.perf_counter()
        s = self.problem.settings
        start = max(self.time - 1, 0)
        window = (start, self.problem.L - 1)
        res = None
        if s.replan_engine == "isam2":
            res = solve_constrained(self.problem, self.solver, self.solver.estimate(), multipliers=self.multipliers)
            self.multipliers = res.multipliers
            self.solver.load(res.solved, self.solver.estimate(), executing=True)
        windowed = (res is None and s.replan_window == "window" and "joint_constraint" in s.factors and self._appeared
                    and not self._moved)
        done = self._replan_window() if windowed else None
        if done is not None:
            res, window, Q = done
        else:
            res = self._replan_tail() if s.replan_engine == "batch" else res
            Q = self.estimate()
        self._appeared, self._moved = [], False
        self.plan = Q
        self.replans.append(ReplanResult(start, time.perf_counter() - started, res.iterations, res.rounds,
                                         collision_free(self.problem, Q), constraints_met(self.problem, Q), window))
        return Q

    def _replan_window(self) -> tuple[ConstrainedResult, tuple[int, int], np.ndarray] | None:
        """The window [a, b] the new obstacles reach, solved from a seed around them with both ends held (module
        docstring), and the trajectory: the window's solution, the current plan elsewhere (iSAM2 loaded at it follows
        the observations from there). No window: the plan is kept where it keeps the margin, else None (the caller
        re-solves the tail)."""
        problem, s = self.problem, self.problem.settings
        start = max(self.time - 1, 0)
        current = self.estimate()
        appeared = problem.with_obstacles(self._appeared)
        windows = colliding_windows(appeared, current, CollisionModel(appeared, required=s.obstacle_margin),
                                    first=start, pad=s.replan_window_pad)
        if not windows:
            if min_clearance(appeared, current[start:]) < s.hard_clearance:
                return None  # in collision and no window with clear ends (the sphere at a goal): the tail
            self._hold(current, None, start, start)
            kept = ConstrainedResult(current, nll(problem, current), 0, True, 0.0, solved=problem)
            return kept, (start, start), current
        a, b = windows[0][0], windows[-1][1]
        part = window_problem(problem, a, b, current[a], current[b] if b < problem.L - 1 else None)
        seed = detour_seed(part, current[a:b + 1], self._appeared)
        seed[0] = current[a]
        if b < problem.L - 1:
            seed[-1] = current[b]
        # round 0 the plain MAP, as in the batch plan: with the penalty rows from the first run instead (λ = 0) one
        # case of 11 (the 4 cm sphere on the path, from the executed estimate) took 32 iterations instead of 150, but 7
        # of 8 appearing spheres took 1.5–8× longer (the rows cost 3× per linearisation)
        res = solve_constrained(part, solver_for(s), seed)
        Q = current.copy()
        last = b + 1 if b == problem.L - 1 else b  # a held last slice keeps the plan exactly (as q_a does)
        Q[a + 1:last] = res.q[1:last - a]
        self._hold(Q, res.multipliers, a, b)
        return res, (a, b), Q

    def _hold(self, Q: np.ndarray, window_multipliers: Multipliers | None, a: int, b: int) -> None:
        """iSAM2 in the execution regime at ``Q`` over the problem augmented by the window's [a, b] multipliers and,
        outside it, the held ones (their margin shifts λ/ρ kept under the window's ρ; zero for a new obstacle)."""
        problem = self.problem
        L, S, O = problem.L, len(problem.kin.sphere_radii), len(problem.obstacles)
        if not O:
            self.multipliers = None
            self.solver.load(problem, Q, executing=True)
            return
        rho = window_multipliers.rho if window_multipliers is not None else 1.0 / problem.settings.constraint_sigma ** 2
        full = Multipliers(np.zeros((L, S, O)), np.zeros((max(L - 1, 0), S, O)), rho)
        kept = self._kept
        if kept is not None and kept.slices.shape == full.slices.shape:
            full.slices[:], full.intervals[:] = kept.slices * (rho / kept.rho), kept.intervals * (rho / kept.rho)
        if window_multipliers is not None:
            full.slices[a:b + 1] = window_multipliers.slices
            full.intervals[a:b] = window_multipliers.intervals
        self.multipliers = self._kept = full
        self.solver.load(augmented(problem, full), Q, executing=True)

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
        L = self.problem.L
        self._hold(Q, res.multipliers, start, L - 1)
        return res


def window_problem(problem: Problem, a: int, b: int, q_a: np.ndarray, q_b: np.ndarray | None = None) -> Problem:
    """Slices [a, b] of ``problem`` with ``q_a`` observed at the first (:meth:`.problem.Problem.tail`) and, given
    ``q_b``, a joint constraint N(q_b, σ_start²) at the last: a stretch of the horizon whose ends are held."""
    tail = problem.tail(a, q_a)
    m = int(b) - int(a) + 1
    if q_b is None and m == tail.L:
        return tail
    cut = slice(0, m)
    rels = [replace(rel, mean=rel.mean[cut], var=rel.var[cut], obj_p=rel.obj_p[cut], obj_R=rel.obj_R[cut],
                    rot_mean_R=None if rel.rot_mean_R is None else rel.rot_mean_R[cut]) for rel in tail.relations]
    n = problem.n
    mean = np.zeros((m, n)) if tail.joint_mean is None else np.array(tail.joint_mean[cut], dtype=float)
    var = np.full((m, n), np.inf) if tail.joint_var is None else np.array(tail.joint_var[cut], dtype=float)
    if q_b is not None:
        mean[-1], var[-1] = np.asarray(q_b, dtype=float), problem.settings.start_sigma ** 2
    return Problem(tail.kin, tail.t[cut], rels, mean, var, list(tail.obstacles), tail.start_q, tail.default_start,
                   tail.settings, None if tail.grasp is None else tail.grasp[cut],
                   None if tail.sphere_active is None else tail.sphere_active[cut], tail.carried)


def _widened(multipliers: Multipliers, obstacles: int) -> Multipliers:
    """``multipliers`` with zero columns for obstacles added after them (to ``obstacles`` in all)."""
    extra = obstacles - multipliers.slices.shape[-1]
    if extra <= 0:
        return multipliers
    pad = ((0, 0), (0, 0), (0, extra))
    return Multipliers(np.pad(multipliers.slices, pad), np.pad(multipliers.intervals, pad), multipliers.rho)
