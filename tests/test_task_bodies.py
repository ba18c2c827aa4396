"""The rest of "a task is a file": compound bodies (in contexts, the planner's scene and PyBullet), bodies
attached to another, the inside and rests_on predicates on executions with known values, the checks before
any work, one task file for several robots, and the shipped can_into_bin task end to end."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

import dbnimit as dbn
from dbnimit import predicates
from dbnimit.errors import ConfigError, SceneError
from dbnimit.execution import default_context, sample_contexts
from dbnimit.execution.execute import Execution
from dbnimit.execution.scene_io import scene_from_dict
from dbnimit.execution.success import evaluate

WALL = 0.0625         # 1 cm of a 16 cm bin, in units of its size
BIN_PARTS = [{"center": [0.0, 0.0, -0.4375], "size": [1.0, 1.0, 0.125]},
             {"center": [0.5 - WALL / 2, 0.0, 0.0], "size": [WALL, 1.0, 1.0]},
             {"center": [-0.5 + WALL / 2, 0.0, 0.0], "size": [WALL, 1.0, 1.0]},
             {"center": [0.0, 0.5 - WALL / 2, 0.0], "size": [1.0, WALL, 1.0]},
             {"center": [0.0, -0.5 + WALL / 2, 0.0], "size": [1.0, WALL, 1.0]}]
BIN = {
    "name": "bin_task", "robot": "zora",
    "objects": [
        {"name": "can", "moving": True, "shape": "cylinder", "size": [0.05, 0.05, 0.10], "graspable": True,
         "at": {"position": [0.46, -0.17], "stands_on": "table", "range": {"x": [0.42, 0.50], "y": [-0.22, -0.12]}}},
        {"name": "bin", "shape": "compound", "size": [0.16, 0.16, 0.08], "parts": BIN_PARTS, "fixed": True,
         "avoid": True, "at": {"position": [0.47, 0.14], "stands_on": "table",
                               "range": {"x": [0.45, 0.49], "y": [0.12, 0.16]}}},
        {"name": "label", "shape": "box", "size": [0.04, 0.002, 0.03], "fixed": True, "collides": False,
         "at": {"attached_to": "bin", "position": [0.0, -0.081, 0.0]}},
    ],
    "relations": [{"object": "can", "reference": "initial", "dims": "pose"}, {"object": "bin", "reference": "initial"}],
    "layout": {"table": {"center": [0.65, 0.0], "size": [0.56, 1.2, 0.75]}},
    "start": {"effector": [0.42, 0.0, 1.2], "ik_seed": {"zora": [0.0, 0.6, 0.0, 1.2, 0.0, 0.0],
                                                         "panda": [0.0, 0.0, 0.0, -1.8, 0.0, 1.9, 0.8]}},
    "success": {"all": [{"grasped": "can"}, {"inside": {"object": "can", "of": "bin"}},
                        {"rests_on": {"object": "can", "surface": "bin"}}]},
    "demonstrator": {"demos": 3, "keyframes": [
        {"at": 0.0, "relative_to": "start"},
        {"at": 0.4, "relative_to": "can", "offset": [0.0, 0.0, 0.03], "grasp": True},
        {"at": 0.8, "relative_to": "bin", "offset": [0.0, 0.0, 0.07], "grasp": False},
        {"at": 1.0, "relative_to": "bin", "offset": [0.0, 0.0, 0.19]}]},
}


def bin_task(doc: dict | None = None) -> dbn.Task:
    return dbn.Task.from_dict(copy.deepcopy(BIN if doc is None else doc), source="bin.yaml")


def changed(path: str, value) -> dict:
    """The BIN document with ``value`` at the dotted ``path`` (list indices as numbers)."""
    d = copy.deepcopy(BIN)
    keys = path.split(".")
    node = d
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node[k]
    node[int(keys[-1]) if keys[-1].isdigit() else keys[-1]] = value
    return d


def _execution(context, objects: dict, events=()) -> Execution:
    K = len(next(iter(objects.values())))
    return Execution(task=context.task, context=context, t=np.arange(K) * 0.1, q=np.zeros((K, 6)),
                     tip=np.repeat(np.eye(4)[None], K, axis=0), objects=objects, events=list(events), collisions=[],
                     obstacle_distance=np.full(K, np.inf))


def _rows(*positions) -> np.ndarray:
    return np.c_[np.atleast_2d(positions), np.tile([0.0, 0.0, 0.0, 1.0], (len(positions), 1))]


def _verdict(context, node, ex):
    t = context.spec
    return predicates.evaluate_tree(ex, predicates.parse_tree("t.yaml", node, "success", set(t.bodies), set(t.bodies)))


# ------------------------------------------------------------------------------------------ bodies
def test_compound_body_round_trips_and_its_parts_are_the_planners_obstacles():
    task = bin_task()
    assert dbn.Task.from_dict(task.to_dict(), source=task.source) == task
    c = default_context(task)
    centre = c.position("bin")                        # the bin's frame is its centre; its bottom on the table
    assert centre[2] == pytest.approx(0.75 + 0.04)
    boxes = c.body_obstacles()
    assert len(boxes) == 5                            # only the avoided bin: its floor and four walls
    floor = boxes[0]
    assert_allclose(floor.center, centre + [0.0, 0.0, -0.035])
    assert_allclose(floor.half_extents, [0.08, 0.08, 0.005])
    assert_allclose(boxes[1].center, centre + [0.075, 0.0, 0.0])
    scene = c.scene()
    assert len(scene.obstacles) == 5 and not c.obstacles     # in the planner's scene, not built twice in PyBullet


def test_attached_body_moves_with_its_parent_in_contexts_and_scene_files():
    task = bin_task()
    for c in sample_contexts(task, 4, seed=3):
        assert_allclose(c.position("label") - c.position("bin"), [0.0, -0.081, 0.0], atol=1e-12)
    positions = [c.position("bin") for c in sample_contexts(task, 4, seed=3)]
    assert np.ptp(np.asarray(positions)[:, 0]) > 0.005                   # the bin did move between contexts
    context, _ = scene_from_dict({"task": "bin.yaml", "objects": {"can": {"position": [0.45, -0.15]},
                                                                  "bin": {"position": [0.48, 0.15]}}},
                                 source="s.yaml", task=task)
    assert_allclose(context.position("label"), context.position("bin") + [0.0, -0.081, 0.0])
    with pytest.raises(ConfigError, match=r"bin.yaml: objects\[2\].at.attached_to: expected a body declared before"):
        bin_task(changed("objects.2.at.attached_to", "lid"))
    with pytest.raises(ConfigError, match=r"objects\[2\].at.stands_on: expected no stands_on beside attached_to"):
        bin_task(changed("objects.2.at", {"attached_to": "bin", "position": [0, 0, 0], "stands_on": "table"}))


def test_compound_collides_as_its_parts_in_pybullet():
    """A ball dropped into the bin lands on its floor (its convex hull would hold it on top of the walls)."""
    from dbnimit.execution.execute import build_world
    from dbnimit.sim import World

    c = default_context(bin_task())
    with World(robot="zora") as world:
        build_world(world, c)
        world.add_sphere("ball", 0.02, c.position("bin") + [0.0, 0.0, 0.1])
        world.step(480)
        ball = world.object_pose("ball")[0]
    floor_top = 0.75 + 0.01
    assert ball[2] == pytest.approx(floor_top + 0.02, abs=2e-3)
    assert_allclose(ball[:2], c.position("bin")[:2], atol=2e-3)


def test_a_body_attached_to_a_movable_one_moves_with_it_in_pybullet():
    from dbnimit.execution.execute import build_world
    from dbnimit.sim import World

    doc = copy.deepcopy(BIN)
    doc["objects"][1].update({"fixed": False, "mass": 0.5})
    with pytest.raises(ConfigError, match=r"bin.yaml: objects\[2\].fixed: expected false for a body attached to the "
                                          r"movable 'bin'"):
        bin_task(doc)
    doc["objects"][2].update({"fixed": False, "mass": 0.01})
    c = default_context(bin_task(doc))
    offset = c.position("label") - c.position("bin")
    with World(robot="zora") as world:
        build_world(world, c)
        assert_allclose(world.object_pose("label")[0] - world.object_pose("bin")[0], offset, atol=1e-9)
        bin_id = world._body("bin").body_id
        world.client.resetBaseVelocity(bin_id, [0.0, 0.0, 2.0], [0.0, 0.0, 0.0])   # thrown up: the label follows
        world.step(30)
        (bin_now, bin_quat), label_now = world.object_pose("bin"), world.object_pose("label")[0]
    from scipy.spatial.transform import Rotation

    assert bin_now[2] > c.position("bin")[2] + 0.1                    # in the air (turning: the label pulls) ...
    assert_allclose(Rotation.from_quat(bin_quat).inv().apply(label_now - bin_now), offset, atol=1e-3)   # ... with it


# ------------------------------------------------------------------------------------- predicates
def test_inside_relative_to_the_containers_box():
    c = default_context(bin_task())
    start, centre = c.position("can"), c.position("bin")
    inside = _execution(c, {"can": _rows(start, centre + [0.01, 0.0, 0.01]), "bin": _rows(centre, centre)})
    v = _verdict(c, {"inside": {"object": "can", "of": "bin"}}, inside)
    assert v.ok and v.metrics["can_inside_error_m"] == 0.0
    # its centre inside, but the 5 cm can overhangs the 16 cm box by 1 cm at x = 0.065
    overhang = _execution(c, {"can": _rows(start, centre + [0.065, 0.0, 0.0]), "bin": _rows(centre, centre)})
    v = _verdict(c, {"inside": {"object": "can", "of": "bin"}}, overhang)
    assert not v.ok and v.metrics["can_inside_error_m"] == pytest.approx(0.065 + 0.025 - 0.08)
    never_moved = _execution(c, {"can": _rows(start, start), "bin": _rows(centre, centre)})
    v = _verdict(c, {"inside": {"object": "can", "of": "bin"}}, never_moved)
    assert not v.ok and v.failed_by == ["inside"] and "can not inside bin" in v.failed[0]
    # relative to the bin as it ends: a bin moved 10 cm takes the region along
    moved = centre + [0.1, 0.0, 0.0]
    ex = _execution(c, {"can": _rows(start, moved), "bin": _rows(centre, moved)})
    assert _verdict(c, {"inside": {"object": "can", "of": "bin"}}, ex).ok
    with pytest.raises(ConfigError, match=r"t.yaml: success.inside.of: expected an object with a body"):
        _verdict(c, {"inside": {"object": "can", "of": "can"}}, ex)


def test_rests_on_needs_the_footprint_and_a_move():
    c = default_context(bin_task())
    start, centre = c.position("can"), c.position("bin")
    on_floor = centre + [0.0, 0.0, -0.04 + 0.01 + 0.05]            # the can's bottom on the bin's floor
    ex = _execution(c, {"can": _rows(start, on_floor), "bin": _rows(centre, centre)})
    v = _verdict(c, {"rests_on": {"object": "can", "surface": "bin", "tolerance": 1e-6}}, ex)
    assert v.ok and v.metrics["rest_error_m"] == pytest.approx(0.0, abs=1e-9)
    # the start: resting on the table, which is 1 cm below the floor's height: the old height test passed it
    still = _execution(c, {"can": _rows(start, start), "bin": _rows(centre, centre)})
    v = _verdict(c, {"rests_on": {"object": "can", "surface": "bin"}}, still)
    assert not v.ok and v.failed_by == ["rests_on"] and "can not over bin" in v.failed[0]
    v = _verdict(c, {"rests_on": {"object": "can", "surface": "table"}}, still)
    assert not v.ok and v.failed_by == ["rests_on"] and "did not move" in v.failed[0]
    assert _verdict(c, {"rests_on": {"object": "can", "surface": "table", "moved": 0.0}}, still).ok
    # its centre over a wall: the wall's top (7 cm above the floor's) is the surface there
    on_wall = centre + [0.075, 0.0, 0.04 + 0.05]
    wall = _execution(c, {"can": _rows(start, on_wall), "bin": _rows(centre, centre)})
    assert _verdict(c, {"rests_on": {"object": "can", "surface": "bin", "tolerance": 0.01}}, wall).ok
    v = _verdict(c, {"rests_on": {"object": "can", "surface": "bin", "tolerance": 0.01}},
                 _execution(c, {"can": _rows(start, on_floor + [0.0, 0.0, 0.07]), "bin": _rows(centre, centre)}))
    assert not v.ok and v.metrics["rest_error_m"] == pytest.approx(0.07)      # in the bin, 7 cm above its floor
    v = _verdict(c, {"rests_on": {"object": "can", "surface": "table"}},
                 _execution(c, {"can": _rows(start, [1.2, 0.0, 0.8]), "bin": _rows(centre, centre)}))
    assert not v.ok and "not over table (27.0 cm beside it)" in v.failed[0]


def test_outcome_names_the_failed_predicates():
    c = default_context(bin_task())
    start, centre = c.position("can"), c.position("bin")
    ex = _execution(c, {"can": _rows(start, start), "bin": _rows(centre, centre), "label": _rows(centre, centre)})
    outcome = evaluate(ex)
    assert not outcome.success
    assert [f["predicate"] for f in outcome.failures()] == ["grasped", "inside", "rests_on"]
    assert outcome.failures()[0] == {"predicate": "grasped", "what": "grasp of can"}


# ------------------------------------------------------------------------------------------ checks
@pytest.mark.parametrize("path, value, match", [
    ("objects.0.at.position", [0.36, -0.17], r"bin.yaml: objects\[0\].at.position: expected 'can' on the table "
                                             r"\(x from 0.37 to 0.93 m\), got its footprint reaching x = 0.335"),
    ("objects.0.at.range", {"x": [0.38, 0.50]}, r"objects\[0\].at.range: expected 'can' on the table .* "
                                                r"\(a corner of at.range\)"),
    ("objects.1.size", [0.05, 0.05, 0.08], r"objects\[1\].parts: expected 'bin' with room for 'can' inside \(success: "
                                           r"inside\), got an inside of 4.4 x 4.4 cm for 'can' of 5.0 x 5.0 cm"),
    ("objects.0.at.position", [0.54, 0.14], r"objects\[1\].at.position: expected 'bin' clear of 'can', got them "
                                            r"overlapping by 2.5 cm"),
    ("demonstrator.keyframes.1.offset", [0.0, 0.0, 0.15], r"demonstrator.keyframes\[1\].offset: expected the tool "
                                                          r"within 2 cm of 'can'.s body where the gripper closes, got "
                                                          r"it 10.0 cm outside"),
    ("objects.0.size", [0.05, 0.06, 0.10], r"objects\[0\].size: expected equal x and y sizes for a cylinder"),
    ("objects.0.size_range", {"x": [0.04, 0.06]}, r"objects\[0\].size_range.x: expected no x range for a cylinder"),
    ("objects.1.parts.0.center", [0.0, 0.0, -0.45], r"objects\[1\].parts\[0\]: expected a part inside the body's box"),
    ("objects.1.parts", [], r"objects\[1\].parts: expected a list of boxes"),
    ("objects.0.parts", BIN_PARTS, r"objects\[0\].parts: expected no parts unless shape: compound"),
    ("start.ik_seed", [0.0] * 7, r"bin.yaml: start.ik_seed: expected 6 joint angles for robot 'zora'"),
    ("start.ik_seed", {"zora": [0.0] * 6, "panda": [0.0] * 6},
     r"bin.yaml: start.ik_seed.panda: expected 7 joint angles for robot 'panda'"),
    ("start.ik_seed", {"r2d2": [0.0] * 6}, r"start.ik_seed.r2d2: expected a robot name"),
])
def test_checks_before_any_work_name_file_and_field(path, value, match):
    with pytest.raises(ConfigError, match=match):
        bin_task(changed(path, value))


def test_a_solid_container_has_no_inside_and_the_fixed_files_pass():
    doc = changed("objects.1.shape", "box")
    del doc["objects"][1]["parts"]
    with pytest.raises(ConfigError, match=r"objects\[1\].size: .*'bin' is solid"):
        bin_task(doc)
    assert bin_task().bodies["bin"].parts            # the compound passes every check
    for name in ("pick_and_place", "pouring", "whiteboard", "can_into_bin"):
        dbn.Task.load(name)


def test_a_zora_seed_on_panda_fails_at_load_naming_the_file(tmp_path):
    path = tmp_path / "panda_bin.yaml"
    doc = changed("robot", "panda")
    doc["start"]["ik_seed"] = [0.0, 0.6, 0.0, 1.2, 0.0, 0.0]
    import yaml

    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match=rf"{path}: start.ik_seed: expected 7 joint angles for robot 'panda'"):
        dbn.Task.load(path)


def test_scene_with_a_start_word_is_a_clear_error():
    with pytest.raises(SceneError, match=r"start_q: expected joint angles or None, got 'default'; the task's start"):
        dbn.Scene(objects={"a": [0.0, 0.0, 0.0]}, start_q="default")


# ------------------------------------------------------------------------------------------ robots
def test_one_file_for_several_robots():
    task = bin_task()
    assert task.start.ik_seed == (0.0, 0.6, 0.0, 1.2, 0.0, 0.0)           # the task's robot's
    panda = task.for_robot("panda")
    assert panda.robot == "panda" and panda.start.ik_seed == (0.0, 0.0, 0.0, -1.8, 0.0, 1.9, 0.8)
    assert task.for_robot("xarm6").start.ik_seed is None                 # none given: its profile seeds it
    assert dbn.Task.from_dict(panda.to_dict()).start.ik_seed == panda.start.ik_seed
    from dbnimit.execution.contexts import home_q

    from dbnimit import robots

    q = home_q(task, "panda")                     # IK from the file's panda seed reaches the start effector
    assert_allclose(robots.load("panda").fk(q)[:3, 3], task.start.effector, atol=2e-3)


def test_robot_option_is_checked_before_any_work(tmp_path, run_cli):
    _cli = run_cli                        # the command line in this process (conftest.py)
    out = _cli("learn", "can_into_bin", tmp_path, "-o", tmp_path / "s.npz", "--robot", "r2d2")
    assert out.returncode == 2 and "--robot: expected one of" in out.stderr and "got 'r2d2'" in out.stderr


@pytest.mark.slow
def test_can_into_bin_end_to_end_on_zora_and_panda_in_new_contexts(tmp_path, run_cli):
    """The shipped task: demonstrate (4), learn, reproduce and simulate in a random context on Zora, and on the
    Panda from the same file with --robot; every output names its robot; a plan without a grasp names what failed."""
    _cli = run_cli                        # the command line in this process (conftest.py)
    from dbnimit.execution.scene_io import save_scene

    assert _cli("demonstrate", "can_into_bin", "-o", tmp_path / "demos", "--demos", "4").returncode == 0
    for k, c in enumerate(sample_contexts("can_into_bin", 1, seed=100)):
        save_scene(tmp_path / f"scene{k}.yaml", c)
    for robot in ("zora", "panda"):
        learned = _cli("learn", "can_into_bin", tmp_path / "demos", "-o", tmp_path / f"{robot}.npz", "--robot", robot)
        assert learned.returncode == 0, learned.stderr
        assert f"can_into_bin for {robot}" in learned.stdout
        for k in range(1):
            plan = tmp_path / f"{robot}{k}.plan.npz"
            made = _cli("reproduce", tmp_path / f"{robot}.npz", "--scene", tmp_path / f"scene{k}.yaml", "-o", plan)
            assert made.returncode == 0 and f"reproduce: {robot}," in made.stdout, made.stderr
            ran = _cli("simulate", plan, "--scene", tmp_path / f"scene{k}.yaml", "--json", tmp_path / f"{robot}{k}.json")
            assert ran.returncode == 0, ran.stdout + ran.stderr
            assert json.loads((tmp_path / f"{robot}{k}.json").read_text())["failed"] == []
    from dbnimit.execution.plan_io import load_plan, save_plan

    p = load_plan(tmp_path / "zora0.plan.npz")
    p.extras["grasp"] = np.zeros(len(p.t))
    save_plan(tmp_path / "nograsp.npz", p)
    ran = _cli("simulate", tmp_path / "nograsp.npz", "--scene", tmp_path / "scene0.yaml", "--json", tmp_path / "no.json")
    assert ran.returncode == 1 and "failed grasped: grasp of can; failed inside: can not inside bin" in ran.stdout
    failed = json.loads((tmp_path / "no.json").read_text())["failed"]
    assert [f["predicate"] for f in failed] == ["grasped", "inside", "rests_on"]


def test_demo_takes_a_task_file_and_checks_it_before_any_work(tmp_path):
    import argparse

    import yaml

    from dbnimit.commands import demo

    parser = argparse.ArgumentParser()
    demo.add_arguments(parser)
    doc = copy.deepcopy(BIN)
    del doc["demonstrator"]
    path = tmp_path / "no_demonstrator.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match=rf"{path}: demonstrator: expected how to demonstrate the task"):
        demo.check_options(parser.parse_args([str(path)]))
    with pytest.raises(ConfigError, match="unknown task 'juggling'"):
        demo.check_options(parser.parse_args(["juggling"]))
    demo.check_options(parser.parse_args(["can_into_bin", "--robot", "panda"]))    # a shipped task file on the Panda


def test_a_scene_file_with_a_body_off_the_table_edge_is_refused_before_inference():
    from types import SimpleNamespace

    from dbnimit.checks import check_scene

    task = bin_task()
    skill = SimpleNamespace(task=task, relations=[])
    objects = {"can": {"position": [0.45, -0.15]}, "bin": {"position": [0.48, 0.15]}}
    context, start = scene_from_dict({"task": "bin.yaml", "objects": objects}, source="s.yaml", task=task)
    check_scene(skill, context, start, "s.yaml")
    objects["can"] = {"position": [0.38, -0.15]}                      # its 5 cm footprint reaches x = 0.355
    context, start = scene_from_dict({"task": "bin.yaml", "objects": objects}, source="s.yaml", task=task)
    with pytest.raises(SceneError, match=r"s.yaml: objects.can.position: expected 'can' on the table \(x from 0.37 "
                                         r"to 0.93 m\), got its footprint reaching x = 0.355 m"):
        check_scene(skill, context, start, "s.yaml")
