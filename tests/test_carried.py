"""The carried object in the planner's collision model (dbnimit.inference.carried): its covering spheres against the
box they cover, the tool spheres' Jacobians against central differences, a carried box that would hit a sphere seen by
the obstacle rows and the collision check only while it is held, and the gripper's open / closed spheres by slice."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from dbnimit import robots
from dbnimit.factors.obstacle import clearance
from dbnimit.inference.carried import CELL_HALF, CarriedBody, covering_spheres, with_carried
from dbnimit.inference.judge import sweep
from dbnimit.inference.kinematics import ChainKinematics
from dbnimit.inference.problem import make_problem
from dbnimit.inference.settings import InferenceSettings
from dbnimit.scene import Sphere

ZORA = ChainKinematics(robots.load("zora"))
L = 12
GRASP = np.r_[np.zeros(4), np.ones(5), np.zeros(3)]     # held at slices 4 … 8
Q0 = np.array([0.0, 0.6, 0.0, 1.2, 0.0, 0.0])
BOX = CarriedBody("object", ((np.zeros(3), np.array([0.02, 0.02, 0.04])),))


def test_covering_spheres_cover_the_box_and_reach_little_beyond_it():
    half = np.array([0.025, 0.02, 0.1])
    centres, radii = covering_spheres([(np.array([0.1, 0.0, 0.0]), half)])
    rng = np.random.default_rng(0)
    inside = rng.uniform(-half, half, size=(4000, 3)) + [0.1, 0.0, 0.0]
    covered = (np.linalg.norm(inside[:, None] - centres[None], axis=-1) <= radii[None] + 1e-12).any(axis=1)
    assert covered.all()
    # the farthest a sphere surface gets from the box: brute force over points on each sphere
    directions = rng.normal(size=(400, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    surface = (centres[:, None] + radii[:, None, None] * directions[None]).reshape(-1, 3) - [0.1, 0.0, 0.0]
    outside = np.linalg.norm(np.maximum(np.abs(surface) - half, 0.0), axis=1).max()
    cells = np.ceil(half / CELL_HALF)
    step = half / cells                                  # 12.5 / 10 / 12.5 mm half sides
    assert 0.0 < outside <= np.linalg.norm(step) - step.min() + 1e-9 < 0.011


def _carrying() -> ChainKinematics:
    local, radii = covering_spheres(BOX.boxes)
    return ZORA.with_tool_spheres(local + [0.0, 0.0, 0.05], radii)


def test_tool_sphere_jacobians_match_central_differences_on_both_paths():
    kin = _carrying()
    S = ZORA.robot_spheres
    q = Q0 + [0.2, -0.1, 0.3, 0.1, -0.4, 0.5]
    state = kin.evaluate(q[None], spheres=True)
    spheres = np.arange(S, len(kin.sphere_radii))
    analytic = state.sphere_jacobians(np.zeros(len(spheres), int), spheres)
    centres, dense = kin.spheres(q[None])
    assert_allclose(centres, state.centers, atol=1e-12)
    numeric = np.zeros_like(analytic)
    h = 1e-6
    for j in range(kin.n):
        dq = np.zeros(kin.n)
        dq[j] = h
        numeric[:, :, j] = (kin.centers((q + dq)[None])[0, spheres] - kin.centers((q - dq)[None])[0, spheres]) / (2 * h)
    assert_allclose(analytic, numeric, atol=1e-7)
    assert_allclose(dense[0, spheres], numeric, atol=1e-7)
    assert_array_equal(kin.sphere_joint_counts[S:], kin.n)


def _problem(obstacle_at: np.ndarray, carried: bool = True):
    tip = ZORA.evaluate(Q0[None]).p[0]
    R = ZORA.evaluate(Q0[None]).R[0]
    obj = tip + R @ [0.0, 0.0, 0.05]      # the box 5 cm along the tool axis, where the tool holds it
    # the box's frame turned as the tool is (its long axis along the tool's), and a pose relation: the tool's
    # orientation relative to it is taught (the identity)
    relations = [{"object": "object", "dims": "pose", "mean": np.tile(np.r_[tip - obj, 0, 0, 0], (L, 1)),
                  "var": np.full((L, 6), 1e-6), "obj_p": obj, "obj_R": R, "rot_mean": np.tile([0, 0, 0, 1.0], (L, 1))}]
    settings = InferenceSettings(obstacle_margin=0.02)
    problem = make_problem(ZORA, np.linspace(0, 3, L), relations=relations,
                           obstacles=[Sphere(center=obstacle_at, radius=0.03)], settings=settings, grasp=GRASP)
    return with_carried(problem, BOX) if carried else problem, obj


def test_a_carried_box_that_would_hit_a_sphere_is_seen_only_while_held():
    _, obj = _problem(np.array([5.0, 5.0, 5.0]))
    R = ZORA.evaluate(Q0[None]).R[0]
    # a sphere just below the box's far end: clear of every robot sphere, inside the box's cover
    at = obj + R @ [0.0, 0.0, 0.06]
    plain, _ = _problem(at, carried=False)
    assert clearance(plain, ZORA.centers(Q0[None])).min() > 0.0
    problem, _ = _problem(at)
    assert problem.carried == ("object", 4, len(covering_spheres(BOX.boxes)[1]))
    Q = np.tile(Q0, (L, 1))
    d = clearance(problem, problem.kin.centers(Q), idx=np.arange(L)).min(axis=(1, 2))
    assert np.all(d[4:9] < 0.0) and np.all(d[:4] > 0.0) and np.all(d[9:] > 0.0)
    # the obstacle rows act at the held slices only, and the collision check fails the plan
    groups = problem.groups()
    r, _ = problem.slice_residuals(Q)
    rows = r[:, groups["obstacle:obstacle0"]]
    assert np.all(rows[4:9].max(axis=1) > 1.0) and not rows[:4].any() and not rows[9:].any()
    assert sweep(problem, Q).min_clearance < 0.0
    assert sweep(plain, Q).min_clearance > 0.0


def test_the_gripper_spheres_act_by_the_grasp_and_tail_keeps_them():
    panda = ChainKinematics(robots.load("panda"))
    spheres = panda.chain.collision_spheres
    if all(s == "any" for s in spheres.states):
        pytest.fail("panda's sphere table lost its gripper states")
    tip = panda.evaluate(np.zeros((1, panda.n))).p[0]
    relations = [{"object": "object", "mean": np.zeros((L, 3)), "var": np.full((L, 3), 1e-6), "obj_p": tip}]
    problem = with_carried(make_problem(panda, np.linspace(0, 3, L), relations=relations, grasp=GRASP), None)
    active = problem.sphere_active
    assert active.shape == (L, len(spheres))
    assert_array_equal(active[0], spheres.in_state("open"))
    assert_array_equal(active[5], spheres.in_state("closed"))
    assert (active[0] != active[5]).any()
    assert_array_equal(problem.tail(6, np.zeros(panda.n)).sphere_active, active[6:])
