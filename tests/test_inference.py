"""Inference: vectorised LM = gtsam LM, iSAM2 = gtsam LM on the held graph, the full graph, point mode with every
method, learned skills end to end, the hard-constraint strategy, replanning, marginals, bad scenes."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from numpy.testing import assert_allclose

import dbnimit as dbn
from dbnimit.bench import _scenes as scenes
from dbnimit.errors import ConfigError, SceneError
from dbnimit.inference.batch import BatchSolver, banded_marginals
from dbnimit.inference.dbn_figure import dbn_graph, draw_dbn
from dbnimit.inference.gtsam_graph import build_graph, q_key, solve_gtsam
from dbnimit.inference.kinematics import ChainKinematics, PointKinematics
from dbnimit.inference.nll import nll, nll_terms
from dbnimit.inference.problem import ObstacleData
from dbnimit.inference.constraints import plan_batch, solve_constrained
from dbnimit.inference.judge import collision_free, constraints_met
from dbnimit.inference.replanning import Replanner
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
    lean = BatchSolver(p.settings.with_(tolerance=1e-12, absolute_tolerance=0.0)).solve(p, init).q
    full, values, build = solve_gtsam(p, init, full=True)
    assert set(build.object_keys) == {"mug", "target"}
    assert {"x0", "x1"} <= {gtsam.DefaultKeyFormatter(k) for k in build.graph.keyVector()}
    assert_allclose(full, lean, atol=1e-3)
    # with the default 5 mm perception noise the objects move and so does the optimum
    loose, _, _ = solve_gtsam(straight_skill_problem(**SMALL), init, full=True)
    assert np.max(np.abs(loose - lean)) > 1e-3


def _gtsam_lm_on_held_graph(replanner: Replanner, start: np.ndarray) -> np.ndarray:
    """gtsam's batch LM on exactly the factors iSAM2 holds, from ``start``: an optimiser independent of iSAM2."""
    from dbnimit.inference.gtsam_graph import trajectory_from_values

    graph = replanner.holder.isam.getFactorsUnsafe()
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-12)
    params.setAbsoluteErrorTol(1e-12)
    result = gtsam.LevenbergMarquardtOptimizer(graph, gtsam_values(start), params).optimize()
    return trajectory_from_values(result, replanner.problem.L)


def test_isam2_executing_with_tracking_noise_holds_the_optimum_gtsam_lm_finds_on_the_same_graph():
    """After every observed slice iSAM2's estimate is the optimum of the factors it holds (start prior, the
    constraints, the executed observations): gtsam's batch LM on that graph, started from the straight seed (neither
    the plan nor the result under test), reaches the same trajectory."""
    from dbnimit.inference.seeds import initial_trajectory

    p = straight_skill_problem(L=20, joints=True, settings=InferenceSettings(tolerance=1e-10, absolute_tolerance=0.0))
    replanner = Replanner(p)
    seed = initial_trajectory(p)
    assert np.max(np.abs(seed - replanner.plan)) > 0.05  # a different start for the reference
    rng = np.random.default_rng(1)
    while not replanner.done:
        replanner.step(replanner.planned(replanner.time) + rng.normal(0.0, 2e-3, p.n))
        if replanner.time in (5, 20):
            ours = replanner.holder.estimate()
            reference = _gtsam_lm_on_held_graph(replanner, seed)
            assert_allclose(ours, reference, atol=2e-4)
    executed = np.stack([replanner.executed[t] for t in range(p.L)])
    assert_allclose(replanner.estimate(), executed, atol=1e-12)  # executed slices are what was measured
    assert_allclose(replanner.holder.estimate(), executed, atol=5e-3)  # iSAM2 follows the measurements


@pytest.mark.parametrize("engine", ["batch", "isam2"])
def test_replanning_an_obstacle_appearing_on_the_path_keeps_the_executed_slices_and_clears_the_rest(engine):
    p = straight_skill_problem(L=16, settings=InferenceSettings(replan_engine=engine))
    replanner = Replanner(p)
    Q0 = replanner.estimate()
    for _ in range(4):
        replanner.step()
    on_path = p.kin.evaluate(Q0[8:9]).p[0]
    mid = ObstacleData("sphere", on_path + [0.0, 0.0, 0.02], radius=0.04, label="new")
    assert not collision_free(p.with_obstacles([mid]), Q0)
    replanner.add_obstacle(mid)
    Q1 = replanner.replan()
    executed = np.stack([replanner.executed[t] for t in range(4)])
    assert_allclose(executed, Q0[:4], atol=5e-3)  # executed as planned (the estimate moves a little per update)
    assert_allclose(Q1[:4], executed, atol=1e-12)  # executed slices never move
    assert collision_free(replanner.problem, Q1)  # slices and the sweep between them
    last = replanner.replans[-1]
    assert last.start == 3 and last.collision_free
    assert np.max(np.abs(Q1 - Q0)) > 1e-3  # the plan changed
    Q = replanner.run()
    assert collision_free(replanner.problem, Q)
    assert_allclose(Q[:4], executed, atol=1e-12)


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
    """From the straight seed the constraint strategy ends in the U (a trap: it collides or misses the goal); the
    trap is detected and the homotopy seeds, solved once, find a clear plan that meets the constraints."""
    from dbnimit.inference.seeds import fused_seed

    p = _u_trap_problem("auto")
    single = solve_constrained(p, BatchSolver(), fused_seed(p))
    best = plan_batch(p, BatchSolver())
    assert not (single.collision_free and constraints_met(p, single.q))
    assert best.seeds > 1
    assert collision_free(p, best.q) and constraints_met(p, best.q)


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
    assert set(plan.success) == {"constraints_met", "collision_free", "within_limits", "converged"}  # no simulated task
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


def test_incremental_reproduction_plans_with_isam2_itself_and_reaches_the_numpy_optimum(point_skill, point_scene):
    """iSAM2 solves the horizon itself (from the fused seed); the reference is the numpy LM on the same problem from
    a randomly perturbed seed, run to tight convergence — another optimiser from another start."""
    from dbnimit.inference.adapter import from_skill
    from dbnimit.inference.seeds import initial_trajectory

    plan = dbn.reproduce(point_skill, point_scene, method="incremental")
    problem = from_skill(point_skill, point_scene)
    tight = problem.settings.with_(tolerance=1e-12, absolute_tolerance=0.0, max_iterations=500)
    seed = initial_trajectory(problem) + np.random.default_rng(0).normal(0.0, 0.05, (problem.L, problem.n))
    reference = BatchSolver(tight).solve(problem, seed)
    assert plan.extras["solver"] == "isam2" and plan.extras["isam2_plan_seconds"] > 0
    assert_allclose(plan.nll, nll(problem, reference.q), rtol=1e-3)
    assert_allclose(plan.effector, reference.q, atol=1e-2)  # point mode: q is the effector
    assert plan.extras["isam2_update_ms_median"] > 0 and plan.extras["isam2_update_ms_max"] >= \
        plan.extras["isam2_update_ms_median"]


@pytest.mark.slow
def test_point_mode_astar(point_skill, point_scene):
    plan = dbn.reproduce(point_skill, point_scene, method="astar")
    batch = dbn.reproduce(point_skill, point_scene, method="batch")
    assert plan.effector.shape == (25, 3) and plan.nll >= batch.nll - 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("n_demos", [4, 6])
def test_zora_column_scene_batch_plan_is_collision_free_along_its_sweep_and_in_pybullet_and_scores_the_ladder(n_demos):
    from dbnimit.inference.adapter import from_skill, settings_for
    from dbnimit.inference.judge import sweep

    show = scenes.column_scene(n_demos=n_demos, steps=100)
    skill = show.learn()
    settings = settings_for(skill, None).with_(marginals=True)  # the task's hinge: margin 2 cm, sigma 1 cm
    plan = dbn.reproduce(skill, show.scene, method="batch", settings=settings)
    problem = from_skill(skill, show.scene, settings=settings)
    assert plan.success["collision_free"] and plan.min_clearance >= 0.0
    assert plan.min_clearance == pytest.approx(sweep(problem, plan.q).min_clearance)
    assert scenes.simulator_check(plan.q, show.scene.obstacles, between=15).collision_free
    # the MAP gives a target row up where the arm passes the column (measured: 3.5-3.9 sigma): reported with its cause;
    # the ladder baseline's repair met 3 sigma by re-solving with 9x stiffer task rows, at a higher NLL of this model
    if not plan.success["constraints_met"]:
        assert plan.extras["worst_violation"].endswith("(obstacle)") and plan.extras["worst_violation_sigmas"] < 5.0
    ladder = dbn.reproduce(skill, show.scene, method="batch", settings=settings.with_(strategy="ladder"))
    assert plan.nll <= ladder.nll + 1e-6
    assert plan.extras["seeds"] == 1  # no trap: one LM run under the hard constraints
    assert plan.q.shape == (100, 6) and plan.effector_orientation.shape == (100, 4)
    assert plan.marginals.shape == (100, 6, 6)
    assert np.all(np.linalg.eigvalsh(plan.marginals) > 0)


@pytest.mark.slow
def test_column_with_4_demos_a_colliding_soft_optimum_is_cleared_inside_one_constrained_solve():
    """With one midpoint per interval the soft optimum collides between slices; the augmented Lagrangian clears
    it from the straight seed alone (no homotopy seed), and the ladder baseline agrees it can be cleared."""
    from dbnimit.baselines.ladder import multi_start
    from dbnimit.inference.adapter import from_skill, settings_for

    show = scenes.column_scene(n_demos=4, steps=100)
    skill = show.learn()
    problem = from_skill(skill, show.scene, settings=settings_for(skill, None).with_(obstacle_interpolation=1))
    solver = BatchSolver()
    assert not collision_free(problem, solver.solve(problem).q)
    planned = plan_batch(problem, solver)
    assert planned.seeds == 1 and planned.collision_free and collision_free(problem, planned.q)
    ladder = multi_start(problem, solver)
    assert collision_free(problem, ladder.q)


def test_the_constraint_strategy_clears_a_one_slice_jump_through_a_sphere():
    problem, Q = _base_turn_through_sphere()
    assert not collision_free(problem, Q)
    cleared = solve_constrained(problem, BatchSolver(), Q)
    assert cleared.collision_free and collision_free(problem, cleared.q)
    assert_allclose(cleared.q[0], Q[0], atol=1e-2)  # the start prior still holds
    assert cleared.nll == pytest.approx(nll(problem, cleared.q))


def test_settings_reject_unknown_strategies():
    with pytest.raises(ConfigError, match="strategy"):
        InferenceSettings(strategy="retry")
    with pytest.raises(ConfigError, match="constraint_penalty_growth"):
        InferenceSettings(constraint_penalty_growth=1.0)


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
    # the off-diagonal block: Gauss–Newton JaᵀJb − w·I plus the obstacle rows' distance curvature, which brings it
    # closer to the true mixed Hessian (central differences of the exact gradient) than Gauss–Newton alone
    blocks = p.residual_blocks(Q)
    t = int(np.argmax(np.abs(lin.rp).sum(axis=1)))  # the interval whose obstacle rows are most active
    gauss_newton = blocks.Ja[t].T @ blocks.Jb[t] - np.diag(1.0 / p.difference_terms[0].sigma[t] ** 2)
    true = np.zeros((p.n, p.n))
    for j in range(p.n):
        dq = np.zeros_like(Q)
        dq[t + 1, j] = 1e-6
        true[:, j] = (linearize(p, Q + dq).g[t] - linearize(p, Q - dq).g[t]) / 2e-6
    assert np.linalg.norm(gauss_newton - true) > 1e-3  # the rows' curvature matters here
    assert np.linalg.norm(lin.B[t] - true) < 0.5 * np.linalg.norm(gauss_newton - true)


def test_geodesic_acceleration_reaches_the_same_optimum():
    p = _obstacle_problem(L=12)
    plain = BatchSolver(p.settings.with_(tolerance=1e-12, absolute_tolerance=0.0)).solve(p)
    geodesic = BatchSolver(p.settings.with_(tolerance=1e-12, absolute_tolerance=0.0, geodesic_acceleration=True)).solve(p)
    assert plain.converged and geodesic.converged
    assert_allclose(geodesic.nll, plain.nll, rtol=1e-6)
    assert_allclose(geodesic.q, plain.q, atol=1e-3)


def _normal_equations(linear) -> tuple[np.ndarray, np.ndarray]:
    """AᵀA and Aᵀb of a linearized factor (keys in the factor's order)."""
    A, b = linear.jacobian()
    return A.T @ A, A.T @ b


def test_square_root_slice_factors_have_the_rows_error_and_gauss_newton_model():
    """The shared evaluator's factors (all slices in one batched evaluation, reduced to n+1 or 2n+1 rows) against
    each slice's own factor over its full rows: same error, same AᵀA and Aᵀb — also after one slice moves (what an
    iSAM2 relinearisation sees), where only the stale slices are re-evaluated."""
    from dbnimit.inference.gtsam_graph import SliceEvaluator, slice_factor

    p = _obstacle_problem()
    Q = fused_seed(p) + 0.03
    evaluator = SliceEvaluator(p)
    shared = [slice_factor(p, t, evaluator=evaluator) for t in range(p.L)]
    for moved in (None, 5):
        if moved is not None:
            Q = Q.copy()
            Q[moved] += 0.02
        values = gtsam_values(Q)
        before = evaluator.evaluations
        for t in (0, 4, 5, 6, p.L - 1):
            direct = slice_factor(p, t)
            assert shared[t].dim() < direct.dim()
            assert_allclose(shared[t].error(values), direct.error(values), rtol=1e-10)
            for ours, theirs in zip(_normal_equations(shared[t].linearize(values)),
                                    _normal_equations(direct.linearize(values))):
                assert_allclose(ours, theirs, rtol=1e-8, atol=1e-8)
            assert len(shared[t].keys()) == (1 if t == 0 else 2)
        if moved is not None:
            assert evaluator.evaluations - before == 2  # residuals, then Jacobians, of slices 5 and 6 only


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
@pytest.mark.parametrize("n_demos", [4, 6])
def test_incremental_reproduction_on_zora_column_stays_clear_and_in_pybullet(zora_column_skills, n_demos):
    skill, scene = zora_column_skills[n_demos, 100]
    batch = dbn.reproduce(skill, scene, method="batch")
    plan = dbn.reproduce(skill, scene, method="incremental")
    assert plan.success["collision_free"] and batch.success["collision_free"]
    assert plan.nll <= 1.02 * batch.nll
    assert scenes.simulator_check(plan.q, scene.obstacles, between=15).collision_free


@pytest.mark.slow
@pytest.mark.parametrize("n_demos", [4, 6])
def test_replanning_on_zora_clears_a_sphere_appearing_on_the_transport_path(zora_column_skills, n_demos):
    from dbnimit.scene import Sphere

    problem = _column_problem(zora_column_skills, n_demos, 100)
    replanner = Replanner(problem)
    for _ in range(33):
        replanner.step()
    before = replanner.estimate()
    new = Sphere(center=0.5 * (scenes.PICK + scenes.PLACE) + [0.0, -0.08, scenes.TRANSPORT_HEIGHT], radius=0.04)
    assert not collision_free(problem.with_obstacle(new), before)
    replanner.add_obstacle(new)
    Q = replanner.replan()
    assert collision_free(replanner.problem, Q)  # along the whole sweep
    assert_allclose(Q[:33], before[:33], atol=1e-12)
    Q = replanner.run()
    assert collision_free(replanner.problem, Q)
    assert scenes.simulator_check(Q, [*scenes.column_scene(n_demos=n_demos, steps=100).scene.obstacles, new],
                                  between=5).collision_free


def test_absolute_nll_tolerance_stops_earlier_within_a_tenth_of_a_nat():
    p = _obstacle_problem(L=16)
    strict = BatchSolver(p.settings.with_(tolerance=1e-12, absolute_tolerance=0.0)).solve(p)
    early = BatchSolver(p.settings.with_(tolerance=1e-12)).solve(p)  # the default 0.01 nats per step
    assert early.iterations < strict.iterations
    assert strict.nll <= early.nll <= strict.nll + 0.1  # measured: 25 vs 38 iterations, +0.07 nats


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
    from dbnimit.inference.judge import min_clearance, sweep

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
    from dbnimit.inference.judge import min_clearance

    problem, Q = _base_turn_through_sphere(offset_z=0.35)
    assert collision_free(problem, Q)
    assert 0.0 < min_clearance(problem, Q) < 0.35
