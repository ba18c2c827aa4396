"""iSAM2 execution of an optimal plan stays at it: the guard against Gauss–Newton relinearization
climbing away from an optimum of the hinge-obstacle cost (U-shape scene, where it diverged)."""

from __future__ import annotations

import numpy as np
import pytest

from dbnimit import scenes
from dbnimit.inference.adapter import from_skill
from dbnimit.inference.batch import BatchSolver
from dbnimit.inference.gtsam_graph import trajectory_from_values
from dbnimit.inference.incremental import IncrementalSolver
from dbnimit.inference.nll import nll
from dbnimit.inference.reproduce_support import collision_free, constraints_met, multi_start
from dbnimit.scene import Sphere


@pytest.fixture(scope="module")
def ushape():
    show = scenes.u_shape_scene(steps=100)
    problem = from_skill(show.learn(), show.scene)
    plan = multi_start(problem, BatchSolver()).q  # the batch optimum (U-shape: clear without continuation)
    return problem, plan


def _execute(problem, plan, steps: int, guard: bool, anchor_sigma: float = 0.0) -> IncrementalSolver:
    """Execute ``steps`` slices of ``plan``; anchors off by default (the guard alone is under test)."""
    solver = IncrementalSolver(problem, plan=plan, anchor_sigma=anchor_sigma)
    if not guard:
        solver.step_tolerance = np.inf
    for _ in range(steps):
        solver.step()
    return solver


def test_unguarded_gauss_newton_climbs_away_from_the_ushape_optimum_and_the_guard_stops_it(ushape):
    problem, plan = ushape
    start = nll(problem, plan)
    loose = _execute(problem, plan, 12, guard=False)
    assert nll(loose.current_problem(), loose.estimate()) > 10 * start  # the failure being guarded against
    guarded = _execute(problem, plan, 12, guard=True)
    assert guarded.rejected_steps >= 1 and guarded.frozen
    # within 1e-4 relative of the batch optimum (measured: +2e-5; the batch LM stops at a 1e-3 nat gain, so the
    # plan is not exactly stationary and the unguarded linear steps move it by that much)
    np.testing.assert_array_less(nll(guarded.current_problem(), guarded.estimate()), start * (1 + 1e-4))


def test_executing_the_whole_ushape_plan_ends_at_it(ushape):
    problem, plan = ushape
    solver = IncrementalSolver(problem, plan=plan)
    Q = solver.run()
    held = solver.current_problem()
    assert nll(held, Q) <= nll(problem, plan) + 1e-6
    assert collision_free(held, Q) and constraints_met(held, Q)
    np.testing.assert_allclose(Q, plan, atol=0.05)
    assert not solver.check().fell_back


def test_undo_rebuilds_the_same_plan_and_keeps_the_holds():
    show = scenes.column_scene(steps=30)
    problem = from_skill(show.learn(), show.scene)
    solver = IncrementalSolver(problem)
    for _ in range(5):
        solver.step()
    new = Sphere(center=0.5 * (scenes.PICK + scenes.PLACE) + [0.0, -0.08, scenes.TRANSPORT_HEIGHT], radius=0.04)
    planned = solver.estimate()
    affected = solver.add_obstacle(new, from_slice=solver.time)
    # the factor swap waits for the next update (replan's adoption, or a step): the plan stands meanwhile
    assert affected and solver.unswapped == set(affected)
    np.testing.assert_array_equal(solver.estimate(), planned)
    solver._flush_swaps()  # what step() does first: the changed slices are now held at their plan
    assert solver.book.held and not solver.unswapped
    np.testing.assert_allclose(solver.estimate(), planned, atol=1e-5)
    held = {t: q.copy() for t, q in solver.book.hold_at.items()}
    before = solver.estimate()
    theta = trajectory_from_values(solver.isam.getLinearizationPoint(), problem.L)
    frozen, rejected = set(solver.frozen), solver.rejected_steps
    assert problem.L - 1 in held and 0 not in held
    solver._undo(theta, {0, problem.L - 1})
    # held slices are not frozen: they must be relinearized at their hold
    assert solver.frozen == frozen | {0} and solver.rejected_steps == rejected + 1
    assert sorted(solver.book.held) == sorted(held)
    for t, q in held.items():
        np.testing.assert_allclose(solver.planned(t), q, atol=1e-5)
    np.testing.assert_allclose(solver.estimate(), before, atol=1e-4)
