"""Tests of the thesis's reproduction baselines: greedy (§5.4.1–5.4.2) and A* (§5.4.3)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from dbnimit.baselines import astar, greedy
from dbnimit.baselines.geometry import ObstacleSet
from dbnimit.baselines.kinematics import PointEffector
from dbnimit.scene import Box, Scene, Sphere


def straight_skill(start, goal, L=40, sigma=0.02, duration=10.0):
    """A stand-in skill: one world-frame relation to ``target`` moving the effector start → goal."""
    t = np.linspace(0.0, 1.0, L)
    s = np.clip(1.2 * t, 0.0, 1.0)[:, None]
    path = np.asarray(start, float) + s * (np.asarray(goal, float) - np.asarray(start, float))
    rel = SimpleNamespace(object="target", reference="initial", frame="world", dims="position",
                          mean=path - np.asarray(goal, float), var=np.full((L, 3), sigma**2))
    return SimpleNamespace(time=t, duration=duration, relations=[rel], joints=None)


def u_boxes():
    """A U open towards −x around the x axis, its back wall at x = 0.7."""
    return [Box(center=[0.7, 0, 0], half_extents=[0.02, 0.15, 0.15]),
            Box(center=[0.55, 0.15, 0], half_extents=[0.15, 0.02, 0.15]),
            Box(center=[0.55, -0.15, 0], half_extents=[0.15, 0.02, 0.15])]


def test_task_to_joint_and_fusion_match_the_hand_computed_product():
    rng = np.random.default_rng(3)
    n, lam, eps = 6, 0.05, 1.0
    J = rng.normal(size=(3, n))
    dx1, dx2 = rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.05
    S1, S2 = np.diag([1e-4, 4e-4, 9e-4]), np.diag([2e-4, 2e-4, 1e-3])
    A = J.T @ np.linalg.inv(J @ J.T + lam**2 * np.eye(3))
    dq1, dq2 = A @ dx1, A @ dx2
    W1, W2 = np.linalg.pinv(A @ S1 @ A.T), np.linalg.pinv(A @ S2 @ A.T)
    joint_mu, joint_var = rng.normal(size=n) * 0.1, np.full(n, 0.05)
    W3 = np.diag(1 / joint_var)
    total = W1 + W2 + W3 + np.eye(n) / eps
    expected = np.linalg.solve(total, W1 @ dq1 + W2 @ dq2 + W3 @ joint_mu)

    dq, W = greedy.task_to_joint(np.stack([J, J]), np.stack([dx1, dx2]),
                                 np.stack([np.linalg.inv(S1), np.linalg.inv(S2)]), lam)
    assert_allclose(dq, np.stack([dq1, dq2]), atol=1e-12)
    assert_allclose(W, np.stack([W1, W2]), rtol=1e-6, atol=1e-6 * np.abs(W1).max())
    fused, cov = greedy.fuse_joint_gaussians(np.vstack([dq, joint_mu]), np.concatenate([W, W3[None]]), eps)
    assert_allclose(fused, expected, rtol=1e-8, atol=1e-12)
    assert_allclose(cov, np.linalg.inv(total), rtol=1e-8, atol=1e-14)


def test_one_greedy_step_on_a_point_is_the_product_of_the_two_targets():
    chain = PointEffector()
    q = np.zeros(3)
    targets = SimpleNamespace(mean=np.array([[[0.1, 0, 0], [0.0, 0.3, 0]]]),
                              precision=np.array([[np.eye(3) / 1e-4, np.eye(3) / 4e-4]]),
                              joint_mean=None, joint_precision=None)
    settings = greedy.GreedySettings(damping=1e-6, stay_variance=1e6)
    dq, _ = greedy.greedy_step(chain, q, targets, 0, ObstacleSet(), settings)
    # product of N(0.1, 1e-4) and N(0, 4e-4) in x, N(0, 1e-4) and N(0.3, 4e-4) in y
    assert_allclose(dq, [0.08, 0.06, 0.0], atol=1e-6)


def test_potential_field_pushes_away_with_the_documented_variance():
    settings = greedy.GreedySettings(obstacle_alpha=300.0, obstacle_sigma=0.005, obstacle_step=0.02,
                                     obstacle_margin=0.02, obstacle_influence=0.25)
    obstacles = ObstacleSet([Sphere(center=[0.0, 0.0, 0.0], radius=0.1)])
    centers = np.array([[0.2, 0.0, 0.0], [0.0, 0.13, 0.0], [2.0, 0.0, 0.0]])
    radii = np.array([0.02, 0.02, 0.02])
    active, dx, P = greedy.obstacle_displacements(centers, radii, obstacles, settings)
    np.testing.assert_array_equal(active, [0, 1])  # the far sphere has no influence
    assert_allclose(dx, [[0.02, 0, 0], [0, 0.02, 0]], atol=1e-12)  # away from the obstacle
    d = np.array([0.2 - 0.1 - 0.02, 0.13 - 0.1 - 0.02]) - 0.02  # clearance beyond the margin
    var = 0.005**2 * np.exp(300.0 * d * np.abs(d))
    assert_allclose(P, np.eye(3)[None] / var[:, None, None], rtol=1e-12)
    assert P[1, 0, 0] > P[0, 0, 0]  # closer = more certain push


def test_greedy_tracks_the_skill_without_obstacles():
    skill = straight_skill([0, 0, 0], [1, 0, 0])
    res = greedy.plan(skill, Scene(objects={"target": [1, 0, 0]}, start_q=[0, 0, 0]), None)
    assert not res.stuck and not res.collision
    assert_allclose(res.effector[-1], [1, 0, 0], atol=1e-3)


def test_greedy_gets_stuck_in_the_u_shape():
    skill = straight_skill([0, 0, 0], [1, 0, 0])
    scene = Scene(objects={"target": [1, 0, 0]}, obstacles=u_boxes(), start_q=[0, 0, 0])
    res = greedy.plan(skill, scene, PointEffector(radius=0.03))
    assert res.stuck
    assert res.effector[-1, 0] < 0.7  # still in front of the U's back wall
    assert res.final_error > 0.25


def test_astar_goes_around_the_u_shape_without_collision():
    skill = straight_skill([0, 0, 0], [1, 0, 0], L=30)
    scene = Scene(objects={"target": [1, 0, 0]}, obstacles=u_boxes(), start_q=[0, 0, 0])
    chain = PointEffector(radius=0.03)
    settings = astar.AStarSettings(grid=9, spacing=0.05, max_joint_step=0.2, motion_sigma=0.05, reach=2)
    res = astar.plan(skill, scene, chain, settings)
    assert res.found
    assert res.min_clearance > 0.0
    assert_allclose(res.effector[-1], [1, 0, 0], atol=0.03)
    assert res.q.shape == (30, 3)


def small_lattice(obstacles=()):
    skill = straight_skill([0, 0, 0], [0.3, 0, 0], L=5, sigma=0.05)
    first = skill.relations[0]  # a second, conflicting relation: the product leaves a residual
    skill.relations.append(SimpleNamespace(**{**vars(first), "mean": first.mean + [0.0, 0.03, 0.0]}))
    scene = Scene(objects={"target": [0.3, 0, 0]}, obstacles=list(obstacles), start_q=[0, 0, 0])
    settings = astar.AStarSettings(grid=3, spacing=0.04, max_joint_step=0.2, motion_sigma=0.1)
    return astar.build_lattice(skill, scene, PointEffector(radius=0.01), settings)


def exact_cost_to_go(lattice):
    """Backward dynamic programming over every node of a small lattice (the true remaining cost)."""
    cost = {astar.GOAL: 0.0}
    for ell in reversed(range(lattice.n_layers)):
        size = 1 if ell == 0 else len(lattice.offsets)
        for j in range(size):
            succ = lattice.successors((ell, j))
            cost[(ell, j)] = min((w["weight"] + cost[v] for v, w in succ.items()), default=np.inf)
    return cost


def test_astar_heuristic_is_admissible_and_the_path_is_optimal():
    lattice = small_lattice([Sphere(center=[0.15, 0.0, 0.0], radius=0.02)])
    truth = exact_cost_to_go(lattice)
    finite = [node for node, c in truth.items() if np.isfinite(c)]
    assert len(finite) > 50
    for node in finite:
        assert lattice.heuristic(node) <= truth[node] + 1e-9
    assert max(lattice.heuristic(n) for n in finite) > 0  # not the trivial heuristic
    fresh = small_lattice([Sphere(center=[0.15, 0.0, 0.0], radius=0.02)])
    import networkx as nx

    path = nx.astar_path(astar.LazyLatticeGraph(fresh), (0, 0), astar.GOAL, heuristic=fresh.heuristic)
    length = sum(fresh.successors(u)[v]["weight"] for u, v in zip(path[:-1], path[1:]))
    assert_allclose(length, truth[(0, 0)], rtol=1e-9)


def test_lazy_lattice_materialises_only_what_astar_expands():
    skill = straight_skill([0, 0, 0], [1, 0, 0], L=30)
    scene = Scene(objects={"target": [1, 0, 0]}, start_q=[0, 0, 0])
    settings = astar.AStarSettings(grid=5, spacing=0.05)
    lattice = astar.build_lattice(skill, scene, PointEffector(), settings)
    assert lattice.layers_built == 0 and lattice.expanded == 0
    graph = astar.LazyLatticeGraph(lattice)
    path = __import__("networkx").astar_path(graph, (0, 0), astar.GOAL, heuristic=lattice.heuristic)
    assert len(path) == lattice.n_layers + 1
    total_nodes = 1 + (lattice.n_layers - 1) * len(lattice.offsets)
    # adjacency is generated once per expanded node, never for the whole lattice
    assert lattice.expanded < total_nodes / 4
    assert lattice.layers_built <= lattice.n_layers


def test_box_signed_distance_inside_and_outside():
    obstacles = ObstacleSet([Box(center=[1, 0, 0], half_extents=[0.1, 0.2, 0.3])])
    points = np.array([[1.3, 0, 0], [1.05, 0, 0], [1.0, 0.5, 0.5]])
    near = obstacles.closest(points)
    assert_allclose(near.distance, [0.2, -0.05, np.hypot(0.3, 0.2)], atol=1e-12)
    assert_allclose(near.direction[:2], [[1, 0, 0], [1, 0, 0]], atol=1e-12)
    assert_allclose(obstacles.distance(points), near.distance, atol=1e-12)


# --- the table (a scene's supports): the baselines keep the arm above it, the hand exempt at a grasp --------------

TABLE = Box(center=[0.6, 0.0, 0.975], half_extents=[0.3, 0.6, 0.025])   # its top at z = 1.0


def table_clearance(chain, q):
    """(L, S) clearance of every collision sphere from TABLE, from the box's own geometry (not the baselines')."""
    d = np.abs(np.asarray(chain.sphere_centers(q)) - TABLE.center) - TABLE.half_extents
    sd = np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(d.max(axis=-1), 0.0)
    return sd - np.asarray(chain.sphere_radii)


@pytest.fixture(scope="module")
def zora():
    from dbnimit import robots
    from dbnimit.bench._scenes import zora_start_q

    chain = robots.load("zora")
    q0 = zora_start_q()
    return chain, q0, np.asarray(chain.fk(q0))[:3, 3]


def reach_down(zora, goal_z, grasp_from=None, supports=(TABLE,)):
    """A 12-step skill from Zora's start down to (0.5, 0.05, goal_z), over the table; ``grasp_from``: the gripper
    closes there (a grasp of something standing on the table)."""
    chain, q0, start = zora
    goal = np.array([0.5, 0.05, goal_z])
    skill = straight_skill(start, goal, L=12)
    if grasp_from is not None:
        skill.grasp = (np.arange(12) >= grasp_from).astype(float)
    return skill, Scene(objects={"target": goal}, start_q=q0, supports=list(supports))


def test_greedy_and_astar_keep_the_arm_above_the_table(zora):
    chain = zora[0]
    skill, scene = reach_down(zora, 0.97)          # the learned path ends 3 cm below the table top
    g = greedy.plan(skill, scene, chain)
    a = astar.plan(skill, scene, chain, astar.AStarSettings(grid=5))
    assert table_clearance(chain, g.q).min() >= 0.0 and not g.collision
    assert a.found and table_clearance(chain, a.q).min() >= a.min_clearance - 1e-9 >= 0.01 - 1e-9   # A*'s margin
    blind, blind_scene = reach_down(zora, 0.97, supports=())   # without the table both go into it
    assert table_clearance(chain, greedy.plan(blind, blind_scene, chain).q).min() < -0.03
    assert table_clearance(chain, astar.plan(blind, blind_scene, chain, astar.AStarSettings(grid=5)).q).min() < -0.03


def test_the_hand_reaches_down_to_a_grasp_on_the_table(zora):
    from dbnimit.factors.obstacle import hand_spheres

    chain = zora[0]
    hand = hand_spheres(chain)
    skill, scene = reach_down(zora, 1.01, grasp_from=10)   # the gripper closes 1 cm above the table top
    for res in (greedy.plan(skill, scene, chain), astar.plan(skill, scene, chain, astar.AStarSettings(grid=5))):
        assert_allclose(res.effector[-1], [0.5, 0.05, 1.01], atol=2e-3)   # the field did not hold it up
        clearance = table_clearance(chain, res.q)
        assert clearance[:, ~hand].min() > 0.05      # the rest of the arm stays well above
        assert clearance[:, hand].min() < 0.0        # the hand's model spheres reach below the top, as the inference's
    skill.grasp = None                               # no grasp: the hand is held above the table too
    held = greedy.plan(skill, scene, chain)
    assert held.effector[-1, 2] > 1.03 and table_clearance(chain, held.q).min() >= 0.0


def test_the_supports_exempt_the_hand_by_the_inference_rule(zora):
    from dbnimit.baselines.supports import baseline_obstacles, support_free_steps
    from dbnimit.inference.settings import InferenceSettings

    chain = zora[0]
    L, close, release = 41, 12, 30
    grasp = ((np.arange(L) >= close) & (np.arange(L) < release)).astype(float)
    obstacles = baseline_obstacles(Scene(supports=[TABLE]), chain)
    free = support_free_steps(chain, grasp, L, obstacles, InferenceSettings(support_window=0.1))
    w = 4                                            # 0.1 of the 40 intervals
    near = np.zeros(L, bool)
    near[close - w:release + w + 1] = True           # from w before the grasp to w after the release
    hand = np.asarray(chain.sphere_joint_counts) >= chain.n
    np.testing.assert_array_equal(free, near[:, None] & hand[None])
    assert support_free_steps(chain, grasp, L, baseline_obstacles(Scene(), chain), InferenceSettings()) is None


def test_the_inference_settings_say_whether_the_baselines_see_the_table(zora):
    """``supports: false`` in the settings a plan is made with (``reproduce(settings=...)`` hands them to the
    baselines) takes the table out of their model too: the path then goes into it, as without a table."""
    from dbnimit.inference.settings import InferenceSettings

    chain = zora[0]
    skill, scene = reach_down(zora, 0.97)
    off = InferenceSettings(supports=False)
    assert table_clearance(chain, greedy.plan(skill, scene, chain).q).min() >= 0.0
    assert table_clearance(chain, greedy.plan(skill, scene, chain, inference=off).q).min() < -0.03
    assert table_clearance(chain, astar.plan(skill, scene, chain, astar.AStarSettings(grid=5),
                                             inference=off).q).min() < -0.03


def test_a_scene_the_sphere_draw_refused_is_a_failed_baseline_run():
    """``bench baselines-tasks`` counts a context whose spheres could not be drawn as a refused run, as the other
    real-task benches do, instead of stopping."""
    from dbnimit.bench.baselines_tasks import run_item, summarise
    from dbnimit.errors import SceneError

    item = run_item(None, SceneError("draw_spheres: no sphere clear of the objects"), "greedy", seed=107)
    assert item == {"context_seed": 107, "error": "draw_spheres: no sphere clear of the objects", "success": False}
    counts = summarise([item])
    assert counts["successes"] == 0 and counts["errors"] == 1
