"""Inference: vectorised LM = gtsam LM = iSAM2 optimum, the full graph, point mode with every method,
learned skills end to end, incremental replanning, marginals, bad scenes."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from numpy.testing import assert_allclose

import dbnimit as dbn
from dbnimit import scenes
from dbnimit.errors import ConfigError, SceneError
from dbnimit.inference.batch import BatchSolver, banded_marginals
from dbnimit.inference.dbn_figure import dbn_graph, draw_dbn
from dbnimit.inference.gtsam_graph import build_graph, q_key, solve_gtsam
from dbnimit.inference.incremental import IncrementalSolver
from dbnimit.inference.kinematics import ChainKinematics, PointKinematics
from dbnimit.inference.nll import nll, nll_terms
from dbnimit.inference.problem import ObstacleData
from dbnimit.inference.reproduce_support import collision_free, constraints_met, multi_start
from dbnimit.inference.seeds import fused_seed
from dbnimit.inference.settings import InferenceSettings
from dbnimit.inference.testing import ToyArm, straight_skill_problem

SMALL = dict(L=12)


@pytest.mark.parametrize("kw", [dict(), dict(joints=True), dict(pose=True), dict(object_frame=True)])
def test_vectorised_lm_reaches_the_gtsam_lm_optimum(kw):
    p = straight_skill_problem(**SMALL, **kw)
    init = fused_seed(p)
    mine = BatchSolver(p.settings.with_(tolerance=1e-15, absolute_tolerance=0.0)).solve(p, init)
    theirs, _, build = solve_gtsam(p, init)
    assert mine.converged
    assert_allclose(mine.q, theirs, atol=1e-6)
    assert_allclose(mine.nll, nll(p, theirs), rtol=1e-9)
    assert_allclose(build.graph.error(gtsam_values(mine.q)), mine.nll, rtol=1e-12)


def gtsam_values(Q):
    values = gtsam.Values()
    for t, q in enumerate(Q):
        values.insert(q_key(t), q)
    return values


def test_gtsam_graph_error_is_the_shared_nll_with_obstacles_and_keys_read_well():
    obstacle = ObstacleData("sphere", np.array([0.42, 0.0, 0.35]), radius=0.06)
    p = straight_skill_problem(**SMALL, joints=True, obstacles=[obstacle])
    Q = fused_seed(p) + np.random.default_rng(0).normal(0, 0.05, (p.L, p.n))
    build = build_graph(p, Q)
    assert_allclose(build.graph.error(build.values), nll(p, Q), rtol=1e-12)
    assert_allclose(sum(nll_terms(p, Q).values()), nll(p, Q), rtol=1e-12)
    names = {gtsam.DefaultKeyFormatter(k) for k in build.graph.keyVector()}
    assert {"q0", "q11"} <= names
    # one CustomFactor per slice + 1 start prior + L-1 smoothness factors
    assert build.graph.size() == p.L + 1 + (p.L - 1)


def test_full_graph_with_object_variables_approaches_the_conditioned_optimum():
    sharp = InferenceSettings(observation_sigma=1e-5)
    p = straight_skill_problem(**SMALL, settings=sharp)
    init = fused_seed(p)
    lean = BatchSolver().solve(p, init).q
    full, values, build = solve_gtsam(p, init, full=True)
    assert set(build.object_keys) == {"mug", "target"}
    assert {"x0", "x1"} <= {gtsam.DefaultKeyFormatter(k) for k in build.graph.keyVector()}
    assert_allclose(full, lean, atol=1e-3)
    # with the default 5 mm perception noise the objects move and so does the optimum
    loose, _, _ = solve_gtsam(straight_skill_problem(**SMALL), init, full=True)
    assert np.max(np.abs(loose - lean)) > 1e-3


def test_isam2_reaches_the_batch_optimum():
    p = straight_skill_problem(**SMALL, joints=True)
    init = fused_seed(p)
    batch = BatchSolver().solve(p, init)
    solver = IncrementalSolver(p, init)
    Q = solver.run()
    assert solver.done
    assert_allclose(Q, batch.q, atol=1e-3)
    assert_allclose(nll(p, Q), batch.nll, rtol=1e-6)


def test_isam2_takes_in_an_obstacle_appearing_mid_run_and_stays_collision_free():
    p = straight_skill_problem(L=16)
    solver = IncrementalSolver(p)
    Q0 = solver.estimate()
    for _ in range(4):
        solver.step()
    on_path = solver.problem.kin.evaluate(Q0[8:9]).p[0]
    mid = ObstacleData("sphere", on_path + [0.0, 0.0, 0.02], radius=0.04, label="new")
    assert not collision_free(p.with_obstacles([mid]), Q0)
    affected = solver.add_obstacle(mid, from_slice=2)  # seen now: slices already executed stay as they were
    assert affected and min(affected) >= 4
    Q1 = solver.replan()
    assert_allclose(Q1[:4], Q0[:4], atol=1e-4)
    assert collision_free(solver.problem, Q1)  # slices and midpoints
    replan = solver.replans[-1]
    assert replan.window[0] >= 4 and replan.collision_free
    Q = solver.run()
    check = solver.check()
    assert collision_free(solver.problem, Q)
    assert len(solver.replans) == 1 and len(solver.checks) == 1
    assert solver.fallback_rate == pytest.approx((replan.fell_back + check.fell_back) / 2)
    assert check.nll_incremental <= solver.problem.settings.fallback_ratio * check.nll_batch or check.fell_back
    assert np.max(np.abs(Q1 - Q0)) > 1e-3  # the plan changed


def test_isam2_tracks_the_batch_optimum_of_the_executed_run():
    """Executing with tracking noise: after every slice iSAM2 holds the optimum of the factors seen."""
    p = straight_skill_problem(L=20, joints=True)
    solver = IncrementalSolver(p)
    rng = np.random.default_rng(1)
    while not solver.done:
        solver.step(solver.planned(solver.time) + rng.normal(0.0, 2e-3, p.n))
        if solver.time in (5, 20):
            held = solver.current_problem()
            Q = solver.estimate()
            batch = BatchSolver(held.settings.with_(tolerance=1e-12, absolute_tolerance=0.0)).solve(held, Q)
            assert_allclose(nll(held, Q), batch.nll, rtol=1e-3)
            assert_allclose(Q, batch.q, atol=2e-3)
    executed = np.stack([solver.executed[t] for t in range(p.L)])
    assert_allclose(solver.estimate(), executed, atol=5e-3)  # the estimate follows the measurements


def test_banded_marginals_match_gtsam_marginals():
    p = straight_skill_problem(L=8, joints=True)
    Q = BatchSolver().solve(p).q
    mine = banded_marginals(p, Q)
    build = build_graph(p, Q)
    marginals = gtsam.Marginals(build.graph, gtsam_values(Q))
    for t in (0, 3, 7):
        assert_allclose(mine[t], marginals.marginalCovariance(q_key(t)), rtol=1e-6, atol=1e-12)


def _u_trap_problem(seeds):
    """2-D point: the straight path from start to goal runs into a U open towards the start."""
    kin = PointKinematics(2, radius=0.01)
    L = 60
    t = np.linspace(0, 3, L)
    k = np.arange(L)[:, None]
    goal = dict(object="goal", mean=np.zeros((L, 2)), var=np.where(k >= L - 5, 1e-4, np.inf) * np.ones(2),
                obj_p=[1.0, 0.0])
    home = dict(object="home", mean=np.zeros((L, 2)), var=np.where(k < 5, 1e-4, np.inf) * np.ones(2), obj_p=[0.0, 0.0])
    walls = [ObstacleData("box", np.array([0.6, 0.0]), half_extents=np.array([0.15, 0.25]), R=np.eye(2), label="back"),
             ObstacleData("box", np.array([0.45, 0.22]), half_extents=np.array([0.15, 0.03]), R=np.eye(2), label="top"),
             ObstacleData("box", np.array([0.45, -0.22]), half_extents=np.array([0.15, 0.03]), R=np.eye(2), label="bottom")]
    from dbnimit.inference.problem import make_problem

    return make_problem(kin, t, [goal, home], obstacles=walls, start_q=[0.0, 0.0],
                        settings=InferenceSettings(seeds=seeds, velocity_sigma=0.5))


def test_homotopy_seeds_get_out_of_a_u_shaped_trap_that_holds_the_straight_seed():
    single = multi_start(_u_trap_problem("single"), BatchSolver())
    p = _u_trap_problem("auto")
    best = multi_start(p, BatchSolver())
    assert not (collision_free(p, single.q) and constraints_met(p, single.q))
    assert collision_free(p, best.q) and constraints_met(p, best.q)
    assert best.nll < single.nll


# --- learned skills (dbnimit.learn on synthetic demonstrations) -----------------------------------

@pytest.fixture(scope="module")
def point_skill():
    task = scenes.pick_and_place_task(steps=25, robot="point")
    return dbn.learn(task, scenes.synthetic_demonstrations(n=5, samples=60))


@pytest.fixture(scope="module")
def point_scene():
    return dbn.Scene(objects={"mug": scenes.PICK + [0.03, -0.02, 0.0], "target": scenes.PLACE},
                     start_effector=scenes.START_EFFECTOR)


@pytest.mark.parametrize("method", ["batch", "incremental", "greedy", "fusion"])
def test_point_mode_every_method_gives_a_plan_scored_by_the_shared_nll(point_skill, point_scene, method):
    plan = dbn.reproduce(point_skill, point_scene, method=method)
    assert plan.q is None and plan.effector.shape == (25, 3)
    assert plan.t.shape == (25,) and plan.seconds > 0
    assert set(plan.success) == {"constraints_met", "collision_free", "within_limits"}
    assert plan.success["within_limits"] and "limit_excess" not in plan.extras  # a point has no joint range
    problem_nll = dbn.reproduce(point_skill, point_scene, method="batch").nll
    if method in ("batch", "incremental"):
        assert plan.success["constraints_met"]
        assert_allclose(plan.nll, problem_nll, rtol=1e-4)
    else:
        assert plan.nll >= problem_nll - 1e-6  # MAP is the minimum of the shared NLL
    if method != "fusion":  # fusion is the product of the relations alone; it knows no start
        assert_allclose(plan.effector[0], scenes.START_EFFECTOR, atol=0.01)
    assert np.linalg.norm(plan.effector[-1] - scenes.PLACE) < 0.15


def test_incremental_reproduction_reports_the_fallback_rate(point_skill, point_scene):
    plan = dbn.reproduce(point_skill, point_scene, method="incremental")
    assert plan.extras["fallback_rate"] == 0.0 and not plan.extras["fell_back"]
    assert_allclose(plan.extras["nll_incremental"], plan.extras["nll_batch"], rtol=1e-3)


@pytest.mark.slow
def test_point_mode_astar(point_skill, point_scene):
    plan = dbn.reproduce(point_skill, point_scene, method="astar")
    batch = dbn.reproduce(point_skill, point_scene, method="batch")
    assert plan.effector.shape == (25, 3) and plan.nll >= batch.nll - 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("n_demos", [4, 6])
def test_zora_column_scene_batch_plan_is_collision_free_along_its_sweep_and_in_pybullet_and_meets_constraints(n_demos):
    from dbnimit.inference.adapter import from_skill, settings_for
    from dbnimit.inference.reproduce_support import sweep

    show = scenes.column_scene(n_demos=n_demos, steps=100)
    skill = show.learn()
    settings = settings_for(skill, None).with_(marginals=True)  # the task's hinge: margin 2 cm, sigma 1 cm
    plan = dbn.reproduce(skill, show.scene, method="batch", settings=settings)
    problem = from_skill(skill, show.scene, settings=settings)
    assert plan.success["collision_free"] and plan.min_clearance >= 0.0
    assert plan.min_clearance == pytest.approx(sweep(problem, plan.q).min_clearance)
    assert scenes.simulator_check(plan.q, show.scene.obstacles, between=15).collision_free
    assert plan.success["constraints_met"] and plan.extras["violations"] == 0 and plan.extras["worst_violation"] == ""
    assert plan.extras["worst_violation_sigmas"] == 0.0
    assert plan.extras["sweep_rounds"] == 0  # measured: with 2 interpolated points per interval the first optimum is clear
    assert plan.q.shape == (100, 6) and plan.effector_orientation.shape == (100, 4)
    assert plan.marginals.shape == (100, 6, 6)
    assert np.all(np.linalg.eigvalsh(plan.marginals) > 0)


@pytest.mark.slow
def test_column_with_4_demos_the_colliding_first_optimum_is_continued_before_any_homotopy_seed(monkeypatch):
    """With one midpoint per interval the first optimum collides between slices; multi_start continues it (swept
    hinge) until clear, and that plan already meets the constraints, so no homotopy seed is built."""
    from dbnimit.inference import reproduce_support
    from dbnimit.inference.adapter import from_skill, settings_for

    show = scenes.column_scene(n_demos=4, steps=100)
    skill = show.learn()
    problem = from_skill(skill, show.scene, settings=settings_for(skill, None).with_(obstacle_interpolation=1))
    solver = BatchSolver()
    assert not collision_free(problem, solver.solve(problem).q)
    built = []
    real = reproduce_support.homotopy_seeds
    monkeypatch.setattr(reproduce_support, "homotopy_seeds", lambda p, *a: built.append(1) or real(p, *a))
    cleared = multi_start(problem, solver)
    assert cleared.rounds >= 1 and cleared.obstacle_sigma <= problem.settings.obstacle_sigma
    assert cleared.collision_free and collision_free(problem, cleared.q) and constraints_met(problem, cleared.q)
    assert not built and cleared.repair_weight == 0.0


@pytest.mark.slow
def test_column_with_4_demos_the_repair_meets_the_constraints_a_clear_optimum_gives_way_to():
    """The first optimum is clear but a target row gives way next to the column (reported, not hidden); the
    constraint repair finds a plan that is both clear and within 3 sigma, at a higher NLL."""
    from dbnimit.inference.adapter import from_skill
    from dbnimit.inference.reproduce_support import clear_sweep, constraint_violations, repair_constraints, sweep

    show = scenes.column_scene(n_demos=4, steps=100)
    problem = from_skill(show.learn(), show.scene)
    solver = BatchSolver()
    cleared = clear_sweep(problem, solver, solver.solve(problem))
    assert cleared.collision_free and cleared.rounds == 0  # measured: +6.6 mm with 2 interpolated points
    violations = constraint_violations(problem, cleared.q)
    assert violations and violations[0].sigmas > problem.settings.success_sigmas
    near = sweep(problem, cleared.q).interval_clearance < problem.settings.obstacle_margin
    for v in violations:  # the constraints that gave way are where the arm passes the column
        assert near[max(v.slice - 2, 0):v.slice + 2].any(), v
    repaired = repair_constraints(problem, solver, cleared)
    assert repaired.repair_weight > 0 and repaired.collision_free
    assert collision_free(problem, repaired.q) and constraints_met(problem, repaired.q)
    assert repaired.nll > cleared.nll  # the price of meeting both, in the model's own NLL


def test_sweep_continuation_clears_a_one_slice_jump_through_a_sphere():
    from dbnimit.inference.batch import BatchResult
    from dbnimit.inference.reproduce_support import clear_sweep

    problem, Q = _base_turn_through_sphere()
    colliding = BatchResult(Q, nll(problem, Q), 0, True, 0.0)
    cleared = clear_sweep(problem, BatchSolver(), colliding)
    assert not collision_free(problem, Q)
    assert cleared.collision_free and collision_free(problem, cleared.q) and cleared.rounds >= 1
    assert_allclose(cleared.q[0], Q[0], atol=1e-2)  # the start prior still holds
    assert cleared.nll == pytest.approx(nll(problem, cleared.q))
    # an already clear plan is returned as it is
    same = clear_sweep(problem, BatchSolver(), BatchResult(cleared.q, cleared.nll, 0, True, 0.0))
    assert same.rounds == 0 and same.q is cleared.q


def test_settings_reject_a_continuation_ratio_outside_zero_one():
    with pytest.raises(ConfigError, match="sweep_continuation_ratio"):
        InferenceSettings(sweep_continuation_ratio=1.0)
    with pytest.raises(ConfigError, match="sweep_continuation_rounds"):
        InferenceSettings(sweep_continuation_rounds=2.5)


def test_dbn_graph_and_png(tmp_path):
    p = straight_skill_problem(**SMALL, joints=True)
    G = dbn_graph(p, slices=3)
    assert {"q0", "q1", "q2", "x_mug", "z_mug", "rq1", "xE2"} <= set(G.nodes)
    assert G.has_edge("q0", "q1") and G.has_edge("xE1", "x_mug") and G.has_edge("r_mug1", "x_mug")
    out = draw_dbn(p, tmp_path / "dbn.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --- bad input ---------------------------------------------------------------------------------

def test_obstacle_enclosing_the_start_is_a_scene_error(point_skill):
    scene = dbn.Scene(objects={"mug": scenes.PICK, "target": scenes.PLACE}, start_effector=scenes.START_EFFECTOR,
                      obstacles=[dbn.Sphere(scenes.START_EFFECTOR, 0.1)])
    with pytest.raises(SceneError, match=r"obstacles\[0\].*encloses the start"):
        dbn.reproduce(point_skill, scene)


def test_unknown_object_is_a_scene_error(point_skill):
    scene = dbn.Scene(objects={"cup": scenes.PICK, "target": scenes.PLACE}, start_effector=scenes.START_EFFECTOR)
    with pytest.raises(SceneError, match="'mug'"):
        dbn.reproduce(point_skill, scene)


def test_joint_constraints_of_another_dof_count_are_a_config_error():
    from dbnimit.inference.problem import make_problem

    kin = ChainKinematics(ToyArm())
    with pytest.raises(ConfigError, match=r"4 joints per slice.*toy_arm"):
        make_problem(kin, np.linspace(0, 1, 5), joint_mean=np.zeros((5, 6)), joint_var=np.ones((5, 6)))


def test_learned_joint_constraints_on_a_robot_with_other_dof_are_a_config_error(point_skill, point_scene):
    from dataclasses import replace

    from dbnimit.learning.skill import JointConstraint

    L = point_skill.steps
    skill = replace(point_skill, joints=JointConstraint(np.zeros((L, 7)), np.ones((L, 7))))
    scene = dbn.Scene(objects={"mug": scenes.PICK, "target": scenes.PLACE}, start_q=scenes.zora_start_q())
    with pytest.raises(ConfigError, match="7 joints, robot 'zora' has 6"):
        dbn.reproduce(skill, scene, robot="zora")


def test_bad_method_and_fusion_on_an_arm_are_config_errors(point_skill, point_scene):
    with pytest.raises(ConfigError, match="method = 'magic'"):
        dbn.reproduce(point_skill, point_scene, method="magic")
    scene = dbn.Scene(objects={"mug": scenes.PICK, "target": scenes.PLACE}, start_q=scenes.zora_start_q())
    with pytest.raises(ConfigError, match="point-mode skills only"):
        dbn.reproduce(point_skill, scene, method="fusion", robot="zora")


def test_settings_reject_unknown_keys_and_bad_values():
    with pytest.raises(ConfigError, match="unknown key"):
        InferenceSettings.from_dict({"obstacle_margn": 0.1})
    with pytest.raises(ConfigError, match="obstacle_sigma"):
        InferenceSettings(obstacle_sigma=0.0)


# --- the batch normal equations, geodesic acceleration, iSAM2's vectorised relinearization ---------

def _obstacle_problem(L=10, **settings):
    obstacle = ObstacleData("sphere", np.array([0.42, 0.0, 0.35]), radius=0.06)
    return straight_skill_problem(L=L, joints=True, obstacles=[obstacle],
                                  settings=InferenceSettings(obstacle_margin=0.08, **settings))


def test_linearization_gradient_is_the_nll_gradient_with_pair_terms():
    from dbnimit.inference.batch import linearize

    p = _obstacle_problem()
    Q = fused_seed(p) + np.random.default_rng(1).normal(0, 0.05, (p.L, p.n))
    lin = linearize(p, Q)
    assert p.pair_terms and np.count_nonzero(lin.rp) > 0, "the path should come near the obstacle between slices"
    assert_allclose(lin.cost, nll(p, Q), rtol=1e-12)
    numeric = np.zeros_like(Q)
    for t in range(p.L):
        for i in range(p.n):
            dq = np.zeros_like(Q)
            dq[t, i] = 1e-6
            numeric[t, i] = (nll(p, Q + dq) - nll(p, Q - dq)) / 2e-6
    assert_allclose(lin.g, numeric, rtol=1e-4, atol=1e-4)
    # the Gauss–Newton Hessian as assembled from the dense Jacobian of every row
    blocks = p.residual_blocks(Q)
    Ja, Jb = blocks.Ja, blocks.Jb
    assert_allclose(lin.B[3], Ja[3].T @ Jb[3] - np.diag(1.0 / p.difference_terms[0].sigma[3] ** 2), atol=1e-6)


def test_geodesic_acceleration_reaches_the_same_optimum():
    p = _obstacle_problem(L=12)
    plain = BatchSolver(p.settings.with_(tolerance=1e-12, absolute_tolerance=0.0)).solve(p)
    geodesic = BatchSolver(p.settings.with_(tolerance=1e-12, absolute_tolerance=0.0, geodesic_acceleration=True)).solve(p)
    assert plain.converged and geodesic.converged
    assert_allclose(geodesic.nll, plain.nll, rtol=1e-6)
    assert_allclose(geodesic.q, plain.q, atol=1e-3)


def test_prefetched_slice_linearization_equals_the_factor_s_own():
    from dbnimit.inference.gtsam_graph import linearize_slices, slice_factor

    p = _obstacle_problem()
    Q = fused_seed(p) + 0.03
    values = gtsam_values(Q)
    points = {t: Q[t] for t in range(p.L)}
    cache = linearize_slices(p, list(range(p.L)), points)
    for t in (0, 4, p.L - 1):
        direct = slice_factor(p, t).linearize(values)
        cached = slice_factor(p, t, cache=cache).linearize(values)
        assert_allclose(cached.jacobian()[0], direct.jacobian()[0], atol=1e-12)
        assert_allclose(cached.jacobian()[1], direct.jacobian()[1], atol=1e-12)
        assert len(slice_factor(p, t).keys()) == (1 if t == 0 else 2)


def test_isam2_relinearizations_are_served_from_the_vectorised_cache():
    from dbnimit.inference.gtsam_graph import CachedLinearization

    p = _obstacle_problem(L=20)
    solver = IncrementalSolver(p, plan=fused_seed(p))  # linearised at the seed: converge() relinearizes
    misses = []
    original = CachedLinearization.matches

    def spy(self, q, q_prev):
        ok = original(self, q, q_prev)
        misses.append(not ok)
        return ok

    CachedLinearization.matches = spy
    try:
        solver.converge()
        rng = np.random.default_rng(0)
        while not solver.done:
            solver.step(solver.planned(solver.time) + rng.normal(0.0, 0.02, p.n))
    finally:
        CachedLinearization.matches = original
    assert misses and not any(misses)


@pytest.fixture(scope="module")
def zora_column_skills():
    out = {}
    for n_demos in (4, 6):
        for steps in (50, 100):
            show = scenes.column_scene(n_demos=n_demos, steps=steps)
            out[n_demos, steps] = (show.learn(), show.scene)
    return out


def _column_problem(skills, n_demos, steps):
    from dbnimit.inference.adapter import from_skill

    return from_skill(*skills[n_demos, steps])


@pytest.mark.slow
@pytest.mark.parametrize("steps", [50, 100])
def test_isam2_on_zora_column_scene_ends_at_the_batch_optimum_of_the_executed_run(zora_column_skills, steps):
    """The feasible variant (6 demos): iSAM2 loaded at the cleared batch plan stays clear and within 3 sigma."""
    problem = _column_problem(zora_column_skills, 6, steps)
    solver = IncrementalSolver(problem)
    rng = np.random.default_rng(0)
    while not solver.done:
        solver.step(solver.planned(solver.time) + rng.normal(0.0, 1e-3, problem.n))
    held = solver.current_problem()
    Q = solver.estimate()
    batch = BatchSolver().solve(held, Q)
    assert collision_free(held, Q) and constraints_met(held, Q)
    assert nll(held, Q) <= 1.02 * batch.nll  # measured: equal to 4 digits (docs/inference.md)


@pytest.mark.slow
@pytest.mark.parametrize("n_demos,steps", [(4, 100), (4, 50)])
def test_incremental_reproduction_holds_the_repaired_factors_and_stays_clear_without_fallback(
        zora_column_skills, n_demos, steps):
    """4 demos: the batch plan is continued and repaired; iSAM2 holds that repaired problem, anchored at the plan,
    so it executes the cleared plan without falling back (before: its original factors' optimum collided between
    slices, fallback rate 1)."""
    from dbnimit.inference.reproduce_support import min_clearance

    skill, scene = zora_column_skills[n_demos, steps]
    batch = dbn.reproduce(skill, scene, method="batch")
    plan = dbn.reproduce(skill, scene, method="incremental")
    assert batch.extras["repair_weight"] > 0  # the case under test: a repaired plan
    assert plan.success["collision_free"] and plan.success["constraints_met"]
    assert not plan.extras["fell_back"] and plan.extras["fallback_rate"] == 0.0
    assert plan.nll <= 1.02 * batch.nll
    assert scenes.simulator_check(plan.q, scene.obstacles, between=15).collision_free


def test_isam2_holding_the_repaired_problem_needs_its_anchors():
    """The repaired problem's plan is not stationary for Gauss-Newton (swept hinge, 2 mm margin): without anchors
    iSAM2's load throws it into the column; with them the loaded estimate stays within a few mrad and clear."""
    from dbnimit.inference.reproduce_support import min_clearance, multi_start, solved_problem

    show = scenes.column_scene(n_demos=4, steps=100)
    from dbnimit.inference.adapter import from_skill

    p = from_skill(show.learn(), show.scene)
    res = multi_start(p, BatchSolver())
    held = solved_problem(p, res)
    assert held is not p and res.repair_weight > 0
    loose = IncrementalSolver(p, plan=res.q, solved=held, anchor_sigma=0.0)
    assert min_clearance(p, loose.estimate()) < -0.01  # measured: -48 mm
    anchored = IncrementalSolver(p, plan=res.q, solved=held)
    assert np.max(np.abs(anchored.estimate() - res.q)) < 0.01  # measured: 1.3 mrad
    assert min_clearance(p, anchored.estimate()) > 0.0


@pytest.mark.slow
@pytest.mark.parametrize("n_demos", [4, 6])
def test_isam2_on_zora_replans_around_a_sphere_appearing_mid_run(zora_column_skills, n_demos):
    from dbnimit.scene import Sphere

    problem = _column_problem(zora_column_skills, n_demos, 100)
    solver = IncrementalSolver(problem)
    for _ in range(33):
        solver.step()
    new = Sphere(center=0.5 * (scenes.PICK + scenes.PLACE) + [0.0, -0.08, scenes.TRANSPORT_HEIGHT], radius=0.04)
    assert not collision_free(problem.with_obstacles([*problem.obstacles, ObstacleData("sphere", new.center,
                                                                                        radius=0.04)]),
                              solver.estimate())
    solver.add_obstacle(new, from_slice=33)
    Q = solver.replan()
    assert collision_free(solver.problem, Q)  # along the whole sweep
    Q = solver.run()
    assert collision_free(solver.problem, Q)
    assert solver.fallback_rate in (0.0, 0.5, 1.0)


def test_absolute_nll_tolerance_stops_earlier_within_a_hundredth_of_a_nat():
    p = _obstacle_problem(L=16)
    strict = BatchSolver(p.settings.with_(tolerance=1e-12, absolute_tolerance=0.0)).solve(p)
    early = BatchSolver(p.settings.with_(tolerance=1e-12, absolute_tolerance=1e-3)).solve(p)
    assert early.iterations < strict.iterations
    assert strict.nll <= early.nll <= strict.nll + 1e-2


def _base_turn_through_sphere(offset_z: float = 0.0):
    """Zora turning its base 1.2 rad within ONE slice, a 2 cm sphere on the tip's arc a quarter of the way
    (between slice 0 and the midpoint); ``offset_z`` lifts the sphere off the arc."""
    from dbnimit.inference.problem import make_problem

    from dbnimit import robots

    kin = ChainKinematics(robots.load("zora"))
    q0 = scenes.zora_start_q()
    q1 = q0.copy()
    q1[0] += 1.2
    quarter = q0.copy()
    quarter[0] += 0.3
    tip = kin.chain.fk(quarter)[:3, 3]
    sphere = ObstacleData("sphere", tip + [0.0, 0.0, offset_z], radius=0.02)
    problem = make_problem(kin, [0.0, 1.0], obstacles=[sphere], start_q=q0)
    return problem, np.stack([q0, q1])


def test_sweep_check_catches_a_single_slice_jump_that_midpoints_miss():
    from dbnimit.factors.obstacle import clearance
    from dbnimit.inference.reproduce_support import min_clearance, sweep

    problem, Q = _base_turn_through_sphere()
    slices_and_midpoint = np.concatenate([Q, 0.5 * (Q[1:] + Q[:-1])])
    assert clearance(problem, problem.kin.centers(slices_and_midpoint)).min() > 0.02  # the old check: clear
    assert not collision_free(problem, Q)
    sw = sweep(problem, Q)
    assert sw.displacement.max() <= sw.step and sw.segments[0] > 20
    # agrees with a brute-force check on 2000 points of the interval to within the sweep resolution
    tau = np.linspace(0.0, 1.0, 2001)[:, None]
    dense = clearance(problem, problem.kin.centers((1 - tau) * Q[0] + tau * Q[1])).min()
    assert dense < 0.0
    assert abs(min_clearance(problem, Q) - dense) < sw.step


def test_sweep_check_passes_the_same_jump_when_the_sphere_is_off_the_arc():
    from dbnimit.inference.reproduce_support import min_clearance

    problem, Q = _base_turn_through_sphere(offset_z=0.35)
    assert collision_free(problem, Q)
    assert 0.0 < min_clearance(problem, Q) < 0.35
