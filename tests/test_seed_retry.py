"""The second start of the batch plan (dbnimit/inference/constraints.py ``plan_batch`` with ``retry_unmet``): a plan
that misses its constraints is solved again from the MAP without the obstacles (seeds.free_map_seed), and the better
plan is kept."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

import dbnimit as dbn
from dbnimit.inference.batch import BatchSolver
from dbnimit.inference.constraints import _key, plan_batch, solve_constrained
from dbnimit.inference.engines import solver_for
from dbnimit.inference.judge import constraints_met
from dbnimit.inference.seeds import free_map_seed, fused_seed, unobstructed
from dbnimit.inference.settings import InferenceSettings
from dbnimit.inference.testing import straight_skill_problem

SPHERE = dbn.Sphere(center=[0.42, 0.0, 0.36], radius=0.06)


def _problem(**settings):
    return straight_skill_problem(L=16, obstacles=[SPHERE], settings=InferenceSettings(**settings))


def test_free_map_seed_is_the_map_without_the_obstacles():
    problem = _problem()
    Q, iterations = free_map_seed(problem, solver_for(problem.settings))
    free = straight_skill_problem(L=16, settings=problem.settings)   # built without the sphere, not by unobstructed
    ref = BatchSolver(free.settings).solve(free, fused_seed(free))
    assert iterations == ref.iterations
    assert_allclose(Q[1:], ref.q[1:], atol=1e-12)
    assert_allclose(Q[0], problem.start_q)   # pinned to the measured start, as every seed
    assert np.max(np.abs(ref.q[0] - problem.start_q)) < 1e-4
    assert not unobstructed(problem).obstacles
    assert free_map_seed(free, solver_for(free.settings)) is None   # nothing to take away


def test_a_plan_that_meets_its_constraints_takes_one_start():
    problem = _problem()
    res = plan_batch(problem)
    assert res.collision_free and constraints_met(problem, res.q)
    assert res.seeds == 1
    off = plan_batch(_problem(retry_unmet=False))
    assert off.iterations == res.iterations and off.nll == res.nll


def test_a_plan_that_misses_its_constraints_keeps_the_better_of_two_starts(monkeypatch):
    """With a success test no plan passes (``success_sigmas`` 0, every miss retried), the first plan misses its
    constraints: the second start is solved and the plan kept is the better of the two solves made here independently
    (collision-free first, then NLL); without ``retry_unmet`` only the first."""
    import dbnimit.inference.constraints as constraints

    monkeypatch.setattr(constraints, "RETRY_SIGMAS", 0.0)
    problem = _problem(success_sigmas=0.0)
    solver = solver_for(problem.settings)
    first = solve_constrained(problem, solver, fused_seed(problem))
    assert not constraints_met(problem, first.q)
    seed, free_its = free_map_seed(problem, solver)
    second = solve_constrained(problem, solver, seed)
    best = min((first, second), key=_key)
    res = plan_batch(problem, solver)
    assert res.seeds == 2
    assert res.iterations == first.iterations + free_its + second.iterations
    assert res.nll == pytest.approx(best.nll, rel=1e-12)
    assert_allclose(res.q, best.q)
    off = plan_batch(_problem(success_sigmas=0.0, retry_unmet=False))
    assert off.seeds == 1 and off.nll == pytest.approx(first.nll, rel=1e-12)


def test_small_misses_are_not_retried():
    """The toy plan misses its rows by less than a σ (unmet at ``success_sigmas`` 0): below RETRY_SIGMAS, one start."""
    from dbnimit.inference.judge import worst_violation

    problem = _problem(success_sigmas=0.0)
    res = plan_batch(problem)
    assert not constraints_met(problem, res.q) and worst_violation(problem, res.q) < 10.0
    assert res.seeds == 1


def test_a_scene_of_supports_only_is_not_checked(monkeypatch):
    """Only the table: no second start is possible (free_map_seed has nothing to take away), so the verdict's test is
    not run either (it cost as much as a 5-step free whiteboard solve)."""
    from dataclasses import replace

    import dbnimit.inference.constraints as constraints
    from dbnimit.inference.obstacles import make_obstacle

    table = replace(make_obstacle(dbn.Box(center=[0.4, 0.0, 0.22], half_extents=[0.3, 0.4, 0.02]), 3, "table"),
                    support=True)
    problem = straight_skill_problem(L=16, settings=InferenceSettings(success_sigmas=0.0)).with_obstacles([table])
    monkeypatch.setattr(constraints, "RETRY_SIGMAS", 0.0)
    monkeypatch.setattr(constraints, "_retry_wanted", lambda *a: pytest.fail("checked a scene of supports only"))
    assert plan_batch(problem).seeds == 1
