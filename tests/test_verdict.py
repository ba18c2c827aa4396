"""The plan's verdict on itself: the outcome predicted from its kinematics, convergence reported, and on a real
pick-and-place skill beside the column, plans that would fail in the simulator are not "met"."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from dbnimit.execution.contexts import default_context
from dbnimit.execution.predicted import kinematic_execution, predict
from dbnimit.inference.batch import BatchSolver, decrement, linearize
from dbnimit.inference.kinematics import PointKinematics
from dbnimit.inference.problem import make_problem
from dbnimit.inference.settings import InferenceSettings
from dbnimit.reproduction import plan_from_trajectory, verdict
from dbnimit.scene import Sphere

L = 12
GRASP = np.r_[np.zeros(3), np.ones(6), np.zeros(3)]          # closes at slice 3, opens at slice 9


def _carry(context, release_offset=(0.0, 0.0), reach=0.0):
    """Tool poses (L, 4, 4), pointing down: above the object, at its centre (+``reach`` m up) at the grasp, carried
    at 15 cm to above the target (+ ``release_offset`` in x, y), lowered there to the release, then up."""
    obj = context.position("object")
    place = context.position("target") + [release_offset[0], release_offset[1], 0.04]
    grip = obj + [0.0, 0.0, reach]
    lift = grip + [0, 0, 0.15]
    over = place + [0, 0, 0.15]
    path = [lift, lift, lift, grip, lift, (lift + over) / 2, over, over, place, place, over, over]
    tip = np.tile(np.eye(4), (L, 1, 1))
    tip[:, :3, :3] = Rotation.from_euler("x", np.pi).as_matrix()
    tip[:, :3, 3] = np.asarray(path, float)
    return tip


def _predict(context, tip, clearance=None):
    return predict(context, np.linspace(0.0, 11.0, L), np.zeros((L, 6)), tip, GRASP,
                   np.full(L, np.inf) if clearance is None else clearance)


def test_a_box_released_over_its_target_is_predicted_to_succeed_and_one_5_cm_off_to_fail():
    context = default_context("pick_and_place")
    good = _predict(context, _carry(context))
    # the fall is PyBullet's: a box let go resting on the target settles within micrometres of where it was
    assert good.success is True and good.metrics["place_error_m"] < 1e-4 and good.releases == [("object", 9)]
    bad = _predict(context, _carry(context, release_offset=(0.03, 0.04)))
    # let go 5 cm off, half on the target's 2 mm plate: it tips off the plate's edge a few millimetres farther
    assert bad.success is False and bad.metrics["place_error_m"] == pytest.approx(0.05, abs=5e-3)
    assert any("cm from target" in f for f in bad.failed)


def test_a_grasp_closing_above_the_object_takes_nothing():
    context = default_context("pick_and_place")
    out = _predict(context, _carry(context, reach=0.10))       # the tool 10 cm above the box centre at the grasp
    assert out.success is False and "grasp of object" in out.failed
    assert "object" not in [o for o, _ in out.releases]


def test_the_carried_box_counts_against_the_obstacles_and_the_robot_model_clearance_too():
    context = default_context("pick_and_place")
    tip = _carry(context)
    middle = tip[5, :3, 3] - [0.0, 0.0, 0.06]   # the box hangs ~4 cm below the tool frame: a sphere just under it
    hit = context.with_obstacles([Sphere(center=middle, radius=0.03)], "sphere")
    ex = kinematic_execution(hit, np.linspace(0, 11, L), np.zeros((L, 6)), tip, GRASP, np.full(L, np.inf))
    assert ex.obstacle_distance[5] < 0.0 and np.all(np.isinf(ex.obstacle_distance[:3]))
    assert _predict(hit, tip).failed == ["collision"]
    # the robot's own model clearance (its spheres) enters as given
    assert _predict(context, tip, clearance=np.r_[np.full(6, 0.1), -0.001, np.full(5, 0.1)]).failed == ["collision"]


def test_the_decrement_is_what_is_left_to_gain_on_a_quadratic():
    """On a linear least-squares problem (a point following a line) ½ gᵀH⁻¹g is exactly cost − min cost."""
    kin = PointKinematics(2)
    t = np.linspace(0.0, 1.0, 15)
    mean = np.stack([np.linspace(0.0, 1.0, 15), np.zeros(15)], axis=1)
    p = make_problem(kin, t, [dict(object="o", mean=mean, var=np.full((15, 2), 1e-4), obj_p=[0.0, 0.0])])
    best = BatchSolver().solve(p)
    Q = best.q + np.random.default_rng(0).normal(0.0, 0.05, best.q.shape)
    lin = linearize(p, Q)
    assert decrement(lin) == pytest.approx(lin.cost - linearize(p, best.q).cost, rel=1e-6)


def test_a_capped_solve_says_so_in_the_plan_and_its_verdict():
    kin = PointKinematics(2)
    t = np.linspace(0.0, 1.0, 15)
    mean = np.stack([np.linspace(0.0, 1.0, 15), np.sin(np.linspace(0.0, 3.0, 15))], axis=1)
    p = make_problem(kin, t, [dict(object="o", mean=mean, var=np.full((15, 2), 1e-4), obj_p=[0.0, 0.0])],
                     settings=InferenceSettings(max_iterations=1, lambda_initial=10.0))
    res = BatchSolver().solve(p, np.zeros((15, 2)))
    assert res.iterations == 1 and not res.converged
    plan = plan_from_trajectory(p, res.q, "batch", res.seconds, {"iterations": res.iterations}, converged=res.converged)
    assert plan.success["converged"] is False and "stopped at its cap (1 iterations)" in plan.extras["verdict"]
    assert verdict(plan) == all(plan.success[k] for k in ("constraints_met", "collision_free", "within_limits"))
    full = BatchSolver(p.settings.with_(max_iterations=300)).solve(p, np.zeros((15, 2)))
    assert full.converged and full.iterations > 1


@pytest.fixture(scope="module")
def column_pick():
    """The pick-and-place skill (ground-truth demonstrations, seed 0), a new context and its 6 cm column variant,
    the column problem and its MAP plan."""
    from dbnimit import pipeline
    from dbnimit.execution import sample_contexts
    from dbnimit.execution.contexts import variants
    from dbnimit.inference.adapter import from_skill, settings_for
    from dbnimit.task import Task
    from dbnimit import tasks

    task = Task.load(tasks.path("pick_and_place"))
    runs = pipeline.demonstrate_stage(task, 4, 0, progress=False)
    skill = pipeline.skill_from(task, "pick_and_place", [r.truth for r in runs], progress=False)
    context = sample_contexts("pick_and_place", 1, seed=100)[0]
    column = dict(variants(context))["pick_and_place + column (6 cm, scenes.py)"]
    problem = from_skill(skill, column.scene(), settings=settings_for(skill, None))
    plan = pipeline.reproduce_stage(skill, column, "batch", progress=False)
    return skill, column, problem, plan


@pytest.mark.slow
def test_beside_the_column_the_map_plan_is_met_and_plans_that_miss_the_task_are_not(column_pick):
    skill, column, problem, plan = column_pick
    assert plan.success["collision_free"] and plan.success["constraints_met"] and verdict(plan)

    def judged(Q):
        return plan_from_trajectory(problem, Q, "batch", 0.0, context=column)

    offset = plan.q.copy()
    offset[40:61, 0] += 0.3           # joint 1 + 0.3 rad on slices 40-60: the effector ~10 cm off
    off = judged(offset)
    still = plan.q.copy()
    still[40:] = plan.q[40]           # the arm held still from slice 40: the box never reaches the target
    held = judged(still)
    for other in (off, held):
        if other.success["collision_free"]:
            assert not other.success["constraints_met"] and not verdict(other)
    assert held.success["outcome_predicted"] is False
    # the verdict of the MAP plan does not depend on the seed of the obstacle-free reference
    from dbnimit.inference.judge import constraint_violations
    from dbnimit.inference.seeds import _base_configuration

    causes = [v.cause for v in constraint_violations(problem, plan.q)]
    again = [v.cause for v in constraint_violations(problem, plan.q, reference_seed=_base_configuration(problem))]
    assert causes == again
    assert_allclose(plan.effector[0], judged(plan.q).effector[0])


def test_a_scene_with_an_obstacle_over_the_place_or_the_object_is_refused_naming_the_obstacle():
    from dbnimit.checks import check_room_for_the_task
    from dbnimit.errors import SceneError

    context = default_context("pick_and_place")
    check_room_for_the_task(context.with_obstacles([Sphere(center=[0.7, 0.4, 1.2], radius=0.03)], "far"), "s.yaml")
    place = context.position("target") + [0.0, 0.0, 0.04]
    with pytest.raises(SceneError, match=r"s.yaml: obstacles\[1\]: expected room for 'object' put on 'target'"):
        check_room_for_the_task(context.with_obstacles([Sphere(center=[0.7, 0.4, 1.2], radius=0.03),
                                                        Sphere(center=place + [0.03, 0, 0], radius=0.02)], "x"),
                                "s.yaml")
    with pytest.raises(SceneError, match=r"obstacles\[0\]: expected room for 'object' where it stands"):
        check_room_for_the_task(context.with_obstacles([Sphere(center=context.position("object") + [0, 0, 0.05],
                                                               radius=0.02)], "x"), "s.yaml")


def test_a_box_let_go_a_few_millimetres_into_the_table_rests_on_it():
    context = default_context("pick_and_place")
    tip = _carry(context)
    tip[8:10, 2, 3] -= 0.005           # the release 5 mm lower than standing: the box pressed 5 mm into the table
    out = _predict(context, tip)
    assert out.success is True and out.metrics["rest_error_m"] < 2.5e-3      # on the target's 2 mm plate (as simulated)


@pytest.mark.parametrize("tilt_deg, lean_deg", [(0.1, 30.0), (8.0, 30.0), (8.0, 0.0)])
def test_a_box_let_go_slightly_tilted_falls_back_about_the_edge_it_leans_to(tilt_deg, lean_deg):
    """A box let go a little tilted turns flat about its lowest edge (or corner): that edge stays where it touched
    down and the box's centre comes to rest beside it, not half a width away (the 0.1° case was 2.5 cm off)."""
    from scipy.spatial.transform import Rotation

    from dbnimit.execution.predicted import _settled

    half = np.array([0.025, 0.025, 0.1])
    lean = np.radians(lean_deg)
    axis = np.array([-np.sin(lean), np.cos(lean), 0.0])            # tilting about it leans the top along lean
    R = Rotation.from_rotvec(axis * np.radians(tilt_deg)).as_matrix()
    centre = np.array([0.4, -0.1, 0.9])
    rest, R_rest, tipped = _settled(centre, R, half, 0.75)
    assert tipped is None
    assert abs(rest[2] - 0.85) < 1e-9 and np.allclose(R_rest[:, 2], [0, 0, 1], atol=1e-9)
    corners = np.array([[x, y, -1.0] for x in (-1, 1) for y in (-1, 1)]) * half
    before = corners @ R.T + centre
    lowest = before[np.argmin(before[:, 2])]                        # where it touches down first
    after = corners @ R_rest.T + rest
    # the corner it touched down with has not slid: it is a corner of the box at rest, at the same place
    assert np.min(np.linalg.norm(after[:, :2] - lowest[:2], axis=1)) < 1e-9
    shift = np.linalg.norm(rest[:2] - centre[:2])
    assert shift < 0.2 * np.sin(np.radians(tilt_deg)) + 1e-9          # at most its height × sin(tilt)


def test_a_box_let_go_high_and_tilted_falls_where_rigid_body_physics_puts_it():
    """The predictor's fall (the scene's bodies in the simulator's world) against the same fall set up directly in
    PyBullet: a box let go 7 cm above the target, 12° tilted (a U-shape plan's release) lands where physics puts it,
    farther off than a fall straight down and a turn about its lowest edge; let go 2 mm up 3° tilted, both agree."""
    import pybullet as pb

    from dbnimit.execution.predicted import DROP_SECONDS, _settled, dropped

    context = default_context("pick_and_place")
    half = context.size("object") / 2
    top = float(context.position("target")[2] + context.size("target")[2] / 2)
    for lift, degrees, apart in ((0.07, 12.0, True), (0.002, 3.0, False)):
        R = Rotation.from_euler("x", degrees, degrees=True).as_matrix()
        centre = context.position("target") + [0.0, 0.0, float((np.abs(R) @ half)[2]) + top - 0.75 + lift]
        rest, R_rest = dropped(context, "object", centre, R, {})
        pivot, _, tipped = _settled(centre, R, half, top)
        client = pb.connect(pb.DIRECT)
        try:
            pb.setGravity(0, 0, -9.81, physicsClientId=client)
            pb.setTimeStep(1 / 240, physicsClientId=client)
            floor = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.5, 0.5, 0.05], physicsClientId=client)
            pb.createMultiBody(0, floor, basePosition=[*centre[:2], top - 0.05], physicsClientId=client)
            shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=client)
            box = pb.createMultiBody(context.spec.bodies["object"].mass, shape, basePosition=centre.tolist(),
                                     baseOrientation=Rotation.from_matrix(R).as_quat().tolist(), physicsClientId=client)
            for _ in range(int(round(DROP_SECONDS * 240))):
                pb.stepSimulation(physicsClientId=client)
            direct = np.asarray(pb.getBasePositionAndOrientation(box, physicsClientId=client)[0])
        finally:
            pb.disconnect(client)
        assert tipped is None and abs(R_rest[2, 2]) > 0.999            # on its face
        assert np.linalg.norm(rest - direct) < 2e-3
        shift, turn = np.linalg.norm(rest[:2] - centre[:2]), np.linalg.norm(pivot[:2] - centre[:2])
        if apart:
            assert shift > turn + 5e-3          # from high up it slides on beyond the turn about its edge
        else:
            assert abs(shift - turn) < 2e-3
