"""The synthetic demonstrator: each task's defining property, variation vs reproducibility, the
kinematic helpers, and a short rendered + perceived pick-and-place demonstration."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.spatial.transform import Rotation

import dbnimit.robots as robots
from dbnimit.demonstration import load_demonstrations
from dbnimit.demonstrator import demonstrate, default_context, perceive, perception_error, sample_context
from dbnimit.demonstrator.scripts import pick_and_place, pouring, whiteboard
from dbnimit.demonstrator.arm import ArmGeometry, closed_form_joints, feasible_hand_rotation
from dbnimit.demonstrator.timewarp import TimeWarp, random_time_warp
from dbnimit.errors import ConfigError, DataError


@pytest.fixture(scope="module")
def hal():
    return robots.load("hal")


@pytest.fixture(scope="module")
def pick_runs():
    return demonstrate("pick_and_place", n_demos=2, seed=3, progress=False)


def test_pick_and_place_object_ends_on_target_carried_at_constant_height(pick_runs):
    for run in pick_runs:
        d, ctx = run.truth, run.context
        assert 10.0 <= d.duration <= 14.0
        obj = d.objects["object"].position
        half = ctx["object_half_extents"][2]
        assert_allclose(obj[0], ctx["object_start"], atol=1e-9)
        assert_allclose(obj[-1], np.add(ctx["target"], [0, 0, half]), atol=1e-4)   # set down on the target
        assert_allclose(d.objects["target"].position, np.broadcast_to(ctx["target"], obj.shape), atol=1e-12)
        carried = (np.linalg.norm(obj - obj[0], axis=1) > 1e-3) & (np.linalg.norm(obj - obj[-1], axis=1) > 1e-3)
        assert carried.any()
        assert np.all(d.grasp[carried] == 1.0)                  # the grasp is on whenever the object moves
        assert d.grasp[0] == 0.0 and d.grasp[-1] == 0.0
        z = d.effector.position[d.grasp == 1.0, 2]
        z_t = ctx["transport_height"]
        assert z.max() <= z_t + 1e-3                             # no overshoot above the transport height
        plateau = np.abs(z - z_t) < 1e-3
        assert plateau.mean() > 0.3                              # a long stretch at exactly that height
        # the box stays upright while carried (only its yaw changes with the arm)
        up = Rotation.from_quat(d.objects["object"].orientation).apply([0, 0, 1])
        assert_allclose(up[:, 2], 1.0, atol=1e-6)


def test_pouring_tips_bottle_over_glass_and_puts_it_back():
    run = demonstrate("pouring", n_demos=1, seed=5, progress=False)[0]
    d, ctx = run.truth, run.context
    bottle = d.objects["bottle"]
    axis = Rotation.from_quat(bottle.orientation).apply([0, 0, 1])
    tilt = np.degrees(np.arccos(np.clip(axis[:, 2], -1, 1)))
    k = int(np.argmax(tilt))
    assert tilt[k] >= 90.0
    mouth = bottle.position[k] + ctx["bottle_half_extents"][2] * axis[k]
    glass = np.asarray(ctx["glass"])
    assert np.all(np.abs(mouth[:2] - glass[:2]) < np.asarray(ctx["glass_half_extents"][:2]))   # over the glass
    assert mouth[2] > glass[2] + ctx["glass_half_extents"][2]                                  # above its rim
    assert tilt[-1] < 1.0                                                                       # upright again
    assert_allclose(bottle.position[-1], ctx["bottle_start"], atol=1e-3)                        # where it stood
    assert d.grasp[k] == 1.0 and d.grasp[-1] == 0.0
    assert_allclose(d.objects["glass"].position[0], glass, atol=1e-12)


def test_every_pouring_demonstration_pours_into_the_glass():
    """Each of the task's four demonstrations (seed 0) holds the mouth over the glass's axis while tipped.
    Before the script placed the hand for the elbow root the motion reaches, two of them poured 6.7 cm beside
    the glass (the roll about the bottle's axis swung the mouth around the palm)."""
    runs = demonstrate("pouring", n_demos=4, seed=0, progress=False)
    for run in runs:
        d, ctx = run.truth, run.context
        bottle = d.objects["bottle"]
        axis = Rotation.from_quat(bottle.orientation).apply([0, 0, 1])
        tipped = np.degrees(np.arccos(np.clip(axis[:, 2], -1, 1))) > 70.0
        mouth = bottle.position + ctx["bottle_half_extents"][2] * axis
        radial = np.linalg.norm(mouth[tipped, :2] - np.asarray(ctx["glass"])[:2], axis=1)
        assert tipped.sum() > 50
        assert np.median(radial) < 0.005, run.name
        assert radial.max() < ctx["glass_half_extents"][0], run.name


def test_whiteboard_zigzag_from_upper_left_to_upper_right_covers_the_area():
    run = demonstrate("whiteboard", n_demos=1, seed=2, progress=False)[0]
    d, ctx = run.truth, run.context
    width, height = ctx["board_size"]
    board = d.objects["board"]
    assert_allclose(board.position[0], ctx["board_origin"], atol=1e-12)
    R = Rotation.from_quat(board.orientation[0]).as_matrix()
    hand_R = Rotation.from_quat(d.effector.orientation)
    sponge = d.effector.position + whiteboard.CONTACT_OFFSET * hand_R.apply(whiteboard.HAND_AXIS)
    local = (sponge - board.position[0]) @ R
    contact = np.abs(local[:, 2]) < 1e-3
    on = local[contact]
    assert_allclose(on[0, :2], [0.0, 0.0], atol=0.01)          # starts at the upper-left corner
    assert_allclose(on[-1, :2], [width, 0.0], atol=0.01)       # ends at the upper-right corner
    assert np.ptp(on[:, 0]) > 0.95 * width and np.ptp(on[:, 1]) > 0.9 * height
    # the sponge faces the board while wiping
    assert_allclose(hand_R.apply(whiteboard.HAND_AXIS)[contact], np.broadcast_to(R[:, 2], (contact.sum(), 3)), atol=1e-6)
    assert d.grasp is None


def test_demonstrations_vary_but_are_reproducible_from_the_seed(pick_runs):
    again = demonstrate("pick_and_place", n_demos=2, seed=3, progress=False)
    for a, b in zip(pick_runs, again):
        assert_array_equal(a.truth.joints, b.truth.joints)
        assert_array_equal(a.truth.objects["object"].position, b.truth.objects["object"].position)
    first, second = pick_runs
    assert np.linalg.norm(np.subtract(first.context["object_start"], second.context["object_start"])) > 1e-3
    assert first.truth.length != second.truth.length or not np.allclose(first.truth.joints, second.truth.joints)
    assert first.context["time_warp"] != second.context["time_warp"]
    other = sample_context("pick_and_place", np.random.default_rng(4))
    assert other["object_start"] != first.context["object_start"]
    assert default_context("pick_and_place") == default_context("pick_and_place", None)
    assert default_context("pick_and_place")["time_warp"] == []


def test_truth_is_hal_forward_kinematics_within_limits(pick_runs, hal):
    d = pick_runs[0].truth
    T = hal.fk(d.joints)
    assert_allclose(T[:, :3, 3], d.effector.position, atol=1e-12)
    assert np.all(d.joints >= hal.lower - 1e-9) and np.all(d.joints <= hal.upper + 1e-9)
    assert np.max(np.abs(np.diff(d.joints, axis=0))) < 5.0 * np.diff(d.t).max()   # within 5 rad/s (HAL's limit)


def test_time_warp_is_monotone_and_fixes_the_ends():
    warp = random_time_warp(np.random.default_rng(0), 0.45)
    u = np.linspace(0, 1, 501)
    s = warp(u)
    assert s[0] == 0.0 and abs(s[-1] - 1.0) < 1e-12
    assert np.all(warp.rate(u) > 0) and np.all(np.diff(s) > 0)
    assert np.max(np.abs(s - u)) > 0.01                          # genuinely non-linear
    with pytest.raises(ConfigError):
        TimeWarp((0.7, -0.4))


def test_feasible_hand_rotation_meets_the_elbow_constraint(hal):
    geometry = ArmGeometry.from_chain(hal)
    position = np.array([0.42, -0.2, 0.85])
    R = feasible_hand_rotation(geometry, position, pick_and_place.HAND_AXIS, [0, 0, 1])
    assert_allclose(R.apply(pick_and_place.HAND_AXIS), [0, 0, 1], atol=1e-12)
    elbow = position - geometry.forearm * R.apply([1, 0, 0])
    assert_allclose(np.linalg.norm(elbow - geometry.shoulder), geometry.upper_arm, atol=1e-12)
    q = closed_form_joints(geometry, position, R)
    T = hal.fk(q)
    assert_allclose(T[:3, 3], position, atol=1e-12)
    assert_allclose(T[:3, :3], R.as_matrix(), atol=1e-12)
    assert abs(q[4]) < 1e-9                                        # the elbow bends about its z axis only
    assert feasible_hand_rotation(geometry, [1.2, 0, 1.0], pick_and_place.HAND_AXIS, [0, 0, 1]) is None


def test_bad_inputs_are_dbnimit_errors(pick_runs):
    with pytest.raises(ConfigError, match="task"):
        demonstrate("juggling", progress=False)
    with pytest.raises(ConfigError, match="n_demos"):
        demonstrate("pouring", n_demos=0, progress=False)
    with pytest.raises(DataError, match="render=True"):
        perceive(pick_runs[0])


def test_rendered_and_perceived_pick_and_place_is_close_to_ground_truth(tmp_path):
    from dbnimit.demonstrator.files import write_run_files
    from dbnimit.perception.camera_model import load_camera
    from dbnimit.perception.marker_map import load_marker_map

    run = demonstrate("pick_and_place", n_demos=1, seed=1, render=True, fps=2.0, progress=False)[0]
    assert len(run.frames) == int(np.floor(run.truth.duration * 2.0 + 1e-9)) + 1
    assert run.frames[0].shape == (run.camera.height, run.camera.width, 3)
    demo = perceive(run)
    assert_allclose(demo.t, run.times)
    assert set(demo.objects) == {"object", "target"}
    err = perception_error(run, demo)
    # bounds: measured 10 mm / 2.0 deg / 1.0 deg / object 14 mm at 480x360, 5 fps (docs/demonstrator.md)
    assert err["position_error_mm_median"] < 25.0
    assert err["angle_error_deg_median"] < 5.0
    assert err["joint_error_deg_median"] < 3.0
    assert err["objects_mm_median"]["object"] < 30.0
    assert err["grasp_agreement"] > 0.8
    folder = write_run_files(run, tmp_path / "rec")
    intrinsics, world_T_camera = load_camera(folder / "camera.yaml")
    assert_allclose(world_T_camera, run.camera.world_T_camera, atol=1e-9)
    assert_allclose(intrinsics.K, run.camera.intrinsics)
    mm = load_marker_map(folder / "markers.yaml")
    assert mm.compounds.keys() == run.marker_map.compounds.keys()
    assert len(list((folder / "frames").glob("*.png"))) == len(run.frames)


def test_cli_writes_ground_truth_demonstrations(tmp_path):
    from dbnimit.cli import main

    assert main(["demonstrate", "whiteboard", "-o", str(tmp_path / "wb"), "--demos", "1", "--seed", "4"]) == 0
    demos = load_demonstrations(tmp_path / "wb")
    assert [d.name for d in demos] == ["whiteboard_00"]
    assert "board" in demos[0].objects and demos[0].metadata["context"]["board_size"]


def _ray_errors_of_rendered_box(refinement: str) -> np.ndarray:
    """Signed error (m) along the viewing ray of every marker detected on the demonstrator's rendered
    box at 12 known poses on the pick-and-place table (positive = estimated too far from the camera)."""
    import cv2
    from scipy.spatial.transform import Rotation

    from dbnimit.demonstrator.markers import marker_map, object_boxes
    from dbnimit.demonstrator.perceive import camera_intrinsics
    from dbnimit.demonstrator.recording import default_camera
    from dbnimit.demonstrator.scene import DemoScene
    from dbnimit.perception.markers import MarkerDetector
    from dbnimit.poses import pose_to_matrix

    bodies = [{"name": "object", "half_extents": [0.05] * 3, "faces": {"+x": 20, "-x": 21, "+y": 22, "-y": 23, "+z": 24}}]
    box = object_boxes(bodies)[0]
    lengths = marker_map([box]).compounds["object"].marker_lengths
    camera = default_camera("pick_and_place")
    detector = MarkerDetector("DICT_4X4_50", camera_intrinsics(camera), None, lengths, refinement=refinement)
    away = pose_to_matrix(np.array([0.0, 0.0, -5.0]))            # HAL out of view
    errors = []
    with DemoScene(bodies) as scene:
        for k, (x, y, yaw) in enumerate([(x, y, yaw) for x in (0.33, 0.45) for y in (-0.3, -0.16, 0.1)
                                         for yaw in (-25.0, 20.0)]):
            world_T_box = pose_to_matrix(np.array([x, y, 0.77]), Rotation.from_euler("z", yaw, degrees=True).as_quat())
            scene.show(np.zeros(6), {"upper_arm": away, "forearm": away, "hand": away, "object": world_T_box})
            image = cv2.cvtColor(scene.render(camera), cv2.COLOR_RGB2BGR)
            for det in detector.detect(image, camera.world_T_camera):
                truth = world_T_box @ box.carrier_T_markers()[det.marker_id]
                ray = truth[:3, 3] - camera.world_T_camera[:3, 3]
                errors.append((det.world_T_marker[:3, 3] - truth[:3, 3]) @ ray / np.linalg.norm(ray))
    return np.array(errors)


def test_rendered_markers_have_no_depth_bias():
    # measured (29 markers, ~1.1 m, 23 px squares): edges median +4.0 mm, |error| median 10.6 mm;
    # cornerSubPix alone median +29.7 mm (every marker estimated too far from the camera)
    edges = _ray_errors_of_rendered_box("edges")
    subpix = _ray_errors_of_rendered_box("subpix")
    assert len(edges) >= 25 and len(subpix) >= 25
    assert abs(np.median(edges)) < 0.006
    assert np.median(np.abs(edges)) < 0.015
    assert np.median(subpix) > 0.015


def test_pipeline_demonstrations_save_side_by_side_under_distinct_names(tmp_path):
    from dbnimit import pipeline
    from dbnimit.demonstration import save_demonstrations

    runs = pipeline.demonstrate_stage("pick_and_place", 2, seed=0, progress=False)
    assert [r.truth.name for r in runs] == [r.name for r in runs] == ["pick_and_place_00", "pick_and_place_01"]
    save_demonstrations(tmp_path, [r.truth for r in runs])          # duplicate names raised a DataError here
    loaded = load_demonstrations(tmp_path)
    assert [d.name for d in loaded] == ["pick_and_place_00", "pick_and_place_01"]
    assert_allclose(loaded[1].effector.position, runs[1].truth.effector.position)
