"""The cheap paths for the table (issue 21): a support's broad phase from its top face against brute force, the grid and
the direct broad phase giving the same pairs, the active set's band rows without curvature giving the same model, and
round 0 of the constraint strategy stopping the same way without the hard values when the plan is far from everything."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from dbnimit import geometry
from dbnimit.factors.obstacle import hinge_rows
from dbnimit.geometry import ObstacleArrays, near_pairs, pair_distances
from dbnimit.inference import constraints, judge
from dbnimit.inference.active_set import hinge_model, widened
from dbnimit.inference.obstacles import make_obstacle
from dbnimit.inference.problem import SliceContext
from dbnimit.inference.testing import straight_skill_problem
from dbnimit.scene import Box, Capsule, Cylinder, Sphere


def _table(top: float = 0.1) -> SimpleNamespace:
    """A turned table-like support box (top face at ``top`` along its own +z)."""
    R = np.array([[np.cos(0.3), -np.sin(0.3), 0.0], [np.sin(0.3), np.cos(0.3), 0.0], [0.0, 0.0, 1.0]])
    return SimpleNamespace(kind="box", center=np.array([0.3, 0.0, top - 0.3]), half_extents=np.array([0.5, 0.4, 0.3]),
                           R=R, support=True, label="table")


def _scene(count: int) -> list:
    rng = np.random.default_rng(3)
    kinds = [lambda c: Sphere(center=c, radius=0.04), lambda c: Box(center=c, half_extents=[0.03, 0.05, 0.02]),
             lambda c: Cylinder(center=c, radius=0.03, half_length=0.05), lambda c: Capsule(center=c, radius=0.02,
                                                                                           half_length=0.04)]
    return [_table()] + [kinds[j % 4](rng.uniform([0.0, -0.3, 0.1], [0.6, 0.3, 0.5])) for j in range(count)]


@pytest.mark.parametrize("others", [1, 2, 6])
def test_the_broad_phase_keeps_every_near_pair_and_tests_a_support_by_its_top_face(others):
    obstacles = _scene(others)
    arrays = ObstacleArrays(obstacles)
    rng = np.random.default_rng(others)
    points = rng.uniform([-0.3, -0.6, -0.1], [0.9, 0.6, 0.7], (4000, 3))
    w = rng.uniform(0.01, 0.08, len(points))
    i, o = near_pairs(arrays, points, w)
    # point-major, by obstacle within a point, no pair twice
    assert np.all(np.diff(i * len(obstacles) + o) > 0)
    found = set(zip(i.tolist(), o.tolist()))
    # brute force: every pair closer than w is among them
    every_i, every_o = np.repeat(np.arange(len(points)), len(obstacles)), np.tile(np.arange(len(obstacles)), len(points))
    sd = pair_distances(arrays, points[every_i], every_o, gradient=False)[0]
    near = sd < w[every_i]
    assert near.sum() > 20
    assert {(a, b) for a, b in zip(every_i[near].tolist(), every_o[near].tolist())} <= found
    # the support's pairs are exactly the points less than w above its top face (its bounding sphere holds them all)
    table = obstacles[0]
    height = (points - table.center) @ table.R[:, 2] - table.half_extents[2]
    assert {a for a, b in found if b == 0} == set(np.flatnonzero(height < w).tolist())


def test_the_grid_and_the_direct_broad_phase_give_the_same_pairs(monkeypatch):
    obstacles = _scene(5)
    points = np.random.default_rng(0).uniform([-0.3, -0.6, -0.1], [0.9, 0.6, 0.7], (3000, 3))
    grid = near_pairs(ObstacleArrays(obstacles), points, 0.05)
    monkeypatch.setattr(geometry, "DIRECT_OBSTACLES", 100)
    direct = near_pairs(ObstacleArrays(obstacles), points, 0.05)
    assert len(grid[0]) > 50
    np.testing.assert_array_equal(grid[0], direct[0])
    np.testing.assert_array_equal(grid[1], direct[1])


def _column_problem(margin: float = 0.05):
    """The straight skill with a sphere on its way and a support below it (the table)."""
    base = straight_skill_problem(L=16)
    Q = np.tile(base.start_q if getattr(base, "start_q", None) is not None else np.array([0.0, 0.3, 0.6, 0.0]),
                (base.L, 1)) + np.linspace(0.0, 0.4, base.L)[:, None]
    centers = base.kin.centers(Q)
    sphere = Sphere(center=centers[8, -1] + np.array([0.0, 0.0, 0.06]), radius=0.03)
    low = float((centers[..., 2] - base.kin.sphere_radii).min())
    table = Box(center=[0.3, 0.0, low - 0.03 - 0.3], half_extents=[1.0, 1.0, 0.3])
    obstacles = [make_obstacle(sphere, 3, "sphere"), replace(make_obstacle(table, 3, "table"), support=True)]
    settings = base.settings.with_(obstacle_margin=margin)
    return straight_skill_problem(L=16, obstacles=obstacles, settings=settings), Q


def test_band_rows_carry_no_curvature_and_the_rest_is_unchanged():
    problem, Q = _column_problem()
    ctx = SliceContext(Q=Q, idx=np.arange(len(Q)), kin=problem.kin.evaluate(Q, spheres=True), sparse=True)
    radii, eps, band = problem.kin.sphere_radii, 0.07, 0.02
    r0, J0 = hinge_rows(ctx, problem.obstacles, radii, eps, 0.01)
    r1, J1 = hinge_rows(ctx, problem.obstacles, radii, eps, 0.01, band=band)
    np.testing.assert_array_equal(r0, r1)
    np.testing.assert_array_equal(J0.slots, J1.slots)
    np.testing.assert_array_equal(J0.rows, J1.rows)
    np.testing.assert_allclose(J0.values, J1.values, rtol=0, atol=1e-14)
    inner = r0[J0.slots, J0.rows] * 0.01 > band    # ε − d > band: inside the true margin
    assert inner.any() and (~inner).any()
    np.testing.assert_allclose(J1.curvature[inner], J0.curvature[inner], rtol=0, atol=1e-12)
    assert np.all(J1.curvature[~inner] == 0.0) and np.any(J0.curvature[~inner] != 0.0)


def test_the_active_set_model_is_the_same_without_the_band_rows_curvature(monkeypatch):
    from dbnimit.factors import interpolated_obstacle, obstacle

    problem, Q = _column_problem()
    band = 0.02
    fast = hinge_model(widened(problem, band), Q)
    for module in (obstacle, interpolated_obstacle):    # the widened rows with their curvature, as before
        monkeypatch.setattr(module, "curvature_band", lambda problem: 0.0)
    slow = hinge_model(widened(problem, band), Q)
    assert len(fast.sk) > len(np.flatnonzero(fast.sa > 0)) > 0    # rows in the band beyond the active ones
    assert fast.cost == pytest.approx(slow.cost, rel=1e-12)
    np.testing.assert_allclose(fast.lin.g, slow.lin.g, rtol=0, atol=1e-9 * np.abs(slow.lin.g).max())
    np.testing.assert_allclose(fast.lin.D, slow.lin.D, rtol=0, atol=1e-9 * np.abs(slow.lin.D).max())
    np.testing.assert_allclose(fast.sa, slow.sa, rtol=0, atol=1e-12)


def test_round_zero_far_from_everything_stops_as_the_hard_values_would(monkeypatch):
    problem, Q = _column_problem()
    far = straight_skill_problem(L=16, obstacles=[problem.obstacles[1]], settings=problem.settings)   # the table only
    calls = []
    original = constraints.hard_values
    monkeypatch.setattr(constraints, "hard_values", lambda p, q: calls.append(1) or original(p, q))
    from dbnimit.inference.engines import solver_for

    res = constraints.solve_constrained(far, solver_for(far.settings), Q)
    assert res.rounds == 0 and res.collision_free and not calls
    # the hard values agree: no constraint is violated by half the hard clearance
    c_slices, c_intervals = original(far, res.q)
    assert min(c_slices.min(), c_intervals.min()) > -0.5 * far.settings.hard_clearance
    # a plan through the sphere is not far from it: the hard values decide as before
    assert judge.min_clearance(problem, Q) < 0 and not constraints._clear_by_far(problem, Q)
