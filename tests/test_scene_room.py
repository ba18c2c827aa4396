"""Scenes that are solvable, or a clear refusal (issue 20, item 4): the bench's drawn spheres keep off the pick, the
place and the task's work; the obstacle variants placed for another robot keep their meaning; a scene without room
for the task is refused before solving, naming the obstacle and why."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from dbnimit.bench import _path_spheres as ps
from dbnimit.errors import SceneError
from dbnimit.execution import default_context, sample_contexts
from dbnimit.bench._shipped import OBJECT_HALF
from dbnimit.execution.contexts import variants
from dbnimit.scene import Sphere


def _column_gap(center: np.ndarray, radius: float, box_centre: np.ndarray, half: np.ndarray, over: float) -> float:
    """Distance (m) of a sphere's surface to the upright column over a box: the box's footprint from its bottom to
    ``over`` m above its top (computed here, apart from the code under test)."""
    lo = box_centre - half
    hi = box_centre + half + np.array([0.0, 0.0, over])
    return float(np.linalg.norm(np.maximum(np.maximum(lo - center, center - hi), 0.0))) - radius


def _pick_and_place_path(context, L: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """A straight-line effector path (L, 3) start → down on the object → up, across → down on the place → up, and
    the grasp probability (L,) closed between the two: the path goes straight over the pick and the place."""
    pick = context.position("object")
    place = context.position("target") + np.array([0.0, 0.0, OBJECT_HALF[2]])
    up = np.array([0.0, 0.0, 0.15])
    points = np.array([[0.42, 0.0, 1.0], pick + up, pick, pick + up, place + up, place, place + up])
    knots = np.array([0.0, 0.15, 0.3, 0.4, 0.6, 0.7, 0.85]) * (L - 1)
    s = np.arange(L, dtype=float)
    path = np.stack([np.interp(s, knots, points[:, a]) for a in range(3)], axis=1)
    grasp = ((s >= knots[2]) & (s < knots[5])).astype(float)
    return path, grasp


def test_a_drawn_sphere_never_lies_over_the_pick_or_the_place():
    over_somewhere = False
    for k, context in enumerate(sample_contexts("pick_and_place", 4, seed=3)):
        path, grasp = _pick_and_place_path(context)
        R = np.repeat(np.eye(3)[None], len(path), axis=0)
        work = ps.work_slices(context, path, R, grasp)
        assert work[30] and work[70] and not work[50]             # grasp and release are work, mid-transport not
        boxes = [b for b, w in zip(ps.carried_boxes(context, path, R, grasp), work) if w and b is not None]
        pick, place = context.position("object"), context.position("target") + np.array([0.0, 0.0, OBJECT_HALF[2]])
        for seed in range(6):
            rng = np.random.default_rng([k, seed])
            spheres = ps.draw_spheres(path, ps.keep_out(context), np.zeros((0, 3)), np.zeros(0), 0.04, 2, rng,
                                      work=work, work_centers=path[work], work_radii=np.zeros(int(work.sum())),
                                      work_bodies=boxes)
            for s in spheres:
                for centre in (pick, place):      # 2 cm beside, 10 cm over, plus the 2 cm clearance
                    assert _column_gap(s.center, s.radius, centre, OBJECT_HALF + [0.02, 0.02, 0], 0.10) >= 0.02 - 1e-9
                assert np.min(np.linalg.norm(path[work] - s.center, axis=1)) >= s.radius + ps.OBJECT_CLEARANCE
            # the same draws without the rules: would some of them have been over the pick or the place?
            free = ps.draw_spheres(path, [], np.zeros((0, 3)), np.zeros(0), 0.04, 2, np.random.default_rng([k, seed]))
            over_somewhere |= any(_column_gap(s.center, s.radius, c, OBJECT_HALF, 0.10) < 0 for s in free
                                  for c in (pick, place))
    assert over_somewhere


def test_no_sphere_can_be_drawn_when_the_task_works_everywhere():
    context = default_context("pick_and_place")
    path, grasp = _pick_and_place_path(context)
    with pytest.raises(SceneError, match="no free slice"):
        ps.draw_spheres(path, [], np.zeros((0, 3)), np.zeros(0), 0.04, 1, np.random.default_rng(0),
                        work=np.ones(len(path), bool))


def _horizontal_gap_to_path(obstacles, a: np.ndarray, b: np.ndarray) -> float:
    """The smallest horizontal distance (m) of the obstacles' surfaces (spheres) to the segment a–b."""
    from dbnimit.execution.clutter import segment_distance_2d

    return min(float(segment_distance_2d(np.asarray(o.center)[None, :2], a[:2], b[:2])[0]) - o.radius
               for o in obstacles)


@pytest.mark.parametrize("robot", ["panda", "xarm6"])
def test_a_variant_placed_for_another_robot_keeps_its_meaning(robot):
    from dbnimit.execution.obstacle_layouts import _home_gap
    from dbnimit.execution.reach import robot_reach
    from dbnimit.geometry import distances

    context = sample_contexts("pick_and_place", 1, seed=100)[0]
    own, zora = robot_reach(context, robot), robot_reach(context, "zora")
    assert own.sideways > zora.sideways + 0.02            # these hands reach farther sideways than Zora's
    here, there = dict(variants(context)), dict(variants(context, robot=robot))
    pick, place = context.position("object"), context.position("target")
    for label in here:
        if "column" in label:  # the same room between the hand and the column, beyond the path away from the base
            gap_zora = _horizontal_gap_to_path(here[label].obstacles, pick, place) - zora.sideways
            gap_robot = _horizontal_gap_to_path(there[label].obstacles, pick, place) - own.sideways
            assert gap_robot == pytest.approx(gap_zora, abs=2e-3)
            mid = 0.5 * (pick + place)
            assert np.dot(np.asarray(there[label].obstacles[0].center)[:2] - mid[:2], (mid - own.base)[:2]) > 0
        if "U-shape" in label:  # the robot's start keeps at least Zora's gap; the hand keeps its room at the place
            assert _home_gap(own, list(there[label].obstacles)) >= _home_gap(zora, list(here[label].obstacles)) - 1e-3
            top = context.position("target") + [0.0, 0.0, 0.04]
            room = lambda obs, r: float(np.min(distances(list(obs), top[None, :])[0])) - r.sideways  # noqa: E731
            assert room(there[label].obstacles, own) >= room(here[label].obstacles, zora) - 0.03
    board = sample_contexts("whiteboard", 1, seed=100)[0]
    patch_zora, patch_robot = dict(variants(board))["whiteboard + forbidden patch"], \
        dict(variants(board, robot=robot))["whiteboard + forbidden patch"]
    # the forbidden box shrinks by how much farther the hand reaches (its narrower side), so the sponge keeps its gap
    shrink = np.asarray(patch_zora.obstacles[0].half_extents[:2]) - np.asarray(patch_robot.obstacles[0].half_extents[:2])
    assert shrink == pytest.approx(np.full(2, np.min(own.hand - zora.hand)), abs=1e-6)
    assert patch_robot.forbidden == patch_zora.forbidden          # the patch itself is the same


def test_a_scene_without_room_for_the_task_is_refused_naming_the_obstacle():
    from dbnimit.checks import APPROACH_ROOM_M, check_room_for_the_task
    from dbnimit.execution.contexts import home_q

    context = default_context("pick_and_place")
    top = context.position("object") + np.array([0.0, 0.0, OBJECT_HALF[2]])
    clear = Sphere(center=top + [0.0, 0.0, APPROACH_ROOM_M + 0.05], radius=0.03)     # 2 cm above the room
    check_room_for_the_task(context.with_obstacles([clear], "x"), "s.yaml")
    hovering = Sphere(center=top + [0.0, 0.0, 0.06], radius=0.03)                     # 3 cm over the box, apart
    with pytest.raises(SceneError, match=r"s.yaml: obstacles\[1\]: expected room for 'object' where it stands .* "
                                         r"got a sphere [0-9.]+ cm into the room the gripper needs .*cannot be done"):
        check_room_for_the_task(context.with_obstacles([clear, hovering], "x"), "s.yaml")
    q = home_q("pick_and_place", "xarm6")
    from dbnimit import robots

    tip = robots.load("xarm6").fk(q)[:3, 3]
    around = context.with_obstacles([clear, Sphere(center=tip, radius=0.03)], "x")
    check_room_for_the_task(around, "s.yaml")                              # no robot given: the start is not checked
    with pytest.raises(SceneError, match=r"obstacles\[1\]: expected the robot's start configuration clear of it, got "
                                         r"a sphere [0-9.]+ cm into xarm6's collision sphere"):
        check_room_for_the_task(around, "s.yaml", "xarm6", q)


def test_the_pipeline_refuses_before_solving(monkeypatch):
    from dbnimit import pipeline, reproduction

    def never(*args, **kwargs):
        raise AssertionError("solved a scene that should have been refused")

    monkeypatch.setattr(reproduction, "reproduce", never)
    context = default_context("pick_and_place")
    over = context.position("target") + np.array([0.0, 0.0, 0.12])             # over the place, 4 cm above the box
    skill = SimpleNamespace(task=SimpleNamespace(robot="zora"), grasp=None)
    with pytest.raises(SceneError, match=r"obstacles\[0\]: expected room for 'object' put on 'target'"):
        pipeline.reproduce_stage(skill, context.with_obstacles([Sphere(center=over, radius=0.02)], "x"),
                                 progress=False)
