"""Replanning after an obstacle appears mid-run, per path (docs/inference.md, "Replanning, round 6"): the rule is
collision-free first, then the constraints — met, or reported as missed (ReplanResult.constraints_met)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from dbnimit import scenes
from dbnimit.inference.adapter import from_skill
from dbnimit.inference.batch import BatchSolver
from dbnimit.inference.detours import replan_window
from dbnimit.inference.incremental import IncrementalSolver
from dbnimit.inference.performance import appearing_obstacle_cases
from dbnimit.inference.reproduce_support import (collision_free, constraint_violations, constraints_met, min_clearance,
                                                 multi_start, solved_problem)
from dbnimit.scene import Sphere


@pytest.fixture(scope="module")
def column50():
    show = scenes.column_scene(steps=50)
    problem = from_skill(show.learn(), show.scene)
    res = multi_start(problem, BatchSolver())
    return problem, res.q, solved_problem(problem, res)


def _run_to(problem, plan, solved, slice_: int, noise: float = 1e-3) -> tuple[IncrementalSolver, np.random.Generator]:
    solver = IncrementalSolver(problem, plan=plan, solved=solved)
    rng = np.random.default_rng(0)
    while solver.time < slice_:
        solver.step(solver.planned(solver.time) + rng.normal(0.0, noise, problem.n))
    return solver, rng


def _finish(solver: IncrementalSolver, rng: np.random.Generator) -> np.ndarray:
    while not solver.done:
        solver.step(solver.planned(solver.time) + rng.normal(0.0, 1e-3, solver.problem.n))
    return solver.estimate()


def test_a_sphere_beside_the_path_is_taken_in_by_the_fast_path_alone(column50):
    problem, plan, solved = column50
    seen, sphere = appearing_obstacle_cases(problem, plan, 10)[1]  # 2 cm sphere grazing the path (hinge active)
    solver, rng = _run_to(problem, plan, solved, seen)
    before = solver.estimate()
    solver.add_obstacle(sphere, from_slice=seen)
    with_it = solver.checked_problem()
    assert min_clearance(with_it, before) < with_it.settings.obstacle_margin  # the hinge is active on the old plan
    Q = solver.replan()
    r = solver.replans[-1]
    assert r.path == "fast" and r.updates >= 1 and not r.fell_back and r.collision_free and r.constraints_met
    assert r.first_clear_seconds <= r.seconds
    assert min_clearance(with_it, Q) >= solver.fast_buffer and constraints_met(with_it, Q)
    assert not solver.unswapped  # the new factors are in iSAM2: no hold, the anchors damp the update
    assert not solver.book.held
    np.testing.assert_allclose(Q[:seen], before[:seen], atol=1e-6)  # the executed slices stay
    assert np.max(np.abs(Q - before)) > 1e-4  # ... and the rest moved away from the sphere
    Q = _finish(solver, rng)
    end = solver.checked_problem()
    assert collision_free(end, Q) and constraints_met(end, Q) and solver.fallback_rate == 0.0


def test_the_fast_path_can_be_switched_off_and_the_slow_path_meets_the_same_rule(column50):
    problem, plan, solved = column50
    seen, sphere = appearing_obstacle_cases(problem, plan, 10)[1]
    solver, rng = _run_to(problem, plan, solved, seen)
    solver.fast_updates = 0
    solver.add_obstacle(sphere, from_slice=seen)
    Q = solver.replan()
    r = solver.replans[-1]
    assert r.path in ("window", "rest") and r.updates == 0 and r.collision_free
    assert collision_free(solver.checked_problem(), Q) and r.constraints_met == constraints_met(solver.checked_problem(), Q)


def test_a_sphere_on_the_path_fails_the_fast_path_and_the_slow_path_starts_from_the_old_plan(column50):
    problem, plan, solved = column50
    solver, rng = _run_to(problem, plan, solved, 16)
    before = solver.estimate()
    anchors = {t: q.copy() for t, q in solver.anchor_at.items()}
    new = Sphere(center=0.5 * (scenes.PICK + scenes.PLACE) + [0.0, -0.08, scenes.TRANSPORT_HEIGHT], radius=0.04)
    solver.add_obstacle(new, from_slice=16)
    change = solver.pending[0]
    assert solver._fast_replan(change, before, time.perf_counter()) is None  # deep in the sphere: not local
    for t, q in anchors.items():  # the anchors are back at the plan
        np.testing.assert_allclose(solver.anchor_at[t], q, atol=1e-12)
    solver.pending = [change]
    Q = solver.replan()
    r = solver.replans[-1]
    assert r.path in ("window", "rest") and r.collision_free and r.constraints_met
    Q = _finish(solver, rng)
    end = solver.checked_problem()
    assert collision_free(end, Q) and constraints_met(end, Q)


def test_at_t100_the_window_repair_leaves_a_row_and_the_remainder_solve_keeps_it():
    """The bench case at T = 100: the window (slices 67-77) is clear but leaves the target row 8 sigma off (measured);
    the whole remainder re-solved from the old plan is clear (1 mm buffer) and within 3 sigma, to the end of the run."""
    show = scenes.column_scene(steps=100)
    problem = from_skill(show.learn(), show.scene)
    res = multi_start(problem, BatchSolver())
    solver, rng = _run_to(problem, res.q, solved_problem(problem, res), 33)
    new = Sphere(center=0.5 * (scenes.PICK + scenes.PLACE) + [0.0, -0.08, scenes.TRANSPORT_HEIGHT], radius=0.04)
    Q0 = solver.estimate()
    solver.add_obstacle(new, from_slice=33)
    chosen = replan_window(solver.current_problem(), Q0, solver.checked.obstacles[-1], 33,
                           checked=solver.checked_problem())
    windowed = Q0.copy()
    windowed[chosen.lo:chosen.hi] = chosen.X
    assert chosen.collision_free and constraint_violations(solver.checked_problem(), windowed)
    solver.replan()
    r = solver.replans[-1]
    assert r.path == "rest" and r.window == (33, 100) and r.collision_free and r.constraints_met and not r.fell_back
    Q = _finish(solver, rng)
    end = solver.checked_problem()
    assert min_clearance(end, Q) > 0.0 and constraints_met(end, Q) and solver.fallback_rate == 0.0


def _no_window(*args, **kwargs):
    """A replan_window that finds the affected window but no collision-free one: forces the batch fallback."""
    chosen = replan_window(*args, **kwargs)
    chosen.collision_free = False
    return chosen


def test_the_batch_fallback_never_moves_the_executed_slices(column50, monkeypatch):
    """The fallback re-solves only the remaining horizon, the executed slices fixed (a full-horizon multi-start left
    them 0.4 rad off their 1 mrad observations, NLL 1.9e6). With no clear window the replan takes the remainder solve
    of the "rest" route (the unclear window kept in the plan as one start); it finds a clear plan, so the path is
    "rest", not a "batch" fallback (that label is left for a remainder solve that is not clear either)."""
    import dbnimit.inference.detours as detours
    from dbnimit.inference.nll import nll

    problem, plan, solved = column50
    solver, rng = _run_to(problem, plan, solved, 16)
    executed = solver.estimate()[:16]  # iSAM2's estimate of the executed slices (their observations at start_sigma)
    solver.fast_updates = 0
    monkeypatch.setattr(detours, "replan_window", _no_window)
    new = Sphere(center=0.5 * (scenes.PICK + scenes.PLACE) + [0.0, -0.08, scenes.TRANSPORT_HEIGHT], radius=0.04)
    solver.add_obstacle(new, from_slice=16)
    Q = solver.replan()
    r = solver.replans[-1]
    assert r.path == "rest" and not r.fell_back and r.candidate == -1 and r.window == (16, problem.L)
    np.testing.assert_allclose(Q[:16], executed, atol=1e-5)  # the past stays where it was executed
    planned_step = np.max(np.abs(np.diff(plan, axis=0)))
    assert np.max(np.abs(Q[16] - Q[15])) < 3.0 * planned_step  # ... and the remainder joins it (no jump at slice 16)
    checked = solver.checked_problem()
    assert r.collision_free and collision_free(checked, Q)
    assert nll(checked, Q) < 1e3


def test_check_after_executed_slices_solves_only_the_remainder(column50):
    problem, plan, solved = column50
    solver, rng = _run_to(problem, plan, solved, 20)
    executed = solver.estimate()[:20]
    result = solver.check(ratio=0.0)  # ratio 0: always adopt the batch plan
    assert result.fell_back
    Q = solver.estimate()
    np.testing.assert_allclose(Q[:20], executed, atol=1e-5)
    assert collision_free(solver.checked_problem(), Q) and result.nll_batch < 1e3


@pytest.mark.slow
def test_at_t100_case_8_the_remainder_solve_keeps_the_plan_clear_and_in_range():
    """Appearing-obstacle case 8 at T = 100 (5 cm sphere seen at slice 48): the window leaves rows beyond 3σ and the
    remainder solve keeps the plan clear. Before joint_limits was a default factor, one detour start of the remainder
    reached a plan clear AND within 3σ, but only through LM trial steps 3.15 rad past a joint limit (measured,
    /tmp/jl/case8c.py); inside the range that start ends met but not clear, so the plan kept is clear (~1 cm) with the
    mug/target rows of slice 68 ~5σ off — reported as constraints_met False, not hidden."""
    show = scenes.column_scene(steps=100)
    problem = from_skill(show.learn(), show.scene)
    res = multi_start(problem, BatchSolver())
    seen, sphere = appearing_obstacle_cases(problem, res.q, 10)[8]
    solver = IncrementalSolver(problem, plan=res.q, solved=solved_problem(problem, res))
    rng = np.random.default_rng(8)
    while solver.time < seen:
        solver.step(solver.planned(solver.time) + rng.normal(0.0, 1e-3, problem.n))
    solver.add_obstacle(sphere, from_slice=seen)
    solver.replan()
    r = solver.replans[-1]
    assert r.path == "rest" and r.collision_free and not r.constraints_met  # the flag reports the rows
    Q = _finish(solver, rng)
    end = solver.checked_problem()
    assert min_clearance(end, Q) > 0.0
    off = constraint_violations(end, Q)
    assert {v.slice for v in off} == {68} and max(v.sigmas for v in off) < 6.0
    assert np.all(Q <= problem.kin.upper) and np.all(Q >= problem.kin.lower)
