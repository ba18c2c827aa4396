"""dbnimit.execution: contexts, grasp switching, success metrics, retargeting, plan and scene files."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

import dbnimit as dbn
from dbnimit import tasks
from dbnimit.errors import ConfigError, DataError
from dbnimit.execution import contexts, default_context, sample_contexts
from dbnimit.execution.contexts import BOTTLE_HALF, CORNERS, GLASS_HALF, OBJECT_HALF, TABLE_TOP, Context
from dbnimit.execution.execute import Execution, grasp_switches
from dbnimit.execution.plan_io import load_plan, save_plan
from dbnimit.execution.retarget import add_frames, hand_T_tool, retarget
from dbnimit.execution.scene_io import load_scene, save_scene, scene_from_dict
from dbnimit.execution.success import evaluate, swept_cells
from dbnimit.demonstrator.scripts.pick_and_place import GRASP_HEIGHT
from dbnimit.execution.synthetic import synthetic_demonstrations
from dbnimit.reproduction import reproduce


def _execution(context: Context, tip_positions: np.ndarray, objects: dict | None = None, events=None,
               distance: np.ndarray | None = None) -> Execution:
    K = len(tip_positions)
    tip = np.repeat(np.eye(4)[None], K, axis=0)
    tip[:, :3, 3] = tip_positions
    return Execution(task=context.task, context=context, t=np.arange(K) * 0.025, q=np.zeros((K, 6)), tip=tip,
                     objects=objects or {}, events=events or [],
                     obstacle_distance=np.full(K, np.inf) if distance is None else distance, collisions=[])


def test_grasp_switches_at_every_crossing_of_one_half():
    g = np.array([0.0, 0.2, 0.49, 0.5, 0.9, 1.0, 0.7, 0.3, 0.1])
    assert grasp_switches(g) == [(3, True), (7, False)]
    assert grasp_switches(np.array([0.8, 0.9, 0.2])) == [(0, True), (2, False)]
    assert grasp_switches(None) == []
    assert grasp_switches(np.zeros(5)) == []


def test_sampled_contexts_are_reproducible_new_and_in_range():
    a = sample_contexts("pick_and_place", 5, seed=3)
    b = sample_contexts("pick_and_place", 5, seed=3)
    for x, y in zip(a, b):
        assert_allclose(x.position("object"), y.position("object"))
    objects = np.array([c.position("object") for c in a])
    assert np.ptp(objects[:, 0]) > 0.01 and np.ptp(objects[:, 1]) > 0.01
    assert np.all((objects[:, 0] >= 0.42) & (objects[:, 0] <= 0.52) & (objects[:, 1] <= -0.12))
    # the target is fixed (thesis §6.1.1) and lies in the direction the demonstrations carry the box (+y)
    offsets = np.array([c.position("target") - c.position("object") for c in a])
    assert np.all((offsets[:, 1] >= 0.26) & (offsets[:, 1] <= 0.40) & (np.abs(offsets[:, 0]) <= 0.06))
    assert_allclose(objects[:, 2], TABLE_TOP + OBJECT_HALF[2])
    with pytest.raises(ConfigError, match="unknown task"):
        sample_contexts("juggling", 2)


def test_whiteboard_corners_span_the_board_in_its_frame():
    c = default_context("whiteboard")
    objs = c.scene_objects()
    ul, ur, lr, ll = (np.array(objs[n]["position"]) for n in CORNERS)
    w, h = c.size("board")[:2]
    assert_allclose(np.linalg.norm(ur - ul), w, atol=1e-12)
    assert_allclose(np.linalg.norm(ll - ul), h, atol=1e-12)
    assert_allclose(lr, ur + (ll - ul), atol=1e-12)
    assert_allclose(ur - ul, [0.0, -w, 0.0], atol=1e-12)   # x to the right as seen from the robot (world -y)
    assert ll[2] < ul[2]                                    # y downwards


def test_swept_cells_of_one_stroke_cover_a_known_rectangle():
    size = (0.3, 0.2)
    points = np.array([[0.05, 0.035], [0.25, 0.035]])        # a horizontal stroke along the top edge
    grid = swept_cells(points, np.array([True, True]), size, sponge=np.array([0.1, 0.07]), cell=0.005)
    # the footprint sweeps x in [0, 0.3] and y in [0, 0.07]: 0.3 * 0.07 of 0.06 m^2
    assert_allclose(grid.mean(), 0.3 * 0.07 / 0.06, atol=0.03)
    none = swept_cells(points, np.array([False, False]), size, sponge=np.array([0.1, 0.07]))
    assert not none.any()


def test_whiteboard_success_counts_only_touching_samples_and_the_patch():
    c = default_context("whiteboard")
    w, h = c.size("board")[:2]
    R = Rotation.from_quat(c.orientation("board"))
    xs = np.linspace(0.0, w, 60)
    local = np.concatenate([np.c_[xs, np.full(60, y), np.zeros(60)] for y in np.arange(0.0, h + 0.07, 0.06)])
    on_board = c.position("board") + R.apply(local)
    assert evaluate(_execution(c, on_board)).success
    off = c.position("board") + R.apply(local - [0, 0, 0.05])   # 5 cm in front of the board: no contact
    out = evaluate(_execution(c, off))
    assert not out.success and out.metrics["coverage"] == 0.0
    patched = c.with_obstacles([], "patch", forbidden=("board", (0.1, 0.05, 0.16, 0.11)))
    out = evaluate(_execution(patched, on_board))
    assert out.metrics["forbidden_wiped"] == pytest.approx(1.0) and not out.success
    assert out.failed == ["forbidden region wiped"]


def _pose_rows(p, quat, K):
    return np.tile(np.r_[p, quat], (K, 1))


def test_pick_and_place_success_needs_the_grasp_and_the_target():
    c = default_context("pick_and_place")
    target = c.position("target")
    rest = np.r_[target[:2] + [0.015, 0.0], TABLE_TOP + OBJECT_HALF[2]]
    carried = np.vstack([np.r_[c.position("object"), 0, 0, 0, 1], _pose_rows(rest, [0, 0, 0, 1], 4)])   # from its start
    objects = {"object": carried, "target": _pose_rows(target, [0, 0, 0, 1], 5)}
    grasped = [{"action": "grasp", "ok": True, "object": "object"}, {"action": "release", "ok": True, "object": "object"}]
    assert evaluate(_execution(c, np.zeros((5, 3)), objects, grasped)).success
    failed = evaluate(_execution(c, np.zeros((5, 3)), objects, [{"action": "grasp", "ok": False, "object": "object"}]))
    assert not failed.success and failed.failed == ["grasp of object"]
    far = {"object": carried + [0.01, 0.0, 0.0, 0, 0, 0, 0], "target": objects["target"]}
    out = evaluate(_execution(c, np.zeros((5, 3)), far, grasped))
    assert not out.success and out.metrics["place_error_m"] == pytest.approx(0.025, abs=1e-9)
    collided = _execution(c, np.zeros((5, 3)), objects, grasped, distance=np.array([0.1, 0.02, -0.001, 0.05, 0.1]))
    assert not evaluate(collided).success


def test_pouring_success_needs_tilt_over_the_glass_and_return():
    c = default_context("pouring")
    start, glass = c.position("bottle"), c.position("glass")
    rim = glass + [0, 0, GLASS_HALF[2]]

    def run(tilt_deg, end_offset):
        R = Rotation.from_rotvec([-np.radians(tilt_deg), 0, 0])           # mouth towards +y
        mouth_at = rim + [0, 0, 0.04]
        centre = mouth_at - R.apply([0, 0, BOTTLE_HALF[2]])
        rows = [np.r_[start, 0, 0, 0, 1], np.r_[centre, R.as_quat()], np.r_[start + end_offset, 0, 0, 0, 1]]
        ok = [{"action": "grasp", "ok": True, "object": "bottle"}]
        return evaluate(_execution(c, np.zeros((3, 3)), {"bottle": np.array(rows)}, ok))

    assert run(100.0, [0, 0, 0]).success
    assert not run(60.0, [0, 0, 0]).success                    # not tilted enough
    assert not run(100.0, [0.05, 0, 0]).success                # not put back


def test_retarget_puts_zora_tool_on_the_demonstrator_box():
    from dbnimit.demonstrator import demonstrate

    run = demonstrate("pick_and_place", 1, seed=2, progress=False)[0]
    demo = retarget(run.truth, "pick_and_place")
    k = int(np.flatnonzero(np.diff(run.truth.grasp) > 0)[0]) + 2        # just after the grasp
    offset = demo.effector.position[k] - run.truth.objects["object"].position[k]
    assert_allclose(offset, [0.0, 0.0, GRASP_HEIGHT], atol=2e-3)
    tool_z = Rotation.from_quat(demo.effector.orientation[k]).apply([0, 0, 1])
    assert_allclose(tool_z, [0, 0, -1], atol=1e-6)                      # pointing down at the box
    assert demo.metadata["retargeted"]["hand_T_tool"]
    T = hand_T_tool("pouring")
    assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    synthetic = synthetic_demonstrations("pick_and_place", 1)[0]
    assert retarget(synthetic, "pick_and_place") is synthetic            # not the demonstrator's: unchanged


def test_board_corners_from_the_board_frame_and_size():
    demo = synthetic_demonstrations("whiteboard", 1)[0]
    board_only = dbn.Demonstration(t=demo.t, effector=demo.effector, objects={"board": demo.objects["board"]},
                                   name="b", metadata={"context": {"board_size": [0.3, 0.2]}})
    with_corners = add_frames(board_only, "whiteboard")
    ul = with_corners.objects["corner_ul"].position[0]
    lr = with_corners.objects["corner_lr"].position[0]
    assert_allclose(np.linalg.norm(lr - ul), np.hypot(0.3, 0.2), atol=1e-12)
    with pytest.raises(DataError, match="board_size"):
        add_frames(dbn.Demonstration(t=demo.t, effector=demo.effector,
                                     objects={"board": demo.objects["board"]}, name="nosize"), "whiteboard")


@pytest.fixture(scope="module")
def pick_plan():
    task = dbn.Task.load(tasks.path("pick_and_place"))
    skill = dbn.learn(task, synthetic_demonstrations("pick_and_place", 4, seed=1))
    plan = reproduce(skill, default_context("pick_and_place").scene(), method="batch")
    plan.extras["grasp"] = skill.grasp
    return plan


def test_plan_file_round_trip_and_errors(tmp_path, pick_plan):
    path = save_plan(tmp_path / "p.npz", pick_plan)
    back = load_plan(path)
    assert_allclose(back.q, pick_plan.q)
    assert_allclose(back.t, pick_plan.t)
    assert_allclose(back.extras["grasp"], pick_plan.extras["grasp"])
    assert back.nll == pytest.approx(pick_plan.nll)
    assert back.success == pick_plan.success
    assert set(back.residuals) == set(pick_plan.residuals)
    np.savez(tmp_path / "other.npz", t=np.zeros(3))
    with pytest.raises(DataError, match="other.npz: metadata"):
        load_plan(tmp_path / "other.npz")


def test_scene_file_round_trip_and_errors(tmp_path):
    from dbnimit.bench._scenes import column_obstacles

    c = default_context("pick_and_place").with_obstacles(column_obstacles(), "column")
    path = save_scene(tmp_path / "s.yaml", c, start_q="home")
    back, start = load_scene(path)
    assert start == "home" and back.task == "pick_and_place" and back.label == "column"
    assert_allclose(back.position("object"), c.position("object"))
    assert len(back.obstacles) == 4
    assert_allclose(back.obstacles[2].center, c.obstacles[2].center)
    wb, _ = load_scene(save_scene(tmp_path / "w.yaml", default_context("whiteboard")))
    assert_allclose(wb.size("board"), default_context("whiteboard").size("board"))
    assert_allclose(wb.position("corner_lr"), default_context("whiteboard").position("corner_lr"))
    with pytest.raises(ConfigError, match="s.yaml: task"):
        scene_from_dict({"task": "cooking", "objects": {"a": {"position": [0, 0, 0]}}}, "s.yaml")
    with pytest.raises(ConfigError, match=r"s.yaml: obstacles\[0\]"):
        scene_from_dict({"task": "pick_and_place", "objects": {"object": {"position": [0, 0, 0]},
                                                               "target": {"position": [0, 0, 0]}},
                         "obstacles": [{"cone": {}}]}, "s.yaml")
    with pytest.raises(ConfigError, match="s.yaml: objects.object.position"):
        scene_from_dict({"task": "pick_and_place", "objects": {"object": {"position": [0]}}}, "s.yaml")


def test_polyline_waypoints_cut_large_steps_into_equal_parts_on_the_straight_path():
    from dbnimit.execution.execute import polyline_waypoints

    q = np.array([[0.0, 0.0], [1.2, 0.0], [1.2, 0.05]])       # a 1.2 rad turn within one slice, then a small one
    w, spacing = polyline_waypoints(q, 0.1, max_step=0.1)
    assert len(w) == 2 * 12 + 1 and spacing == pytest.approx(0.1 / 12)
    assert_allclose(w[::12], q)                               # the plan's slices are kept
    assert np.abs(np.diff(w, axis=0)).max() <= 0.1 + 1e-12
    assert_allclose(w[:13, 1], 0.0)                           # on the segment between slices 0 and 1
    small, same = polyline_waypoints(q * 0.05, 0.1, max_step=0.1)
    assert_allclose(small, q * 0.05) and same == 0.1          # nothing to cut


@pytest.mark.slow
def test_gripper_closes_where_the_executed_robot_reaches_the_grasp_slice(pick_plan):
    """The grasp switches on the executed progress: at the grasp event the simulated tip is at the plan's
    grasp slice (settled there), however much longer than plan time the retimed motion took."""
    from dbnimit.execution import execute

    ex = execute(pick_plan, default_context("pick_and_place"))
    grasp_event = next(e for e in ex.events if e["action"] == "grasp")
    k = grasp_event["slice"]
    assert np.all(np.diff(ex.slice_times[np.isfinite(ex.slice_times)]) >= 0.0)
    assert ex.slice_times[k] <= grasp_event["time"]
    at = int(np.searchsorted(ex.t, grasp_event["time"]))
    assert np.linalg.norm(ex.tip[at, :3, 3] - pick_plan.effector[k]) < 0.005


def test_coupled_jaws_keep_a_centred_box_centred():
    """Both fingers close together and stop on the box: it stays where it stood (the uncoupled squeeze slid
    it 15 mm with one finger back at its open stop)."""
    from dbnimit import ik, robots
    from dbnimit.execution.contexts import zora_home_q
    from dbnimit.demonstrator.scripts.pick_and_place import top_grasp_rotation
    from dbnimit.demonstrator.task_space import placed
    from dbnimit.execution.execute import _close_coupled, _Logger, build_world
    from dbnimit.poses import pose_to_matrix
    from dbnimit.sim import World

    ctx = placed(contexts.task_of("pick_and_place"), {"object": [0.449, -0.216], "target": [0.47, 0.16]})
    goal = pose_to_matrix(ctx.position("object") + [0, 0, 0.035], top_grasp_rotation(np.radians(96.8)).as_quat())
    q = ik.solve(robots.load("zora"), goal, q0=zora_home_q("pick_and_place"), settings=ik.IKSettings.for_pose_targets()).q
    with World(robot="zora") as world:
        build_world(world, ctx)
        world.set_joint_positions(q)
        world.command(q)
        world.open_gripper(120)
        before = world.object_pose("object")[0]
        assert _close_coupled(world, _Logger(world, ["object"], [], 6), "object")
        assert world.grasp("object", steps=0)
        fingers = world.gripper_positions()
        assert abs(fingers[0] - fingers[1]) < 1e-3 and fingers.min() > 0.005
        world.step(120)
        assert np.linalg.norm(world.object_pose("object")[0][:2] - before[:2]) < 0.002


def test_per_interval_timing_respects_the_limits_and_slows_only_the_demanding_interval():
    from dbnimit.execution.execute import polyline_waypoints
    from dbnimit.execution.timing import retime_intervals
    from dbnimit.sim import retime_path

    vmax, amax, dt = np.full(2, 2.6), np.full(2, 10.5), 1 / 240
    q = np.zeros((41, 2))
    q[:, 0] = np.linspace(0.0, 0.4, 41)          # slow, steady motion at 0.1 rad per 0.1 s ...
    q[21:, 1] = 1.2                               # ... and one 1.2 rad step of joint 2 inside one interval
    profile, rows = retime_intervals(q, 0.1, vmax, amax, dt)
    qd = profile.qd
    assert np.all(np.abs(qd) <= vmax + 1e-9)
    assert np.all(np.abs(np.diff(qd, axis=0)) / dt <= amax * 1.02)      # sampled: finite differences of qd
    assert_allclose(profile.q[np.round(rows / dt).astype(int)], q, atol=2e-3)   # row k is passed at rows[k]
    intervals = np.diff(rows)
    assert np.all(intervals >= 0.1 - 1e-9)                               # never faster than the given pace
    assert np.median(intervals) < 0.11 and intervals[20] > 0.3           # only the jump is slowed
    waypoints, spacing = polyline_waypoints(q, 0.1)
    uniform = retime_path(waypoints, spacing, vmax, amax, dt)
    assert profile.duration < 0.5 * uniform.duration                     # the uniform stretch slows all 40


def test_a_plan_past_the_joint_range_is_clipped_and_the_excess_is_recorded(pick_plan):
    import dataclasses
    from dbnimit.execution import execute
    from dbnimit.robots import load

    upper = load("zora").upper
    q = np.array(pick_plan.q, dtype=float)
    assert np.all(q <= upper)                              # the plan itself is inside the range
    q[-5:, 5] = upper[5] + 0.3                             # the wrist 0.3 rad past its limit over the last slices
    ex = execute(dataclasses.replace(pick_plan, q=q), default_context("pick_and_place"))
    assert ex.limit_excess == pytest.approx(0.3)
    assert np.all(ex.q[:, 5] <= upper[5] + 0.01)           # the robot stayed inside the range
    assert evaluate(ex).metrics["joint_limit_excess_rad"] == pytest.approx(ex.limit_excess)
