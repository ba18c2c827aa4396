"""The table in the planner's collision model (Scene ``supports``): an obstacle of the arm's own spheres, not of the
object the arm carries (it stands on the table at the grasp and the release); the support's cheap broad phase
against plain distances; the task's table reaching the planner's scene; the simulator's ``no_contact: table``."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from dbnimit import robots
from dbnimit.errors import ConfigError, SceneError
from dbnimit.factors.obstacle import clearance, exact_clearance, hand_spheres, support_free
from dbnimit.geometry import arrays_of, distances
from dbnimit.inference.carried import CarriedBody, covering_spheres, with_carried
from dbnimit.inference.judge import sweep
from dbnimit.inference.kinematics import ChainKinematics
from dbnimit.inference.obstacles import make_obstacle
from dbnimit.inference.problem import make_problem
from dbnimit.inference.settings import InferenceSettings
from dbnimit.scene import Box, Scene, Sphere

ZORA = ChainKinematics(robots.load("zora"))
L = 12
GRASP = np.r_[np.zeros(4), np.ones(5), np.zeros(3)]     # held at slices 4 … 8
Q0 = np.array([0.0, 1.3, 0.0, 1.5, 0.0, 0.0])       # the tool pointing down, the held box below the hand
BOX = CarriedBody("object", ((np.zeros(3), np.array([0.02, 0.02, 0.04])),))


def _table_at(xy: np.ndarray, top: float, half: float = 0.08) -> Box:
    """A table of footprint ±``half`` about ``xy`` with its top at height ``top``."""
    return Box(center=[xy[0], xy[1], top - 0.3], half_extents=[half, half, 0.3])


def _problem(table: Box, support: bool = True):
    tip = ZORA.evaluate(Q0[None]).p[0]
    R = ZORA.evaluate(Q0[None]).R[0]
    obj = tip + R @ [0.0, 0.0, 0.05]
    relations = [{"object": "object", "dims": "pose", "mean": np.tile(np.r_[tip - obj, 0, 0, 0], (L, 1)),
                  "var": np.full((L, 6), 1e-6), "obj_p": obj, "obj_R": R, "rot_mean": np.tile([0, 0, 0, 1.0], (L, 1))}]
    obstacle = replace(make_obstacle(table, 3, "table"), support=support)
    problem = make_problem(ZORA, np.linspace(0, 3, L), relations=relations, obstacles=[obstacle],
                           settings=InferenceSettings(obstacle_margin=0.02), grasp=GRASP)
    return with_carried(problem, BOX), obj


def _lowest(problem, q: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The held box's centre (xy), its cover's lowest point and the lowest robot sphere above its footprint."""
    centres, radii, S = problem.kin.centers(q[None])[0], problem.kin.sphere_radii, ZORA.robot_spheres
    xy = centres[S:, :2].mean(axis=0)
    above = np.all(np.abs(centres[:S, :2] - xy) < 0.08 + radii[:S, None], axis=1)
    return xy, float((centres[S:, 2] - radii[S:]).min()), float((centres[:S, 2] - radii[:S])[above].min())


def test_the_table_counts_for_the_arm_and_not_for_the_box_it_carries():
    Q = np.tile(Q0, (L, 1))
    probe, _ = _problem(Box(center=[5.0, 5.0, 5.0], half_extents=[0.1, 0.1, 0.1]))
    S = ZORA.robot_spheres
    xy, carried_low, arm_low = _lowest(probe, Q0)
    assert carried_low < arm_low - 0.04                 # the held box hangs below the hand
    # the table top between them: inside the held box's cover, clear of every robot sphere
    table = _table_at(xy, (carried_low + arm_low) / 2)
    problem, _ = _problem(table)
    free = support_free(problem)                        # without slices: the carried object's spheres only
    C = len(problem.kin.sphere_radii) - problem.carried[2]   # the carried object's spheres come last (after the fingers')
    assert free.shape == (1, len(problem.kin.sphere_radii)) and free[0, C:].all() and not free[0, :C].any()
    d = clearance(problem, problem.kin.centers(Q), idx=np.arange(L))
    assert np.isinf(d[:, C:]).all() and d[:, :C].min() > 0.0
    as_obstacle, _ = _problem(table, support=False)     # the same box as a plain obstacle: the held box is in it
    held = clearance(as_obstacle, as_obstacle.kin.centers(Q), idx=np.arange(L)).min(axis=(1, 2))
    assert np.all(held[4:9] < 0.0) and np.all(held[:4] > 0.0)
    assert sweep(problem, Q).min_clearance > 0.0 > sweep(as_obstacle, Q).min_clearance
    # a table 1 cm above the lowest robot sphere: the table's obstacle rows and the collision check see the arm in it
    high, _ = _problem(_table_at(xy, arm_low + 0.01))
    rows = high.slice_residuals(Q)[0][:, high.groups()["obstacle:table"]].max(axis=1)
    # except the hand from support_window (10 % of 11 intervals: one slice) before the grasp (slice 4) to one slice
    # after the release (slice 9): it reaches down to what stands on the table and holds it there
    near = (np.arange(L) >= 3) & (np.arange(L) <= 10)
    hand = hand_spheres(high.kin)
    assert hand[:S].any() and hand[S:].all()
    assert np.all(rows[~near] > 1.0) and np.all(rows[near] == 0.0)
    assert sweep(high, Q).min_clearance < 0.0
    narrow = replace(high, settings=high.settings.with_(support_window=0.0))
    rows = narrow.slice_residuals(Q)[0][:, narrow.groups()["obstacle:table"]].max(axis=1)
    assert np.all(rows[GRASP < 0.5] > 1.0) and np.all(rows[GRASP >= 0.5] == 0.0)


def test_the_support_broad_phase_is_exact_where_near_and_a_lower_bound_elsewhere():
    tip = ZORA.evaluate(Q0[None]).p[0]
    problem, _ = _problem(_table_at(tip[:2], tip[2] - 0.1, half=0.4))
    rng = np.random.default_rng(3)
    Q = Q0 + rng.uniform(-1.2, 1.2, size=(300, ZORA.n))
    C = problem.kin.centers(Q)
    fast = clearance(problem, C)
    full = distances(arrays_of(problem.obstacles), C)[0] - problem.kin.sphere_radii[:, None]
    counted = ~support_free(problem)[..., None]
    near = (full < exact_clearance(problem)) & counted
    assert near.sum() > 100 and (full < 0).any()
    np.testing.assert_allclose(fast[near], full[near], atol=1e-12)
    far = ~near & counted
    assert np.all(fast[far] <= full[far] + 1e-12) and np.all(fast[far] >= exact_clearance(problem) - 0.1)


def test_the_tasks_table_reaches_the_planners_scene_and_can_be_left_out():
    from dbnimit.execution import sample_contexts

    context = sample_contexts("pick_and_place", 1, seed=3)[0]
    scene = context.scene()
    (table,) = scene.supports
    top = context.spec.layout.table.top
    assert table.center[2] + table.half_extents[2] == pytest.approx(top)
    assert np.all(context.position("object")[2] >= top - 1e-9)     # the box stands on it
    with pytest.raises(SceneError, match=r"supports\[0\]: expected a Box"):
        Scene(supports=[Sphere(center=[0, 0, 0.7], radius=0.1)])
    with pytest.raises(ConfigError, match="supports"):
        InferenceSettings(supports="yes")


def test_no_contact_with_the_table_fails_a_run_that_pressed_on_it():
    from dbnimit.predicates import no_contact

    p = no_contact.parse("task.yaml", {"with": "table"}, "success[1].no_contact", set(), {"object"})
    pressed = SimpleNamespace(body_distance={"table": np.array([0.05, -0.002, 0.03])})
    clear = SimpleNamespace(body_distance={"table": np.array([0.05, 0.004, 0.03])})
    assert no_contact.measure(pressed, p).failed == ["touched table"]
    assert no_contact.measure(clear, p).ok
    with pytest.raises(ConfigError, match="table"):
        no_contact.parse("task.yaml", {"with": "tabel"}, "success[1].no_contact", set(), {"object"})


def test_an_obstacle_of_the_arm_only_does_not_count_for_the_carried_object():
    """``avoid: arm`` (the glass the bottle pours into): an obstacle of the robot's spheres, not of the carried ones."""
    Q = np.tile(Q0, (L, 1))
    probe, _ = _problem(Box(center=[5.0, 5.0, 5.0], half_extents=[0.1, 0.1, 0.1]))
    S = ZORA.robot_spheres
    xy, carried_low, arm_low = _lowest(probe, Q0)
    glass = _table_at(xy, arm_low + 0.01)             # its top above the lowest robot sphere, around the held box
    problem, _ = _problem(glass, support=False)
    problem.obstacles[0] = replace(problem.obstacles[0], carried_free=True)
    d = clearance(problem, problem.kin.centers(Q), idx=np.arange(L))
    C = len(problem.kin.sphere_radii) - problem.carried[2]   # the carried object's spheres come last (after the fingers')
    assert np.isinf(d[:, C:]).all() and d[:, :S].min() < 0.0
    as_obstacle, _ = _problem(glass, support=False)
    assert clearance(as_obstacle, as_obstacle.kin.centers(Q), idx=np.arange(L))[4:9, S:].min() < 0.0


def test_a_task_body_marked_avoid_arm_reaches_the_scene_as_an_arm_obstacle():
    import yaml

    from dbnimit import tasks
    from dbnimit.execution import sample_contexts
    from dbnimit.task import Task

    text = open(tasks.path("pouring")).read()
    assert "avoid: true " in text                     # the shipped glass: an obstacle of the arm and of the bottle
    shipped = sample_contexts("pouring", 1, seed=3)[0]
    assert not shipped.scene().arm_obstacles
    assert any(np.allclose(o.center[:2], shipped.position("glass")[:2]) for o in shipped.scene().obstacles)
    context = sample_contexts(Task.from_dict(yaml.safe_load(text.replace("avoid: true ", "avoid: arm "))), 1, seed=3)[0]
    scene = context.scene()
    assert len(scene.arm_obstacles) == 1 and not any(o is scene.arm_obstacles[0] for o in scene.obstacles)
    assert np.allclose(scene.arm_obstacles[0].center[:2], context.position("glass")[:2])
    with pytest.raises(ConfigError, match=r"glass.*avoid|avoid.*arm"):
        Task.from_dict(yaml.safe_load(text.replace("avoid: true ", "avoid: sometimes ")))
