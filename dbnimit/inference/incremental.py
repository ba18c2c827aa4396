"""MAP by iSAM2 while the plan is executed (thesis §5.4.1's incremental view, with smoothing).

The thesis plans the whole horizon and then executes it slice by slice while new observations
change factors. That is what :class:`IncrementalSolver` does: iSAM2 holds every slice from the
start, linearised at a batch-quality plan (the batch LM of :mod:`.batch`; growing the horizon one
slice at a time from the seed made Gauss–Newton iSAM2 diverge on Zora at T = 50 and 200 and
settle 8 % above the batch optimum at T = 100 — docs/inference.md, Performance). Then

* :meth:`step` executes the next slice: the measured configuration (by default the planned one)
  enters as an observation factor z̃_t → q_t, and one iSAM2 update re-solves the rest;
* :meth:`add_obstacle` / :meth:`move_object` swap the CustomFactor of the affected slices and
  :meth:`replan` re-plans only the window they affect: the old window and detours around a new
  obstacle (:mod:`.detours`) are refined together by windowed LM (:mod:`.window`), the best
  collision-free one is pulled into iSAM2 by temporary tight priors (one update), which are then
  released (a second update relinearises there);
* :meth:`check` compares with a batch solve of the same factors and falls back to it when the
  NLL exceeds ``fallback_ratio`` × the batch NLL or the plan collides; a replanning that finds no
  collision-free window falls back too. :attr:`fallback_rate` counts both.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import gtsam
import numpy as np

from ..factors import PriorTerm
from .gtsam_graph import linearize_slices, q_key, slice_factor, slice_rows, trajectory_from_values
from .nll import nll
from .detours import replaced
from .window import window_cost
from .problem import ObstacleData, Problem, check_start, make_obstacle

__all__ = ["IncrementalSolver", "CheckResult", "ReplanResult"]


@dataclass
class CheckResult:
    """Outcome of comparing the iSAM2 solution with a batch solve."""

    nll_incremental: float
    nll_batch: float
    collided: bool
    fell_back: bool
    seconds: float


@dataclass
class ReplanResult:
    """Outcome of one :meth:`IncrementalSolver.replan` of a change (window, detour chosen, time)."""

    window: tuple[int, int] | None  # slices [lo, hi) re-planned; None: nothing near the plan
    candidate: int  # 0 = the old plan refined, k ≥ 1 = detour k, -1 = batch fallback
    collision_free: bool
    fell_back: bool
    seconds: float
    sweep_rounds: int = 0  # continuation rounds the window's hinge took (detours.clear_window)
    repair_weight: float = 0.0  # task-weight multiplier of the window's constraint repair (0: none needed / none met)
    path: str = "window"  # "fast" (iSAM2 updates alone), "window", "rest" (the whole remainder), "batch", "none"
    constraints_met: bool = True  # the replanned plan within 3σ of the judged problem (False: reported, not hidden)
    first_clear_seconds: float = float("nan")  # time to the first collision-free plan held by iSAM2
    updates: int = 0  # iSAM2 updates the fast path took (0: not taken)


@dataclass
class _Change:
    """A scene change waiting for :meth:`IncrementalSolver.replan`."""

    from_slice: int
    obstacle: ObstacleData | None = None  # None: an object observation changed the task factors


@dataclass
class _Refinement:
    """The not-yet-executed plan being converged by windowed LM a few iterations per step after a replan."""

    X: np.ndarray  # (L − lo, n) the remainder from slice lo on
    lo: int
    iterations: int = 0


@dataclass
class _Bookkeeping:
    slice_factor: dict[int, int] = field(default_factory=dict)  # slice -> iSAM2 factor index
    slice_problem: dict[int, Problem] = field(default_factory=dict)  # slice -> the problem its factor was built from
    held: list[int] = field(default_factory=list)  # slices held by tight priors until the next replan
    pull: list[int] = field(default_factory=list)  # iSAM2 indices of those priors
    hold_at: dict[int, np.ndarray] = field(default_factory=dict)  # slice -> where its tight prior holds it
    anchor: dict[int, int] = field(default_factory=dict)  # slice -> iSAM2 index of its anchor prior


class IncrementalSolver:
    """iSAM2 over the whole horizon of ``problem``, linearised at a batch plan; ``init`` (L, n) is the
    batch plan's initial guess (default: the fused seed) and ``plan`` (L, n) an already solved plan
    to start from instead (no batch solve).

    iSAM2 holds the factors the plan is the optimum of: ``solved`` (with ``plan``), or the continued /
    repaired problem :func:`.reproduce_support.multi_start` ended with (:func:`.reproduce_support.solved_problem`);
    ``problem`` stays the one plans are checked against (constraints, sweep), :attr:`problem` is what iSAM2
    holds. With ``anchor_sigma`` (default ``settings.anchor_sigma``; 0 = off) every slice not yet executed
    also carries an anchor prior N(plan_t, σ_a²): Levenberg damping with a fixed μ = 1/σ_a² centred on the
    plan, so a Gauss–Newton step on the swept hinge (discontinuous in τ*, thin margin) cannot throw the plan
    into an obstacle (measured: 5 cm on the 4-demo column without it). A stationary plan stays the optimum.

    Every ``update`` is preceded by a prediction of what iSAM2 will relinearize — the variables
    whose linear delta reaches the threshold (gtsam's full relinearization check, ‖δ_j‖∞ ≥ threshold)
    and the new factors — and those slice factors are linearized together in one vectorised
    evaluation (:func:`.gtsam_graph.linearize_slices`); iSAM2's per-factor Python calls then read
    the results. A wrong prediction only costs the normal per-factor evaluation.
    """

    def __init__(self, problem: Problem, init: np.ndarray | None = None, relinearize_threshold: float = 0.01,
                 plan: np.ndarray | None = None, solved: Problem | None = None,
                 anchor_sigma: float | None = None) -> None:
        self.problem = problem
        self.checked = problem  # the problem plans are checked against (a new obstacle / object enters both)
        self.anchor_sigma = float(problem.settings.anchor_sigma if anchor_sigma is None else anchor_sigma)
        self.anchor_at: dict[int, np.ndarray] = {}  # slice -> where its anchor prior pulls it
        self.load_retries = 0  # loads repeated with tighter anchors because the loaded estimate collided
        self.kept_plan = 0  # executed slices commanded at the plan because the estimate's sweep to them collided
        self.relinearize_threshold = relinearize_threshold
        self.release_tolerance = 0.01  # relative cost increase of a released Gauss–Newton step still accepted
        self.checks: list[CheckResult] = []
        self.replans: list[ReplanResult] = []
        self.executed: dict[int, np.ndarray] = {}  # slice -> measured configuration
        self.pending: list[_Change] = []
        self.unswapped: set[int] = set()  # slices whose CustomFactor a change replaces at the next update
        self.cache: dict = {}
        self.frozen: set[int] = set()  # slices whose relinearization a step rejected (held at θ until a replan)
        self.rejected_steps = 0  # steps whose relinearization raised the NLL and was undone
        self.step_tolerance = 1e-6  # relative NLL increase of a relinearizing step still accepted
        self.defer_refinement = True  # replan adopts the collision-free window only; the rest converges in step()
        self.refine_per_step = 6  # LM iterations of that deferred convergence per executed slice
        self.window_stiffness = 1.0  # the replanned window is solved with the swept hinge at σ_obs / this
        self.refining: _Refinement | None = None
        self.refinements: list[tuple[int, bool]] = []  # per finished deferred convergence: (LM iterations, adopted)
        self.refine_seconds = 0.0  # time spent in the deferred convergence (:meth:`_refine_step`) so far
        self.fast_updates = 4  # iSAM2 updates the fast path of a new obstacle may take (0: slow path only)
        self.fast_buffer = 0.001  # sweep clearance (m) the fast path's estimate must keep over the affected slices
        t0 = time.perf_counter()
        if plan is None:
            from .batch import BatchSolver
            from .reproduce_support import multi_start

            from .reproduce_support import solved_problem

            if init is None:
                res = multi_start(problem, BatchSolver())
                plan, solved = res.q, solved_problem(problem, res)
            else:
                plan = BatchSolver().solve(problem, init).q
        self.plan_seconds = time.perf_counter() - t0
        if solved is not None:
            self.problem = solved
        self.reset_to(plan)

    # -- iSAM2 plumbing -------------------------------------------------------------------------

    def _load(self, Q: np.ndarray, holds: dict[int, np.ndarray] | None = None) -> None:
        """A fresh iSAM2 holding every slice's factors (and the executed observations, and tight priors
        at ``holds``), linearised at Q."""
        params = gtsam.ISAM2Params()
        params.setOptimizationParams(gtsam.ISAM2GaussNewtonParams())
        params.setRelinearizeThreshold(self.relinearize_threshold)
        params.relinearizeSkip = 1
        self.isam = gtsam.ISAM2(params)
        self.book = _Bookkeeping()
        self.unswapped = set()
        self.cache = {}
        self._linearized = False
        graph, values, slice_of = gtsam.NonlinearFactorGraph(), gtsam.Values(), []
        for t in range(self.problem.L):
            values.insert(q_key(t), Q[t])
            self._slice_factors(t, graph, slice_of)
        sigma = np.full(self.problem.n, self.problem.settings.start_sigma)
        for t, q in self.executed.items():
            graph.add(gtsam.PriorFactorVector(q_key(t), q, gtsam.noiseModel.Diagonal.Sigmas(sigma)))
            slice_of.append(None)
        first_anchor = len(slice_of)
        anchors = {t: q for t, q in self.anchor_at.items() if t not in self.executed}
        self._add_anchors(graph, anchors, slice_of)
        first_hold = len(slice_of)
        self._add_holds(graph, dict(holds or {}), slice_of)
        L = self.problem.L
        self.frozen = set()
        indices = self._update(graph, values, (), slice_of, {t: Q[t] for t in range(L)}, list(range(L)),
                               constrained=dissection_groups(L))
        self.book.anchor = dict(zip(anchors, indices[first_anchor:first_hold]))
        self._record_holds(dict(holds or {}), indices[first_hold:])
        self._linearized = True

    def _add_anchors(self, graph: gtsam.NonlinearFactorGraph, points: dict[int, np.ndarray], slice_of: list) -> None:
        """Append an anchor prior N(points[t], anchor_sigma²) on each q_t to ``graph`` (none when anchors are off)."""
        if self.anchor_sigma <= 0:
            return
        noise = gtsam.noiseModel.Isotropic.Sigma(self.problem.n, self.anchor_sigma)
        for t, q in points.items():
            graph.add(gtsam.PriorFactorVector(q_key(t), np.asarray(q, dtype=float), noise))
            slice_of.append(None)

    def _predicted_points(self, new_points: dict[int, np.ndarray], new_slices: list[int] = ()
                          ) -> tuple[set[int], dict[int, np.ndarray]]:
        """Variables iSAM2 will relinearize in the next update and the linearization point of each
        variable a relinearized or new factor touches (θ + δ for those, θ otherwise, new values as given)."""
        L = self.problem.L
        relin: set[int] = set()
        delta = theta = None
        if self._linearized:
            delta = np.asarray(self.isam.getDelta().vector(), dtype=float).reshape(L, self.problem.n)
            relin = set(np.flatnonzero(np.max(np.abs(delta), axis=1) >= self.relinearize_threshold).tolist())
            relin -= self.frozen
            theta = self.isam.getLinearizationPoint()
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
            if t + 1 < L:
                point(t + 1)
        for t in [*new_points, *new_slices]:
            point(t)
            if t > 0:
                point(t - 1)
        return relin, points

    def _update(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, remove: list[int] = (),
                slice_of: list[int | None] = (), new_points: dict[int, np.ndarray] | None = None,
                new_slices: list[int] = (), constrained: gtsam.KeyGroupMap | None = None,
                touched: int = 0) -> list[int]:
        """One iSAM2 update with the relinearizations it will do computed beforehand, all at once;
        returns the indices of the new factors. ``touched``: slices the new and removed factors act on."""
        removed = set(remove)
        present = {t for t, index in self.book.slice_factor.items() if index not in removed}
        relin, _ = self._predicted_points({}, ())
        factors = set(new_slices)
        if len(relin) + touched > 0.3 * self.problem.L:
            # gtsam re-solves in batch (relinearizing every factor) when most variables are affected
            factors |= present
        else:  # the factors touching a relinearized q_t: slice t's and slice t+1's (keys q_{t+1}, q_t)
            factors |= {u for t in relin for u in (t, t + 1) if u in present}
        relin, points = self._predicted_points(dict(new_points or {}), sorted(factors))
        self.cache.clear()
        by_problem: dict[int, tuple[Problem, list[int]]] = {}
        for t in sorted(factors):
            owner = self.problem if t in new_slices else self.book.slice_problem.get(t, self.problem)
            by_problem.setdefault(id(owner), (owner, []))[1].append(t)
        for owner, slices in by_problem.values():
            self.cache.update(linearize_slices(owner, slices, points))
        no_relin = None
        if self.frozen:
            no_relin = gtsam.KeyList()
            for t in sorted(self.frozen):
                no_relin.push_back(q_key(t))
        result = self.isam.update(graph, values, list(remove), constrained, no_relin)
        indices = [int(i) for i in result.getNewFactorsIndices()]
        for t, index in zip(slice_of, indices):
            if t is not None:
                self.book.slice_factor[t] = index
                self.book.slice_problem[t] = self.problem
        return indices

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

    # -- execution ------------------------------------------------------------------------------

    @property
    def time(self) -> int:
        """Number of slices executed so far (the next :meth:`step` executes slice ``time``)."""
        return len(self.executed)

    @property
    def done(self) -> bool:
        """True once every slice of the horizon has been executed."""
        return self.time >= self.problem.L

    def step(self, measured: np.ndarray | None = None) -> int:
        """Execute the next slice t: its measured configuration ``measured`` (n,) (default: the current
        plan's q_t) enters as an observation z̃_t → q_t (σ = start_sigma) and ONE iSAM2 update re-solves
        the remaining plan; returns t.

        A step that relinearizes is guarded: Gauss–Newton has no step control, and from an optimum of
        the hinge-obstacle cost its iterates can climb away (U-shape scene: NLL 33 → 10⁵ in ten
        steps). When the relinearized update raises the NLL of what iSAM2 holds, it is undone
        (:meth:`_undo`): the plan continues on the previous linearization, a linear update."""
        if self.done:
            raise IndexError("IncrementalSolver.step: every slice has already been executed")
        self._flush_swaps()
        if self.refining is not None:
            self._refine_step()
        t = self.time
        q = self._command(t) if measured is None else np.asarray(measured, dtype=float).reshape(self.problem.n)
        relin, _ = self._predicted_points({}, ())
        if relin:
            theta = gtsam.Values(self.isam.getLinearizationPoint())  # a copy (iSAM2 returns its own, which moves)
            before = self.estimate()
        self.executed[t] = q.copy()
        graph = gtsam.NonlinearFactorGraph()
        sigma = np.full(self.problem.n, self.problem.settings.start_sigma)
        graph.add(gtsam.PriorFactorVector(q_key(t), q, gtsam.noiseModel.Diagonal.Sigmas(sigma)))
        remove = []
        if t in self.book.held:  # the measurement replaces a hold on this slice
            k = self.book.held.index(t)
            remove = [self.book.pull.pop(k)]
            self.book.held.pop(k)
            self.book.hold_at.pop(t, None)
        if t in self.book.anchor:  # ... and the anchor on the plan
            remove.append(self.book.anchor.pop(t))
        self.anchor_at.pop(t, None)
        self._update(graph, gtsam.Values(), remove)
        if relin:
            after = self.estimate()
            moved = np.flatnonzero(np.any(after != before, axis=1))
            if len(moved):  # the cost of the factors touching the slices that moved, before and after
                a, b = int(moved[0]), int(moved[-1]) + 1
                old, new = window_cost(self.current_problem(), after, a, b, np.stack([before[a:b], after[a:b]]))
                if new > old + self.step_tolerance * max(old, 1e-12) or self._sweep_lost(before, after, a, b):
                    self._undo(trajectory_from_values(theta, self.problem.L), relin)
        return t

    def _command(self, t: int) -> np.ndarray:
        """The configuration slice t is executed at when no measurement is given: the estimate, unless a sweep
        from the executed q_{t−1} through it to the estimate or the plan of q_{t+1} collides and the same sweeps
        through the plan's q_t (its anchor) are clear — then the plan's (a linear update may shave the last tens
        of µm off a thin clearance; counted in :attr:`kept_plan`). The sweep check of Plan.success, before
        the slice is executed."""
        from .reproduce_support import min_clearance

        q = self._estimate_at(t)
        if t not in self.anchor_at or not self.checked.obstacles:
            return q
        before = [self.executed[t - 1]] if t > 0 else []
        after = []
        if t + 1 < self.problem.L:
            after = [self._estimate_at(t + 1)] + ([self.anchor_at[t + 1]] if t + 1 in self.anchor_at else [])

        def clear(x: np.ndarray) -> bool:  # one path: q_{t-1} → x → est_{t+1} → x → plan_{t+1}
            path = [*before, x] + [y for nxt in after for y in (nxt, x)][:-1] if after else [*before, x]
            return len(path) < 2 or min_clearance(self.checked, np.stack(path)) >= 0.0

        if clear(q):
            return q
        plan = self.anchor_at[t]
        if clear(plan):
            self.kept_plan += 1
            return plan.copy()
        return q

    def _sweep_lost(self, before: np.ndarray, after: np.ndarray, a: int, b: int) -> bool:
        """True when the sweep of slices [a − 1, b + 1) (the ones a step moved and their neighbours) is clear
        in ``before`` and collides in ``after`` (the check of Plan.success, :func:`.reproduce_support.sweep`)."""
        from .reproduce_support import min_clearance

        if not self.checked.obstacles:
            return False
        lo, hi = max(a - 1, 0), min(b + 1, self.problem.L)
        return min_clearance(self.checked, after[lo:hi]) < 0.0 <= min_clearance(self.checked, before[lo:hi])

    def _undo(self, theta: np.ndarray, relin: set[int]) -> None:
        """Undo a step's relinearization: iSAM2 cannot take an update back, so it is rebuilt linearised at
        the previous θ (L, n) with every factor it now holds (the new observation too) — the same linear
        system, hence the previous plan updated linearly by the observation — and the slices ``relin``
        stay at that θ (:attr:`frozen`) until a replanning adopts a new window there; held slices are not frozen
        (a window held at a detour must be relinearized there: frozen at the old plan's θ, releasing its holds
        one executed slice at a time moved it 4 cm into the new sphere, 4-demo column)."""
        frozen = self.frozen | (set(relin) - set(self.book.hold_at))  # held slices: relinearized at their hold
        self._load(theta, self.book.hold_at)
        self.frozen = frozen
        self.rejected_steps += 1

    def run(self) -> np.ndarray:
        """Execute every remaining slice as planned (one :meth:`step` each); returns q (L, n)."""
        while not self.done:
            self.step()
        return self.estimate()

    def converge(self, max_refine: int = 30, tolerance: float = 1e-7) -> np.ndarray:
        """Gauss–Newton iSAM2 iterations until the relative NLL change is below ``tolerance``; an iteration
        that raises the NLL stops the loop (the estimate is then pulled back to the best one seen)."""
        self._flush_swaps()
        problem = self.current_problem()
        Q = self.estimate()
        cost = nll(problem, Q)
        for _ in range(max_refine):
            self._update(gtsam.NonlinearFactorGraph(), gtsam.Values())
            Q_new = self.estimate()
            new = nll(problem, Q_new)
            if new > cost:
                self._adopt(Q, 0, problem.L)
                break
            settled = cost - new <= tolerance * max(cost, 1e-12)
            Q, cost = Q_new, new
            if settled:
                break
        return Q

    def _estimate_at(self, t: int) -> np.ndarray:
        return np.asarray(self.isam.calculateEstimateVector(q_key(t)), dtype=float)

    def planned(self, t: int) -> np.ndarray:
        """The current estimate of q_t (n,) alone (what the robot is commanded to next), O(1) in the horizon."""
        return self._estimate_at(t)

    def estimate(self) -> np.ndarray:
        """Current q (L, n): the executed slices and the plan of the rest."""
        values = self.isam.calculateEstimate()
        return np.stack([np.asarray(values.atVector(q_key(t)), dtype=float) for t in range(self.problem.L)])

    def current_problem(self) -> Problem:
        """The problem with the executed slices' observations as one more prior term (what iSAM2 holds)."""
        return self._with_executed(self.problem)

    def checked_problem(self) -> Problem:
        """The problem plans are judged by (constraints, sweep; the original one of a continued or repaired
        plan) with the executed slices' observations."""
        return self._with_executed(self.checked)

    def _with_executed(self, problem: Problem) -> Problem:
        if not self.executed:
            return problem
        idx = np.array(sorted(self.executed))
        p = replace(problem)
        p.prior_terms = [*p.prior_terms, PriorTerm("executed", idx, np.stack([self.executed[t] for t in idx]),
                                                   np.full((len(idx), p.n), p.settings.start_sigma))]
        return p

    # -- new observations -----------------------------------------------------------------------

    def _defer_swap(self, problem: Problem, slices: list[int]) -> None:
        """Make ``problem`` the solver's problem and mark ``slices`` for a new CustomFactor; iSAM2 takes it
        in the adoption update of :meth:`replan` (or :meth:`_flush_swaps` before anything else updates),
        which saves one update of the remaining horizon per change."""
        self.problem = problem
        self.unswapped |= {t for t in slices if t in self.book.slice_factor}

    def _swap_update(self, points: dict[int, np.ndarray], hold_rest: bool = True) -> None:
        """ONE iSAM2 update that replaces the CustomFactor of the slices marked by :meth:`_defer_swap` by the
        current problem's and holds q_t at ``points[t]`` with tight priors (the previous holds removed);
        with ``hold_rest`` the swapped and previously held slices not in ``points`` are held at their
        estimate: an uncontrolled Gauss–Newton step on a newly active obstacle hinge throws the plan far
        off (measured: 2.3 rad)."""
        swap = sorted(self.unswapped & set(self.book.slice_factor))
        graph, slice_of = gtsam.NonlinearFactorGraph(), []
        for t in swap:
            graph.add(slice_factor(self.problem, t, cache=self.cache))
            slice_of.append(t)
        remove = [self.book.slice_factor[t] for t in swap] + list(self.book.pull)
        points = dict(points)
        for t in sorted(set(swap) | set(self.book.held)) if hold_rest else ():
            if t not in points:
                points[t] = self._estimate_at(t)
        self._add_holds(graph, points, slice_of)
        anchors = {t: q for t, q in points.items() if t not in self.executed} if self.anchor_sigma > 0 else {}
        remove += [self.book.anchor.pop(t) for t in anchors if t in self.book.anchor]
        self._add_anchors(graph, anchors, slice_of)  # the anchors move with the plan held / adopted there
        involved = [*points, *swap, *self.book.held]
        touched = max(involved) - min(involved) + 1 if involved else 0
        indices = self._update(graph, gtsam.Values(), remove, slice_of, None, swap, touched=touched)
        first_anchor = len(swap) + len(points)
        self._record_holds(points, indices[len(swap):first_anchor])
        self.book.anchor.update(zip(anchors, indices[first_anchor:]))
        self.anchor_at.update({t: np.asarray(q, dtype=float).copy() for t, q in anchors.items()})
        self.unswapped = set()

    def _flush_swaps(self) -> None:
        """Take in deferred factor swaps now (holding those slices at their estimate until :meth:`replan`)."""
        if self.unswapped:
            self._swap_update({})

    def _add_holds(self, graph: gtsam.NonlinearFactorGraph, points: dict[int, np.ndarray], slice_of: list) -> None:
        """Append a tight prior (σ 1e-6) at ``points[t]`` on each q_t to ``graph``."""
        tight = gtsam.noiseModel.Isotropic.Sigma(self.problem.n, 1e-6)
        for t, q in points.items():
            graph.add(gtsam.PriorFactorVector(q_key(t), np.asarray(q, dtype=float), tight))
            slice_of.append(None)

    def _record_holds(self, points: dict[int, np.ndarray], indices: list[int]) -> None:
        """Remember the tight priors just added (slice → point, in ``points`` order) and their iSAM2 indices."""
        self.book.held, self.book.pull = list(points), list(indices)
        self.book.hold_at = {t: np.asarray(q, dtype=float).copy() for t, q in points.items()}

    def add_obstacle(self, obstacle, from_slice: int = 0, influence: float = 0.15) -> list[int]:
        """Take in a new obstacle (Sphere/Box/ObstacleData) seen at slice ``from_slice`` (not before the
        next slice to execute); returns the slices whose factor now holds it.

        Slices whose current plan passes within ``influence`` m (+ margin) of the obstacle get a new
        CustomFactor; the others' hinge rows are zero at the plan. :meth:`replan` then re-plans the
        window around it; a replanned path that still hits it elsewhere is caught by :meth:`check`.
        """
        from ..factors.obstacle import signed_distance

        o = obstacle if isinstance(obstacle, ObstacleData) else make_obstacle(
            obstacle, self.problem.kin.dim, f"obstacle{len(self.problem.obstacles)}")
        problem = self.problem.with_obstacles([*self.problem.obstacles, o])
        check_start(problem)
        self.checked = self.checked.with_obstacles([*self.checked.obstacles, o])
        start = max(int(from_slice), self.time)
        centers = problem.kin.centers(self.estimate())
        d = signed_distance(o, centers)[0] - problem.kin.sphere_radii
        near = np.min(d, axis=1) < problem.settings.obstacle_margin + influence
        affected = [t for t in range(start, problem.L) if near[t]]
        self._defer_swap(problem, affected)
        self.pending.append(_Change(start, o))
        return affected

    def move_object(self, name: str, position: np.ndarray, from_slice: int = 0) -> None:
        """Take in a new observation of object ``name`` valid from ``from_slice`` on (not before the next
        slice to execute); :meth:`replan` then re-plans the slices from there."""
        start = max(int(from_slice), self.time)
        problem = self.problem.with_object_position(name, position, start)
        self.checked = self.checked.with_object_position(name, position, start)
        self._defer_swap(problem, list(range(start, problem.L)))
        self.pending.append(_Change(start))

    def replan(self, iterations: int = 1, max_window_iterations: int = 25, refine_iterations: int = 60) -> np.ndarray:
        """Re-plan every pending change: windowed LM over the slices it affects (old window and detours
        around a new obstacle, :func:`.detours.replan_window`), the best window adopted by iSAM2, then
        ``iterations`` − 1 further Gauss–Newton updates; returns q (L, n). A change after which no
        collision-free window is found falls back to a batch solve of the remaining slices."""
        from .detours import replan_window
        from .window import solve_window

        for change in self.pending:
            t0 = time.perf_counter()
            Q = self.estimate()
            if change.obstacle is not None and self.fast_updates > 0:
                fast = self._fast_replan(change, Q, t0)
                if fast is not None:
                    self.replans.append(fast)
                    continue
            problem = self.current_problem()
            if change.obstacle is not None:
                # the window is repaired as it is; the widened repair only after the remainder solve failed
                # (_keep_constraints): on the bench sphere and the slow cases at T = 100 it never met both
                chosen = replan_window(problem, Q, change.obstacle, change.from_slice,
                                       max_iterations=max_window_iterations, stiffness=self.window_stiffness,
                                       checked=self.checked_problem(), repair_pads=(0,))
                if chosen is None:
                    self._flush_swaps()
                    self._release()
                    self.replans.append(ReplanResult(None, 0, True, False, time.perf_counter() - t0))
                    continue
                window, X, candidate, free = (chosen.lo, chosen.hi), chosen.X, chosen.candidate, chosen.collision_free
                path, met = "window", True
                if free:
                    window, X, path, met = self._keep_constraints(problem, Q, change.from_slice, window, X,
                                                                  max_window_iterations)
                if free and self.defer_refinement:
                    Q_new = replaced(Q, window[0], window[1], X)
                    if _collision_free(problem, Q_new):
                        # adopt the window now, in the update that also swaps the changed factors, and hold it;
                        # the rest converges over the following steps (_refine_step)
                        self._hold(X, *window, base=Q)
                        self.refining = _Refinement(Q_new[change.from_slice:].copy(), change.from_slice)
                        seconds = time.perf_counter() - t0
                        self.replans.append(ReplanResult(window, candidate, True, False, seconds, chosen.sweep_rounds,
                                                         chosen.repair_weight, path, met, seconds))
                        continue
                if free:  # the rest of the plan follows the new window: LM over every slice not yet executed
                    Q_new = replaced(Q, window[0], window[1], X)
                    window = (change.from_slice, problem.L)
                    X = solve_window(problem, Q_new, *window, Q_new[None, window[0]:], max_iterations=refine_iterations).X[0]
                    Q_new[window[0]:] = X
                    free = _collision_free(problem, Q_new)
            else:
                window = (change.from_slice, problem.L)
                res = solve_window(problem, Q, *window, Q[None, window[0]:window[1]], max_iterations=max_window_iterations)
                X, candidate = res.X[0], 0
                Q_new = replaced(Q, window[0], window[1], X)
                free = _collision_free(problem, Q_new)
            path = "window"
            if not free:  # the window route's remainder solve (the window kept in the plan as one start)
                tried = replaced(Q, window[0], window[1], X)
                X, free = self._remainder_solve(problem, Q, change.from_slice, extra=[tried[change.from_slice:]])
                window, candidate = (change.from_slice, problem.L), -1
                path = "rest" if free and change.obstacle is not None else "batch"
            fell_back = path == "batch"
            self._adopt(X, *window)
            seconds = time.perf_counter() - t0
            met = constraints_met_(self.checked_problem(), self.estimate())
            self.replans.append(ReplanResult(window, candidate, free, fell_back, seconds, path=path,
                                             constraints_met=met, first_clear_seconds=seconds if free else float("nan")))
        self.pending = []
        for _ in range(max(0, iterations - 1)):
            self._update(gtsam.NonlinearFactorGraph(), gtsam.Values())
        return self.estimate()

    def _keep_constraints(self, problem: Problem, Q: np.ndarray, start: int, window: tuple[int, int], X: np.ndarray,
                          max_iterations: int = 25) -> tuple[tuple[int, int], np.ndarray, str, bool]:
        """Collision-free first, then the constraints: when the clear ``window`` X leaves a task row of the judged
        problem beyond 3σ, the whole remainder from ``start`` is re-solved (:func:`.detours.replan_rest`, one start at a
        time: the old plan, the plan with the window in it, the fused seed, the window's detours in the old plan) and
        taken when it is clear and violates fewer rows; else the window's repair widened by
        :data:`.detours.REPAIR_PAD` slices is tried (kept when it meets both). Returns (window, X, path "window" | "rest", constraints met)."""
        from .detours import REPAIR_PAD, repair_window
        from .reproduce_support import constraint_violations

        checked = self.checked_problem()
        Q_new = replaced(Q, window[0], window[1], X)
        violated = len(constraint_violations(checked, Q_new))
        if not violated:
            return window, X, "window", True
        X_rest, rest_free = self._remainder_solve(problem, Q, start, extra=[Q_new[start:]])
        Q = self._executed_past(Q, start)  # the remainder joins the measured configurations
        Q_rest = replaced(Q, start, len(Q), X_rest)
        if rest_free and len(constraint_violations(checked, Q_rest)) < violated:
            return (start, problem.L), X_rest, "rest", constraints_met_(checked, Q_rest)
        lo, hi, Xw, weight = repair_window(problem, checked, Q, *window, X, max_iterations, start, pads=(REPAIR_PAD,))
        if weight:
            return (lo, hi), Xw, "window", True
        return window, X, "window", False

    def _fast_replan(self, change: _Change, Q: np.ndarray, t0: float) -> ReplanResult | None:
        """The fast path for a new obstacle that needs only a local deformation: the changed factors enter iSAM2 in
        ONE update (the anchors at the plan damp its Gauss–Newton step), followed by up to ``fast_updates`` − 1
        updates with the anchors of the affected window re-centred at the estimate (Levenberg iterations that
        relinearize the moved slices only); after each, the sweep of the window and its neighbours is checked
        (:func:`.reproduce_support.min_clearance` on those slices alone) and the task rows there. The first estimate
        that clears the sweep by ``fast_buffer`` and leaves no row of the window beyond 3σ that the plan met is
        kept (ReplanResult path "fast"; the remainder then converges over the following steps, :meth:`_refine_step`).
        None when it does not: iSAM2's anchors are put back at the plan and the slow path runs from ``Q``."""
        from .detours import affected_window
        from .reproduce_support import constraint_violations, min_clearance

        problem = self.current_problem()
        found = affected_window(problem, Q, change.obstacle, change.from_slice)
        if found is None:
            return None
        lo, hi = found[0]
        a, b = max(lo - 1, 0), min(hi + 1, problem.L)
        checked = self.checked_problem()
        before = {(v.constraint, v.slice, v.row) for v in constraint_violations(checked, Q) if lo <= v.slice < hi}
        anchors = {t: self.anchor_at[t].copy() for t in range(lo, hi) if t in self.anchor_at}
        swap = sorted(self.unswapped & set(self.book.slice_factor))
        for k in range(self.fast_updates):
            self._reanchor({} if k == 0 else {t: self._estimate_at(t) for t in anchors}, swap if k == 0 else [])
            span = np.stack([self._estimate_at(t) for t in range(a, b)])
            if min_clearance(checked, span) < self.fast_buffer:
                continue
            Q_new = self.estimate()
            after = {(v.constraint, v.slice, v.row) for v in constraint_violations(checked, Q_new) if lo <= v.slice < hi}
            if after - before:
                continue
            seconds = time.perf_counter() - t0
            self.refining = _Refinement(Q_new[change.from_slice:].copy(), change.from_slice)
            return ReplanResult((lo, hi), 0, True, False, seconds, path="fast", constraints_met=constraints_met_(checked, Q_new),
                                first_clear_seconds=seconds, updates=k + 1)
        self._reanchor(anchors, [])  # the slow path starts from the plan
        return None

    def _reanchor(self, points: dict[int, np.ndarray], swap: list[int]) -> None:
        """ONE iSAM2 update that moves the anchors of slices ``points`` to ``points[t]`` and replaces the CustomFactor
        of the slices ``swap`` by the current problem's (no holds: the anchors damp the step)."""
        graph, slice_of = gtsam.NonlinearFactorGraph(), []
        for t in swap:
            graph.add(slice_factor(self.problem, t, cache=self.cache))
            slice_of.append(t)
        remove = [self.book.slice_factor[t] for t in swap]
        points = {t: q for t, q in points.items() if t not in self.executed} if self.anchor_sigma > 0 else {}
        remove += [self.book.anchor.pop(t) for t in points if t in self.book.anchor]
        self._add_anchors(graph, points, slice_of)
        involved = [*swap, *points]
        touched = max(involved) - min(involved) + 1 if involved else 0
        indices = self._update(graph, gtsam.Values(), remove, slice_of, None, swap, touched=touched)
        self.book.anchor.update(zip(points, indices[len(swap):]))
        self.anchor_at.update({t: np.asarray(q, dtype=float).copy() for t, q in points.items()})
        self.unswapped -= set(swap)

    def _hold(self, X: np.ndarray, lo: int, hi: int, base: np.ndarray | None = None) -> None:
        """Move iSAM2's estimate of slices [lo, hi) to X and keep it there by tight priors (replacing the
        previous holds), anchored there too: ONE rebuild linearised at the new plan, with the deferred factor
        swaps (a hold added by an update leaves θ at the old plan; its relinearization, step by step, was
        undone 34 times by the step guard on the 4-demo column, each undo a rebuild)."""
        Q = self.estimate() if base is None else np.array(base, dtype=float)
        Q[lo:hi] = X
        points = {t: X[k] for k, t in enumerate(range(lo, hi))}
        self.anchor_at.update({t: q.copy() for t, q in points.items() if t not in self.executed})
        self._load(Q, points)

    def _refine_step(self) -> None:
        """``refine_per_step`` LM iterations of the deferred convergence of the slices after the next one to
        execute (:meth:`replan`); once converged, adopted (:meth:`_adopt`) when its sweep keeps ``fast_buffer``
        (or the held plan's clearance, if smaller), it is cheaper and it meets the constraints the held plan meets, else the held, collision-free plan stays (time in :attr:`refine_seconds`)."""
        started = time.perf_counter()
        try:
            self._refine_iterations()
        finally:
            self.refine_seconds += time.perf_counter() - started

    def _refine_iterations(self) -> None:
        from .window import solve_window, window_cost

        ref = self.refining
        lo = self.time + 1
        L = self.problem.L
        if lo >= L - 1:
            self.refining = None
            return
        problem = self.current_problem()
        Q = self.estimate()
        start = Q.copy()
        start[lo:] = ref.X[lo - ref.lo:]
        res = solve_window(problem, start, lo, L, start[None, lo:], max_iterations=self.refine_per_step)
        ref.X, ref.lo, ref.iterations = res.X[0], lo, ref.iterations + int(res.iterations[0])
        if not res.converged[0]:
            return
        self.refining = None
        Q_new = replaced(Q, lo, len(Q), ref.X)
        checked = self.checked_problem()
        from .reproduce_support import constraints_met, min_clearance

        held_clear = min_clearance(checked, Q[lo - 1:])  # no clearance traded for cost below the buffer either
        adopt = min_clearance(checked, Q_new[lo - 1:]) >= min(self.fast_buffer, held_clear) and \
            window_cost(problem, Q_new, lo, L)[0] < window_cost(problem, Q, lo, L)[0] and \
            (constraints_met(checked, Q_new) or not constraints_met(checked, Q))  # no constraint traded for cost
        if adopt:
            self._adopt(ref.X, lo, L)
        self.refinements.append((ref.iterations, bool(adopt)))

    def _executed_past(self, Q: np.ndarray, start: int) -> np.ndarray:
        """A copy of ``Q`` whose slices before ``start`` are the executed (measured) configurations."""
        Q = np.array(Q, dtype=float)
        for t in range(min(start, len(Q))):
            if t in self.executed:
                Q[t] = self.executed[t]
        return Q

    def _remainder_solve(self, problem: Problem, Q: np.ndarray, start: int,
                         extra: list[np.ndarray] = ()) -> tuple[np.ndarray, bool]:
        """The remainder [start, L) of ``Q`` re-solved under the rule with Q[:start] as the executed (FIXED: a
        full-horizon LM from the fused seed left them 0.4 rad off their 1 mrad observations) past
        (:func:`.detours.replan_rest`; starts :func:`.detours.rest_starts`: the old plan, ``extra`` — e.g. the plan with
        the replanned window in it — the fused seed, the detours); returns (X, collision-free). The one remainder solve
        of the "rest" route, the fallback and :meth:`check`."""
        from .detours import replan_rest, rest_starts

        Q = self._executed_past(Q, start)
        if start >= problem.L:
            return Q[start:], _collision_free(self.checked_problem(), Q)
        obstacle = self.checked.obstacles[-1] if self.checked.obstacles else None
        starts = rest_starts(problem, Q, start, obstacle, extra=extra)
        rest = replan_rest(problem, self.checked_problem(), Q, start, np.stack(starts))
        return rest.X, bool(rest.collision_free)

    def _adopt(self, X: np.ndarray, lo: int, hi: int) -> None:
        """Move iSAM2's estimate of slices [lo, hi) to X (hi − lo, n): tight priors at X replace the holds
        for one update (the Gauss–Newton step lands on X), and are released in the next, which
        relinearizes at X. When that free step raises the window's cost, X is held again."""
        from .window import window_cost

        points = {t: X[k] for k, t in enumerate(range(lo, hi))}
        span = [*points, *self.book.held, *self.unswapped]
        a, b = min(span), max(span) + 1  # the window and the slices held or changed since the change
        self.frozen -= set(range(a, b))  # the adoption moves θ there: relinearization must be free
        self._swap_update(points, hold_rest=False)  # with the changed factors deferred since the change
        adopted = self.estimate()
        self._release()
        problem = self.current_problem()
        Q = self.estimate()
        before = window_cost(problem, adopted, a, b)[0]
        if window_cost(problem, Q, a, b)[0] > before + max(self.release_tolerance * before, 1e-9):
            graph, slice_of = gtsam.NonlinearFactorGraph(), []
            points = {t: adopted[t] for t in range(a, b)}
            self._add_holds(graph, points, slice_of)
            self._record_holds(points, self._update(graph, gtsam.Values(), touched=b - a))

    def _release(self) -> None:
        """Remove the hold priors (one update)."""
        if self.book.pull:
            self._update(gtsam.NonlinearFactorGraph(), gtsam.Values(), list(self.book.pull), touched=len(self.book.held))
        self._record_holds({}, [])

    def reset_to(self, Q: np.ndarray) -> None:
        """Restart iSAM2 linearised at trajectory ``Q`` (the plan, or a batch fallback), anchored there, in one
        update. When Q's sweep is clear and the loaded estimate's is not (the load's Gauss–Newton step), it is
        reloaded with anchors 10× tighter, up to 3 times (:attr:`load_retries`)."""
        from .reproduce_support import min_clearance

        Q = np.asarray(Q, dtype=float)
        self.anchor_at = {t: Q[t].copy() for t in range(self.problem.L) if t not in self.executed}
        self._load(Q)
        if not self.checked.obstacles or self.anchor_sigma <= 0 or min_clearance(self.checked, Q) < 0.0:
            return
        while self.load_retries < 3 and min_clearance(self.checked, self.estimate()) < 0.0:
            self.anchor_sigma *= 0.1
            self.load_retries += 1
            self._load(Q)

    def check(self, batch_q: np.ndarray | None = None, ratio: float | None = None) -> CheckResult:
        """Compare with a batch solve of the same factors (after slices were executed: of the remaining horizon, the
        executed slices fixed); on degradation (NLL ratio or collision) adopt it."""
        from .batch import BatchSolver
        from .reproduce_support import multi_start

        t0 = time.perf_counter()
        self._flush_swaps()
        p = self.current_problem()
        ratio = p.settings.fallback_ratio if ratio is None else ratio
        Q = self.estimate()
        mine = nll(p, Q)
        if batch_q is None and self.executed:  # the past is conditioned on: only the remaining horizon is solved
            start = self.time
            batch_q = self._executed_past(Q, start)
            batch_q[start:] = self._remainder_solve(p, batch_q, start)[0]
        elif batch_q is None:
            batch_q = multi_start(p, BatchSolver(), extra_inits=[Q]).q
        theirs = nll(p, batch_q)
        collided = not _collision_free(p, Q)
        fell_back = collided or mine > ratio * max(theirs, 1e-12)
        if fell_back:
            self.reset_to(batch_q)
        result = CheckResult(mine, theirs, collided, fell_back, time.perf_counter() - t0)
        self.checks.append(result)
        return result

    @property
    def fallback_rate(self) -> float:
        """Fraction of checks and replannings that fell back to a batch solve (0 without any)."""
        events = [c.fell_back for c in self.checks] + [r.fell_back for r in self.replans]
        return float(np.mean(events)) if events else 0.0


def dissection_groups(L: int) -> gtsam.KeyGroupMap:
    """Elimination groups of q_0 … q_{L−1} in nested-dissection order (the middle slice last, then the
    middles of both halves, …): the Bayes tree of the chain is then O(log L) deep, so an observation
    at any slice re-eliminates O(log L) cliques. gtsam's default order puts the root at one end of
    the chain (measured at T = 200: 66 ms for a step at the far end, 14 ms with this order)."""
    depth = np.zeros(L, dtype=int)
    stack = [(0, L, 0)]
    while stack:
        lo, hi, d = stack.pop()
        if lo < hi:
            mid = (lo + hi) // 2
            depth[mid] = d
            stack += [(lo, mid, d + 1), (mid + 1, hi, d + 1)]
    groups = gtsam.KeyGroupMap()
    for t in range(L):
        groups.insert2(q_key(t), int(depth.max() - depth[t]))
    return groups


def constraints_met_(problem: Problem, Q: np.ndarray) -> bool:
    from .reproduce_support import constraints_met

    return constraints_met(problem, Q)


def _collision_free(problem: Problem, Q: np.ndarray) -> bool:
    from .reproduce_support import collision_free

    return collision_free(problem, Q)
