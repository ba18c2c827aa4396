"""Sampled seeds (dbnimit.inference.sampling): OMPL's RRT-Connect around what traps the straight seed."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from dbnimit.inference.batch import BatchSolver
from dbnimit.inference.constraints import plan_batch, solve_constrained
from dbnimit.inference.judge import collision_free, constraints_met, sweep
from dbnimit.inference.kinematics import PointKinematics
from dbnimit.inference.problem import ObstacleData, make_problem
from dbnimit.inference.sampling import CollisionModel, colliding_windows, plan_motion, sampled_seed
from dbnimit.inference.seeds import fused_seed, homotopy_seeds
from dbnimit.inference.settings import InferenceSettings
from dbnimit.inference.testing import straight_skill_problem


def _box(center, half, label: str) -> ObstacleData:
    D = len(center)
    return ObstacleData("box", np.array(center, float), half_extents=np.array(half, float), R=np.eye(D), label=label)


def _home_to_goal(D: int, obstacles: list[ObstacleData], L: int = 50) -> object:
    """A point (radius 1–2 cm) asked to be at the origin for the first 5 slices and at x = 1 for the last 5."""
    kin = PointKinematics(D, radius=0.02 if D == 3 else 0.01)
    k = np.arange(L)[:, None]
    goal = dict(object="goal", mean=np.zeros((L, D)), var=np.where(k >= L - 5, 1e-4, np.inf) * np.ones(D),
                obj_p=np.eye(D)[0])
    home = dict(object="home", mean=np.zeros((L, D)), var=np.where(k < 5, 1e-4, np.inf) * np.ones(D),
                obj_p=np.zeros(D))
    return make_problem(kin, np.linspace(0, 3, L), [goal, home], obstacles=obstacles, start_q=np.zeros(D),
                        settings=InferenceSettings(velocity_sigma=0.5))


def _u_shape() -> object:
    """2-D: the straight path runs into a U open towards the start (the goal lies behind its back wall)."""
    return _home_to_goal(2, [_box([0.6, 0.0], [0.15, 0.25], "back"), _box([0.45, 0.22], [0.15, 0.03], "top"),
                             _box([0.45, -0.22], [0.15, 0.03], "bottom")], L=60)


def _shelf() -> object:
    """3-D: a shelf cell (back, sides, a board above and one below) open towards the start; the goal behind it."""
    return _home_to_goal(3, [_box([0.75, 0, 0], [0.03, 0.3, 0.3], "back"),
                             _box([0.5, 0.28, 0], [0.25, 0.02, 0.3], "left"),
                             _box([0.5, -0.28, 0], [0.25, 0.02, 0.3], "right"),
                             _box([0.5, 0, 0.28], [0.25, 0.3, 0.02], "top"),
                             _box([0.5, 0, -0.28], [0.25, 0.3, 0.02], "bottom")])


def _trapped_then_cleared(problem) -> None:
    """The constraint strategy from the straight seed ends in a collision or misses the goal; the sampled seed is
    itself clear along the whole sweep (the judge's own adaptive check), and the plan from it is clear and meets the
    constraints."""
    straight = fused_seed(problem)
    assert not collision_free(problem, straight)
    trapped = solve_constrained(problem, BatchSolver(), straight)
    assert not (trapped.collision_free and constraints_met(problem, trapped.q))
    seeds = homotopy_seeds(problem)
    assert len(seeds) == 1 and collision_free(problem, seeds[0])
    assert_allclose(seeds[0][0], problem.start_q)
    best = plan_batch(problem, BatchSolver())
    assert best.seeds == 2 and collision_free(problem, best.q) and constraints_met(problem, best.q)


def test_sampled_seed_clears_a_u_shape_that_traps_the_straight_seed():
    _trapped_then_cleared(_u_shape())


def test_sampled_seed_clears_a_shelf_that_traps_the_straight_seed():
    _trapped_then_cleared(_shelf())


def test_sampled_seed_goes_around_a_wall_in_an_arms_joint_space_and_keeps_the_clear_slices():
    """A 4-joint arm whose straight seed swings through a wall between pick and place: the seed from the sampler is
    clear by the judge's sweep, and only the window around the collision changed."""
    free = straight_skill_problem(L=30)
    straight = fused_seed(free)
    problem = free.with_obstacle(_box([0.42, 0.0, 0.33], [0.08, 0.01, 0.06], "wall"))
    assert not collision_free(problem, straight)
    windows = colliding_windows(problem, straight, CollisionModel(problem, required=problem.settings.obstacle_margin))
    found = sampled_seed(problem, straight, seed=0)
    assert found is not None and len(windows) == 1
    seed, paths = found
    assert all(p.found and p.states > 0 for p in paths)
    assert collision_free(problem, seed) and sweep(problem, seed).min_clearance > problem.settings.hard_clearance
    (a, b), = windows
    outside = np.r_[0:a + 1, b:problem.L]
    assert_allclose(seed[outside], straight[outside], atol=1e-12)
    assert np.max(np.abs(seed[a + 1:b] - straight[a + 1:b])) > 0.05


def test_motion_checks_at_a_fine_resolution_catch_a_thin_wall_a_coarse_one_steps_over():
    """A 4 mm wall across a 1 m motion of a point: checked every 0.01 the motion is invalid, every 0.05 the samples
    fall on both sides of it and it passes (why the default resolution is 0.01)."""
    problem = _home_to_goal(2, [_box([0.525, 0.0], [0.002, 0.3], "thin")])
    a, b = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    fine, coarse = CollisionModel(problem, required=0.0), CollisionModel(problem, required=0.0, resolution=0.05)
    assert fine.resolution == problem.settings.sampling_resolution == 0.01
    assert not fine.motion_valid(a, b)
    assert coarse.motion_valid(a, b)
    path = plan_motion(problem, a, b, seed=3, model=fine)
    assert path.found
    tau = np.linspace(0, 1, 200)[:, None]
    dense = np.concatenate([(1 - tau) * p + tau * q for p, q in zip(path.waypoints[:-1], path.waypoints[1:])])
    assert np.all(fine.clearances(dense) >= 0.0)  # the path itself, sampled far finer, clears the wall


def test_the_same_planner_seed_gives_the_same_path():
    problem = _u_shape()
    straight = fused_seed(problem)
    first, second = sampled_seed(problem, straight, seed=7), sampled_seed(problem, straight, seed=7)
    assert_allclose(first[0], second[0], atol=0.0)


def test_no_sampled_seed_where_the_straight_seed_is_clear():
    free = straight_skill_problem(L=20)
    far = free.with_obstacle(_box([-0.6, 0.0, 0.2], [0.05, 0.05, 0.05], "far"))
    assert collision_free(far, fused_seed(far))
    assert sampled_seed(far, fused_seed(far)) is None and homotopy_seeds(free) == []
