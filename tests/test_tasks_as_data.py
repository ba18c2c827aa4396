"""Tasks as data: the task file's simulator sections (schema errors named), contexts built from them, each
success predicate on executions with known values, the bodies PyBullet builds, the keyframe demonstrator,
scene files of any task and the recording fixes."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

import dbnimit as dbn
from dbnimit import predicates
from dbnimit.errors import ConfigError, SceneError
from dbnimit.execution import default_context, sample_contexts
from dbnimit.execution.contexts import simulated_tasks, with_variant
from dbnimit.execution.execute import Execution

CUP = {
    "name": "stack_cup", "robot": "zora",
    "objects": [
        {"name": "cup", "moving": True, "shape": "cylinder", "size": [0.05, 0.05, 0.08], "mass": 0.1,
         "graspable": True, "at": {"position": [0.46, -0.17], "stands_on": "table",
                                   "range": {"x": [0.42, 0.50], "y": [-0.22, -0.12]}}},
        {"name": "saucer", "shape": "cylinder", "size": [0.12, 0.12, 0.01], "fixed": True,
         "at": {"position": [0.47, 0.14], "stands_on": "table"}},
    ],
    "relations": [{"object": "cup", "reference": "initial", "dims": "pose"},
                  {"object": "saucer", "reference": "initial"}],
    "layout": {"table": {"center": [0.65, 0.0], "size": [0.56, 1.2, 0.75]}},
    "start": {"effector": [0.42, 0.0, 1.2], "ik_seed": [0.0, 0.6, 0.0, 1.2, 0.0, 0.0]},
    "success": {"metric": "cup_error_m", "all": [
        {"no_contact": "obstacles"}, {"grasped": "cup"},
        {"within": {"object": "cup", "of": "saucer", "distance": 0.02, "axes": "xy"}},
        {"rests_on": {"object": "cup", "surface": "saucer"}}]},
    "demonstrator": {"demos": 3, "duration": [8.0, 10.0], "keyframes": [
        {"at": 0.0, "relative_to": "start"},
        {"at": 0.3, "relative_to": "cup", "offset": [0.0, 0.0, 0.02]},
        {"at": 0.4, "relative_to": "cup", "offset": [0.0, 0.0, 0.02], "grasp": True},
        {"at": 0.7, "relative_to": "saucer", "offset": [0.0, 0.0, 0.068]},
        {"at": 0.8, "relative_to": "saucer", "offset": [0.0, 0.0, 0.068], "grasp": False},
        {"at": 1.0, "relative_to": "saucer", "offset": [0.0, 0.0, 0.15]}]},
}


def cup_task(**changes) -> dbn.Task:
    d = copy.deepcopy(CUP)
    d.update(changes)
    return dbn.Task.from_dict(d, source="cup.yaml")


def _bad(path: str, value, match: str):
    """The CUP document with ``value`` at the dotted ``path`` (list indices as numbers) must fail naming it."""
    d = copy.deepcopy(CUP)
    keys = path.split(".")
    node = d
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node[k]
    last = keys[-1]
    if value is KeyError:
        del node[int(last) if last.isdigit() else last]
    else:
        node[int(last) if last.isdigit() else last] = value
    with pytest.raises(ConfigError, match=match):
        dbn.Task.from_dict(d, source="cup.yaml")


@pytest.mark.parametrize("path, value, match", [
    ("objects.0.shape", "cone", r"cup.yaml: objects\[0\].shape: expected 'box' or 'cylinder'"),
    ("objects.0.size", [0.05, -1, 0.08], r"cup.yaml: objects\[0\].size: expected 3 positive"),
    ("objects.0.size", KeyError, r"cup.yaml: objects\[0\].size: expected the body's size"),
    ("objects.0.at", KeyError, r"cup.yaml: objects\[0\].at: expected where the object stands"),
    ("objects.0.at", {"position": [0.4, 0.1], "stands_on": "floor"}, r"objects\[0\].at.stands_on: expected 'table'"),
    ("objects.0.at", {"position": [0.4, 0.1, 0.8], "range": {"x": [0.5, 0.4]}}, r"objects\[0\].at.range.x: expected \[low, high\]"),
    ("objects.0.at", {"position": [0.4, 0.1, 0.8], "range": {"w": [0, 1]}}, r"objects\[0\].at.range.w: unknown key"),
    ("objects.0.colour", [2, 0, 0], r"objects\[0\].colour: expected red, green, blue"),
    ("objects.1.graspable", True, r"objects\[1\].graspable: expected false for a fixed body"),
    ("objects.0.mesh", "cup.obj", r"objects\[0\].mesh: expected no mesh unless shape: mesh"),
    ("objects.0.frame_of", {"object": "cup"}, r"objects\[0\].shape: expected no geometry beside frame_of"),
    ("layout.table", KeyError, r"cup.yaml: layout.table: expected a table"),
    ("start.effector", [0.4, 0.0], r"cup.yaml: start.effector: expected 3 finite numbers"),
    ("success.all.1", {"grasped": "mug"}, r"success.all\[1\].grasped.object: expected an object with a body"),
    ("success.all.2", {"within": {"object": "cup", "of": "saucer"}}, r"success.all\[2\].within.distance: expected"),
    ("success.all.2", {"near": {"object": "cup"}}, r"success.all\[2\].near: unknown predicate; expected all, any or one of"),
    ("success.all.3", {"rests_on": {"object": "cup", "surface": "cup"}}, r"success.all\[3\].rests_on.surface"),
    ("demonstrator.keyframes.2.at", 0.2, r"demonstrator.keyframes\[2\].at: expected progress after the previous"),
    ("demonstrator.keyframes.1.relative_to", "mug", r"demonstrator.keyframes\[1\].relative_to: expected an object"),
    ("demonstrator.keyframes.5.at", 0.9, r"demonstrator.keyframes: expected the first keyframe at 0 and the last at 1"),
])
def test_schema_errors_name_the_file_and_the_key(path, value, match):
    _bad(path, value, match)


def test_more_schema_errors_frames_variants_point_robots():
    d = copy.deepcopy(CUP)
    d["objects"].append({"name": "rim", "frame_of": {"object": "spoon", "point": [0, 0, 0.5]}})
    with pytest.raises(ConfigError, match=r"cup.yaml: objects\[2\].frame_of.object: expected an object with a body"):
        dbn.Task.from_dict(d, source="cup.yaml")
    d = copy.deepcopy(CUP)
    d["variants"] = [{"name": "wall", "obstacles": {"wall": {}}}]
    with pytest.raises(ConfigError, match=r"cup.yaml: variants\[0\].obstacles.wall: unknown key; expected one of column"):
        dbn.Task.from_dict(d, source="cup.yaml")
    d["variants"] = [{"name": "c", "obstacles": {"column": {"from": "cup", "to": "plate"}}}]
    with pytest.raises(ConfigError, match=r"variants\[0\].obstacles.column.to: expected an object with a body"):
        dbn.Task.from_dict(d, source="cup.yaml")
    with pytest.raises(ConfigError, match="cup.yaml: layout: expected no simulator sections for robot: point"):
        dbn.Task.from_dict({"name": "p", "robot": "point", "objects": ["a"], "relations": [{"object": "a"}],
                            "layout": {}}, source="cup.yaml")


def test_task_load_by_shipped_name_and_round_trip_through_skill_data():
    by_name = dbn.Task.load("pick_and_place")
    assert by_name == dbn.Task.load(dbn.tasks.path("pick_and_place"))
    with pytest.raises(ConfigError, match="unknown task 'juggling'; shipped tasks"):
        dbn.Task.load("juggling")
    for name in simulated_tasks():
        t = dbn.Task.load(name)
        assert dbn.Task.from_dict(t.to_dict(), source=t.source) == t
    assert simulated_tasks() == ("can_into_bin", "pick_and_place", "pouring", "whiteboard")
    assert dbn.Task.load("whiteboard").object_names == ("corner_ul", "corner_ur", "corner_lr", "corner_ll")


def test_contexts_follow_the_file_ranges_sizes_and_table():
    task = cup_task()
    top = 0.75
    c = default_context(task)
    assert_allclose(c.position("cup"), [0.46, -0.17, top + 0.04])        # a cylinder standing on the table
    assert_allclose(c.position("saucer"), [0.47, 0.14, top + 0.005])
    cs = sample_contexts(task, 30, seed=4)
    cups = np.array([x.position("cup") for x in cs])
    assert cups[:, 0].min() >= 0.42 and cups[:, 0].max() <= 0.50 and np.ptp(cups[:, 0]) > 0.04
    assert cups[:, 1].min() >= -0.22 and cups[:, 1].max() <= -0.12
    assert_allclose(cups[:, 2], top + 0.04)
    assert_allclose([x.position("saucer") for x in cs], np.tile(c.position("saucer"), (30, 1)))   # no range: fixed
    again = sample_contexts(task, 30, seed=4)
    assert all(np.array_equal(a.position("cup"), b.position("cup")) for a, b in zip(cs, again))
    wb = sample_contexts("whiteboard", 10, seed=1)
    for x in wb:                                   # the board's size drawn from size_range, its corners follow
        w, h, _ = x.size("board")
        assert 0.24 <= w <= 0.31 and 0.18 <= h <= 0.25
        assert_allclose(np.linalg.norm(x.position("corner_ur") - x.position("corner_ul")), w, atol=1e-12)
        assert_allclose(np.linalg.norm(x.position("corner_ll") - x.position("corner_ul")), h, atol=1e-12)
        centre = 0.5 * (x.position("corner_ul") + x.position("corner_lr"))   # the anchor: the area's centre
        assert centre[0] == pytest.approx(0.62) and -0.06 <= centre[1] <= 0.06 and 1.0 <= centre[2] <= 1.1


def test_variants_from_the_file():
    c = default_context("whiteboard")
    patched = with_variant(c, "patch")
    x0, y0, x1, y1 = patched.forbidden[1]
    w, h = c.size("board")[:2]
    assert (x0, y0, x1, y1) == pytest.approx((0.4 * w, 0.35 * h, 0.6 * w, 0.65 * h))
    assert patched.virtual_obstacles and patched.label == "patch"
    pick = default_context("pick_and_place")
    column = with_variant(pick, "column")
    assert len(column.obstacles) == 4 and column.label == "column"
    mid = 0.5 * (pick.position("object") + pick.position("target") + [0, 0, 0.04])
    assert column.obstacles[0].center[0] == pytest.approx(mid[0] + 0.09)     # offset: 0.09 beyond the path
    with pytest.raises(ConfigError, match="variant: expected one of column, column6, ushape"):
        with_variant(pick, "maze")


# ---------------------------------------------------------------- predicates on known executions

def _execution(context, objects: dict, tip=None, events=(), distance=None, collisions=(), body_distance=None):
    K = len(next(iter(objects.values())))
    T = np.repeat(np.eye(4)[None], K, axis=0)
    if tip is not None:
        T[:, :3, 3] = tip
    return Execution(task=context.task, context=context, t=np.arange(K) * 0.1, q=np.zeros((K, 6)), tip=T,
                     objects=objects, events=list(events), collisions=list(collisions),
                     obstacle_distance=np.full(K, np.inf) if distance is None else np.asarray(distance, float),
                     body_distance=body_distance or {})


def _rows(positions, quats=None):
    positions = np.atleast_2d(positions)
    quats = np.tile([0, 0, 0, 1.0], (len(positions), 1)) if quats is None else np.atleast_2d(quats)
    return np.c_[positions, quats]


def _verdict(context, node, ex):
    t = context.spec
    checked = predicates.parse_tree("t.yaml", node, "success", set(t.bodies) | set(t.frames), set(t.bodies))
    return predicates.evaluate_tree(ex, checked)


def test_within_of_start_point_and_region():
    c = default_context(cup_task())
    saucer = c.position("saucer")
    end = saucer + [0.012, 0.009, 0.05]                  # 1.5 cm horizontally from the saucer's centre
    ex = _execution(c, {"cup": _rows([c.position("cup"), end]), "saucer": _rows([saucer, saucer])})
    v = _verdict(c, {"within": {"object": "cup", "of": "saucer", "distance": 0.016, "axes": "xy"}}, ex)
    assert v.ok and v.metrics["cup_error_m"] == pytest.approx(0.015)
    assert not _verdict(c, {"within": {"object": "cup", "of": "saucer", "distance": 0.014, "axes": "xy"}}, ex).ok
    assert not _verdict(c, {"within": {"object": "cup", "of": "saucer", "distance": 0.016}}, ex).ok   # 5 cm above
    back = _verdict(c, {"within": {"object": "cup", "of": "start", "distance": 0.1, "metric": "back"}}, ex)
    assert not back.ok and back.metrics["back"] == pytest.approx(np.linalg.norm(end - c.position("cup")))
    box = {"center": list(saucer), "half_extents": [0.01, 0.01, 0.1]}
    v = _verdict(c, {"within": {"object": "cup", "region": box}}, ex)
    assert not v.ok and v.metrics["cup_error_m"] == pytest.approx(np.hypot(0.002, 0.0))
    assert _verdict(c, {"within": {"object": "cup", "point": list(end), "distance": 1e-9}}, ex).ok


def test_rests_on_table_and_on_another_body_and_upright():
    c = default_context(cup_task())
    top = 0.75
    saucer = c.position("saucer")
    tilted = Rotation.from_euler("x", 30, degrees=True).as_quat()
    on_saucer = saucer + [0, 0, 0.005 + 0.04]
    ex = _execution(c, {"cup": _rows([c.position("cup"), on_saucer]), "saucer": _rows([saucer, saucer])})
    assert _verdict(c, {"rests_on": {"object": "cup", "surface": "saucer", "tolerance": 1e-9}}, ex).ok
    v = _verdict(c, {"rests_on": {"object": "cup", "surface": "table", "tolerance": 0.005}}, ex)
    assert not v.ok and v.metrics["rest_error_m"] == pytest.approx(0.01)       # the saucer's thickness above
    # tilted 30 deg about x: the lowest point of the 5 x 5 x 8 cm bounding box is 0.04 cos30 + 0.025 sin30 below
    lying = _execution(c, {"cup": _rows([c.position("cup"), [0.5, 0.0, top + 0.04 * np.cos(np.pi / 6) + 0.0125]],
                                        [[0, 0, 0, 1], tilted])})
    assert _verdict(c, {"rests_on": {"object": "cup", "tolerance": 1e-9}}, lying).ok
    up = _verdict(c, {"upright": {"object": "cup", "max_deg": 29, "when": "end"}}, lying)
    assert not up.ok and up.metrics["cup_final_tilt_deg"] == pytest.approx(30.0)
    assert _verdict(c, {"upright": {"object": "cup", "max_deg": 31}}, lying).ok


def test_tilted_over_then_upright_and_grasped_and_composition():
    t = cup_task()
    c = default_context(t)
    saucer_top = c.position("saucer") + [0, 0, 0.005]
    pour = Rotation.from_euler("x", -100, degrees=True)
    mouth_local = np.array([0, 0, 0.04])
    centre = saucer_top + [0, 0, 0.03] - pour.apply(mouth_local)      # mouth 3 cm above the saucer's top centre
    start = c.position("cup")
    rows = _rows([start, centre, start], [[0, 0, 0, 1], pour.as_quat(), [0, 0, 0, 1]])
    node = {"tilted_over": {"object": "cup", "point": {"mouth": [0, 0, 0.5]}, "over": "saucer", "min_tilt_deg": 70,
                            "radius": 0.01, "height": [0.0, 0.05], "then_upright_deg": 5}}
    v = _verdict(c, node, _execution(c, {"cup": rows}))
    assert v.ok and v.metrics["max_tilt_deg"] == pytest.approx(100.0)
    assert v.metrics["min_mouth_radial_m_while_tilted"] == pytest.approx(0.0, abs=1e-12)
    assert v.metrics["mouth_height_m_at_max_tilt"] == pytest.approx(0.03)
    still_tilted = rows.copy()
    still_tilted[2] = rows[1]
    v = _verdict(c, node, _execution(c, {"cup": still_tilted}))
    assert not v.ok and v.failed == ["cup not back upright"]
    high = _verdict(c, {"tilted_over": {**node["tilted_over"], "height": [0.04, 0.05]}}, _execution(c, {"cup": rows}))
    assert not high.ok and high.failed == ["no tilt over saucer"]
    events = [{"action": "grasp", "object": "cup", "ok": True}]
    ex = _execution(c, {"cup": rows}, events=events)
    assert _verdict(c, {"grasped": "cup"}, ex).ok
    assert not _verdict(c, {"grasped": "cup"}, _execution(c, {"cup": rows})).ok
    both = _verdict(c, {"all": [{"grasped": "cup"}, {"upright": {"object": "cup", "max_deg": 10}}]}, ex)
    assert not both.ok and both.failed == ["cup tilted 100 deg"]
    either = _verdict(c, {"any": [{"grasped": "cup"}, {"upright": {"object": "cup", "max_deg": 10}}]}, ex)
    assert either.ok and either.failed == []


def test_no_contact_with_obstacles_and_a_named_body():
    c = default_context(cup_task())
    rows = _rows([c.position("cup")] * 3)
    ok = _execution(c, {"cup": rows}, distance=[0.1, 0.02, 0.05])
    assert _verdict(c, {"no_contact": "obstacles"}, ok).ok
    assert not _verdict(c, {"no_contact": {"with": "obstacles", "margin": 0.03}}, ok).ok
    hit = _execution(c, {"cup": rows}, distance=[0.1, -0.001, 0.05])
    assert not _verdict(c, {"no_contact": "obstacles"}, hit).ok
    near = _execution(c, {"cup": rows}, body_distance={"saucer": np.array([0.2, 0.0004, 0.1])})
    v = _verdict(c, {"no_contact": {"with": "saucer", "margin": 0.001}}, near)
    assert not v.ok and v.metrics["min_distance_to_saucer_m"] == pytest.approx(0.0004)


def test_covers_a_surface_with_the_tool_footprint():
    c = default_context("whiteboard")
    w, h = c.size("board")[:2]
    R = Rotation.from_quat(c.orientation("board"))
    xs = np.linspace(0.0, w, 80)
    # strokes 7 cm apart (the sponge's height): the whole board is swept
    local = np.concatenate([np.c_[xs, np.full(80, y), np.zeros(80)] for y in np.arange(0.0, h + 0.07, 0.06)])
    tip = c.position("board") + R.apply(local)
    rows = _rows([c.position("board")] * len(tip))
    v = _verdict(c, {"covers": {"surface": "board"}}, _execution(c, {"board": rows}, tip=tip))
    assert v.ok and v.metrics["coverage"] == pytest.approx(1.0)
    # one stroke along the top edge: the footprint's 7 cm of the board's height
    top = c.position("board") + R.apply(np.c_[xs, np.full(80, 0.035), np.zeros(80)])
    v = _verdict(c, {"covers": {"surface": "board"}}, _execution(c, {"board": rows[:80]}, tip=top))
    assert not v.ok and v.metrics["coverage"] == pytest.approx(0.07 / h, abs=0.03)


# ---------------------------------------------------------------- bodies in PyBullet

def test_world_builds_each_shape_of_the_declared_size(tmp_path):
    from dbnimit.execution.execute import build_world
    from dbnimit.sim import World

    mesh = tmp_path / "wedge.obj"       # a tetrahedron 2 x 1 x 3 units: scaled to the declared size
    mesh.write_text("v 0 0 0\nv 2 0 0\nv 0 1 0\nv 0 0 3\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    d = copy.deepcopy(CUP)
    d["objects"] += [
        {"name": "block", "shape": "box", "size": [0.04, 0.06, 0.02], "fixed": True,
         "at": {"position": [0.6, 0.3], "stands_on": "table"}},
        {"name": "ball", "shape": "sphere", "size": [0.05, 0.05, 0.05], "fixed": True,
         "at": {"position": [0.7, 0.3], "stands_on": "table"}},
        {"name": "wedge", "shape": "mesh", "mesh": str(mesh), "size": [0.04, 0.02, 0.06], "fixed": True,
         "at": {"position": [0.8, 0.3], "stands_on": "table"}},
    ]
    task = dbn.Task.from_dict(d, source=str(tmp_path / "t.yaml"))
    c = default_context(task)
    with World(robot="zora") as world:
        kinds = build_world(world, c)
        assert {k for n, k in kinds.items() if n in task.bodies} == {"object"}
        for name, body in task.bodies.items():
            lo, hi = (np.array(v) for v in world.client.getAABB(world._body(name).body_id, -1))
            # PyBullet's AABB includes its collision margin: up to 2 mm per side (the mesh's convex hull)
            assert_allclose(hi - lo, body.size, atol=0.0045), name
            assert lo[2] == pytest.approx(0.75, abs=0.0025), name         # standing on the table top


# ---------------------------------------------------------------- keyframe demonstrator

def test_keyframe_demonstrations_pass_the_keyframes_and_carry_the_grasped_object():
    from dbnimit.demonstrator import demonstrate

    task = cup_task()
    runs = demonstrate(task, seed=3, progress=False)
    assert len(runs) == 3 and [r.name for r in runs] == ["stack_cup_00", "stack_cup_01", "stack_cup_02"]
    again = demonstrate(task, seed=3, progress=False)
    for run, other in zip(runs, again):
        assert np.array_equal(run.truth.effector.position, other.truth.effector.position)
    starts = []
    for run in runs:
        d = run.truth
        cup0 = d.objects["cup"].position[0]
        starts.append(cup0)
        k = int(np.flatnonzero(d.grasp > 0.5)[0])                       # the grasp closes here
        assert_allclose(d.effector.position[k], cup0 + [0, 0, 0.02], atol=1e-3)
        assert d.grasp[k - 1] == 0.0 and d.grasp[-1] == 0.0
        held = d.grasp > 0.5
        offset = d.objects["cup"].position[held] - d.effector.position[held]
        assert_allclose(offset, np.tile(offset[0], (held.sum(), 1)), atol=1e-9)   # carried rigidly (tool pointing down)
        saucer = d.objects["saucer"].position[0]
        assert_allclose(d.objects["cup"].position[-1], saucer + [0, 0, 0.068 - 0.02], atol=1e-3)
        assert d.metadata["source"].startswith("dbnimit keyframes")
        assert 8.0 <= d.t[-1] <= 10.0
    assert np.ptp(np.array(starts)[:, 1]) > 0.01                        # each demonstration in a new context


def test_scene_files_of_a_new_task_and_mismatches(tmp_path):
    import yaml

    from dbnimit.execution.scene_io import load_scene, save_scene

    (tmp_path / "cup.yaml").write_text(yaml.safe_dump(CUP))
    (tmp_path / "scene.yaml").write_text("task: cup.yaml\nobjects:\n  cup: {position: [0.45, -0.18]}\n"
                                         "  saucer: {position: [0.48, 0.15]}\n")
    c, start = load_scene(tmp_path / "scene.yaml")
    assert c.task == "stack_cup" and start == "default"
    assert_allclose(c.position("cup"), [0.45, -0.18, 0.79])                 # z from the task file: on the table
    back, _ = load_scene(save_scene(tmp_path / "out" / "s.yaml", c))
    assert_allclose(back.position("saucer"), c.position("saucer"))
    (tmp_path / "bad.yaml").write_text("task: cup.yaml\nobjects:\n  cup: {position: [0.45, -0.18]}\n")
    with pytest.raises(SceneError, match=r"bad.yaml: objects: expected 'saucer' \(bodies of task 'stack_cup'\)"):
        load_scene(tmp_path / "bad.yaml")
    (tmp_path / "bad.yaml").write_text("task: cup.yaml\nobjects:\n  cup: {position: [0.45, -0.18]}\n"
                                       "  saucer: {position: [0.48, 0.15]}\n  mug: {position: [0.4, 0, 0.8]}\n")
    with pytest.raises(SceneError, match="bad.yaml: objects.mug: task 'stack_cup' has no object 'mug'"):
        load_scene(tmp_path / "bad.yaml")
    (tmp_path / "bad.yaml").write_text("task: nowhere.yaml\nobjects: {cup: {position: [0, 0, 0]}}\n")
    with pytest.raises(ConfigError, match="bad.yaml: task: "):
        load_scene(tmp_path / "bad.yaml")


# ---------------------------------------------------------------- recording fixes

def test_record_names_sources_by_their_folder_path():
    from pathlib import Path

    from dbnimit.commands.record import source_names

    assert source_names([Path("rec/recordings/a/frames"), Path("rec/recordings/b/frames")]) == ["a", "b"]
    assert source_names([Path("x/day1/cam"), Path("x/day2/cam")]) == ["day1_cam", "day2_cam"]
    assert source_names([Path("rec/recordings/a/frames")]) == ["a"]


def test_record_infers_the_grasp_of_the_carried_object_not_of_a_misperceived_one():
    from dbnimit.commands.record import infer_grasp

    t = np.linspace(0.0, 10.0, 101)
    s = t / 10.0
    hand = np.c_[0.4 + 0.0 * s, -0.2 + 0.4 * np.clip((s - 0.3) / 0.4, 0, 1), 0.85 + 0.1 * np.sin(np.pi * np.clip((s - 0.3) / 0.4, 0, 1))]
    hand[s < 0.2, 2] += 0.1 * (0.2 - s[s < 0.2]) / 0.2          # comes down onto the box first
    hand[s > 0.75, 2] += s[s > 0.75] - 0.75                       # and lifts off after setting it down
    carried = (s >= 0.3) & (s <= 0.7)
    box = np.where(carried[:, None], hand - [0, 0, 0.05], np.where((s < 0.3)[:, None], hand[30] - [0, 0, 0.05],
                                                                    hand[70] - [0, 0, 0.05]))
    marker = np.tile([0.4, 0.2, 0.75], (len(t), 1))
    marker[40:44] += [0.5, 0.3, 0.0]                          # a misdetection: the marker jumps 58 cm for 4 frames
    demo = dbn.Demonstration(t=t, effector=dbn.Trajectory(position=hand),
                             objects={"box": dbn.Trajectory(position=box), "marker": dbn.Trajectory(position=marker)},
                             name="d")
    out = infer_grasp(demo)
    assert out is not None and out.metadata["grasp"] == "inferred from carrying box"
    assert np.mean(out.grasp[carried]) == 1.0 and out.grasp[s < 0.2].sum() == 0 and out.grasp[s > 0.78].sum() == 0
    assert infer_grasp(dbn.Demonstration(t=t, effector=dbn.Trajectory(position=hand),
                                         objects={"marker": dbn.Trajectory(position=marker[0])}, name="e")) is None


def test_learn_warns_when_a_graspable_task_has_no_grasp_signal(tmp_path, run_cli):
    import dataclasses

    import yaml

    from dbnimit.demonstrator import demonstrate

    (tmp_path / "cup.yaml").write_text(yaml.safe_dump(CUP))
    runs = demonstrate(cup_task(), seed=0, progress=False)
    dbn.save_demonstrations(tmp_path / "plain", [dataclasses.replace(r.truth, grasp=None) for r in runs])
    dbn.save_demonstrations(tmp_path / "grasp", [r.truth for r in runs])
    for folder, warned in (("plain", True), ("grasp", False)):
        proc = run_cli("learn", "cup.yaml", folder, "-o", f"{folder}.npz", cwd=tmp_path)      # in-process (conftest.py)
        assert proc.returncode == 0, proc.stderr
        assert ("declares cup graspable: the skill will never close the gripper" in proc.stderr) == warned


# ---------------------------------------------------------------- any value at any key: a Task or one clean error

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

_scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
                     st.text(max_size=8), st.sampled_from(["table", "start", "cup", "saucer", "obstacles", "xy", "end"]))
_values = st.recursive(_scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                         st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                       max_leaves=8)


def _key_paths(d, prefix=()):
    yield prefix
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _key_paths(v, prefix + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _key_paths(v, prefix + (i,))


_DOCS = [CUP] + [dbn.Task.load(n).to_dict() for n in ("pouring", "whiteboard")]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_any_value_at_any_key_of_the_simulator_sections(data):
    doc = copy.deepcopy(data.draw(st.sampled_from(_DOCS)))
    path = data.draw(st.sampled_from([p for p in _key_paths(doc) if p]))
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = data.draw(_values)
    try:
        task = dbn.Task.from_dict(doc, source="t.yaml")
    except ConfigError as exc:
        text = str(exc)
        assert text.startswith("t.yaml: ") and "\n" not in text, text
        return
    if task.simulated:      # what the simulator would use is well formed
        for body in task.bodies.values():
            assert all(np.isfinite(body.size)) and min(body.size) > 0
            assert all(np.isfinite(body.placement.position))
