"""Perception (thesis §4.1): marker poses, noise model, compound fusion, tracking, HAL joints, `dbnimit record`."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from dbnimit.errors import ConfigError, DataError
from dbnimit.perception.camera_model import CameraIntrinsics, MarkerNoiseModel, fit_noise_model, load_camera
from dbnimit.perception.compounds import Compound, box_compound, face_T_marker, fuse_poses, observe_compound
from dbnimit.perception.hal_joints import hal_joint_angles, hal_segment_rotations
from dbnimit.perception.marker_map import MarkerMap, load_marker_map
from dbnimit.perception.markers import MarkerDetection, MarkerDetector, generate_marker_image, get_dictionary
from dbnimit.perception.record import iter_frames, record_frames
from dbnimit.perception.synthetic import hal_compound_poses, look_at, render_compounds, render_markers
from dbnimit.perception.tracking import TrackerSettings, track_poses
from dbnimit.poses import pose_to_matrix

K = CameraIntrinsics(fx=554.0, fy=554.0, cx=319.5, cy=239.5, width=640, height=480)
DICT = get_dictionary("DICT_4X4_50")


def _tilted_pose(distance: float, angle_deg: float, spin_deg: float, offset=(0.0, 0.0)) -> np.ndarray:
    """camera_T_marker facing the camera, tilted about the camera x axis by ``angle_deg``."""
    T = np.eye(4)
    R = Rotation.from_euler("x", angle_deg, degrees=True) * Rotation.from_euler("x", 180, degrees=True) \
        * Rotation.from_euler("z", spin_deg, degrees=True)
    T[:3, :3] = R.as_matrix()
    T[:3, 3] = [offset[0], offset[1], distance]
    return T


def _rot_err_deg(A: np.ndarray, B: np.ndarray) -> float:
    return float(np.degrees((Rotation.from_matrix(A[:3, :3]).inv() * Rotation.from_matrix(B[:3, :3])).magnitude()))


# ----------------------------------------------------------------------------------- markers
def test_marker_pose_on_synthetic_image_matches_ground_truth():
    detector = MarkerDetector(DICT, K, 0.05)
    rng = np.random.default_rng(3)
    world_T_camera = look_at([0.2, -0.5, 1.0], [0.2, 0.0, 1.0])
    pos_err, rot_err = [], []
    for k, (d, a) in enumerate([(0.4, 30), (0.5, 40), (0.6, 25), (0.45, 50)]):
        T = _tilted_pose(d, a, 40 * k, offset=(0.03 * k - 0.04, 0.02))
        image = render_markers(K, [T], [11], DICT, 0.05, noise_std=2.0, rng=rng)
        (det,) = detector.detect(image, world_T_camera)
        assert det.marker_id == 11
        world_T_marker = world_T_camera @ T
        pos_err.append(np.linalg.norm(det.world_T_marker[:3, 3] - world_T_marker[:3, 3]))
        rot_err.append(_rot_err_deg(det.world_T_marker, world_T_marker))
        assert_allclose(det.distance, d, rtol=0.03)
        true_cos = T[:3, 2] @ (-T[:3, 3] / np.linalg.norm(T[:3, 3]))  # angle to the ray, not the optical axis
        assert_allclose(det.cos_angle, true_cos, atol=0.01)
        p, q = det.world_pose()
        assert_allclose(pose_to_matrix(p, q), det.world_T_marker, atol=1e-9)
    assert np.median(pos_err) < 0.003 and max(pos_err) < 0.006
    assert np.median(rot_err) < 1.0 and max(rot_err) < 2.0


def test_detector_ignores_unmapped_ids_and_checks_image_size():
    T = _tilted_pose(0.5, 30, 0)
    image = render_markers(K, [T], [4], DICT, 0.05)
    assert MarkerDetector(DICT, K, default_length=None, marker_lengths={9: 0.05}).detect(image) == []
    with pytest.raises(DataError, match="640x480"):
        MarkerDetector(DICT, K).detect(image[:200])
    printed = generate_marker_image(DICT, 4, pixels=100, margin=0.25)
    assert printed.shape == (150, 150) and printed[0, 0] == 255 and printed[30, 30] == 0


# ------------------------------------------------------------------------------- noise model
def test_noise_model_grows_with_distance_and_viewing_angle():
    model = MarkerNoiseModel()
    d = np.linspace(0.2, 2.0, 10)
    cos = np.cos(np.radians(np.linspace(0, 80, 10)))
    sp_d, sr_d = model.sigmas(d, 1.0)
    sp_a, sr_a = model.sigmas(0.8, cos)
    for s in (sp_d, sr_d, sp_a, sr_a):
        assert np.all(np.diff(s) > 0)
    sp, _ = model.sigmas(1.0, 1.0)
    sp2, _ = model.sigmas(2.0, 1.0)
    assert_allclose(sp2 / sp, 4.0, rtol=1e-6)  # pure d^2 growth with the fitted constants (a = 0)


def test_fit_noise_model_recovers_known_constants():
    rng = np.random.default_rng(0)
    truth = MarkerNoiseModel(position_a=1e-4, position_b=2e-5, rotation_a=2e-3, rotation_b=5e-5)
    d = rng.uniform(0.3, 1.5, 4000)
    cos = np.cos(rng.uniform(0, np.radians(70), 4000))
    sp, sr = truth.sigmas(d, cos)
    pe = np.linalg.norm(rng.normal(size=(4000, 3)) * sp[:, None], axis=1)
    re = np.linalg.norm(rng.normal(size=(4000, 3)) * sr[:, None], axis=1)
    fitted = fit_noise_model(d, cos, pe, re, marker_length=0.05)
    fp, fr = fitted.sigmas(d, cos)
    assert_allclose(np.median(fp / sp), 1.0, atol=0.05)
    assert_allclose(np.median(fr / sr), 1.0, atol=0.05)


# ------------------------------------------------------------------------------------ compounds
def _detection(marker_id: int, world_T_marker: np.ndarray, world_T_camera: np.ndarray, length=0.05) -> MarkerDetection:
    camera_T_marker = np.linalg.inv(world_T_camera) @ world_T_marker
    t = camera_T_marker[:3, 3]
    return MarkerDetection(marker_id, np.zeros((4, 2)), camera_T_marker, world_T_marker, float(np.linalg.norm(t)),
                           float(camera_T_marker[:3, 2] @ (-t / np.linalg.norm(t))), 0.0, length)


def _perturbed(T: np.ndarray, rng, sp: float, sr: float) -> np.ndarray:
    out = T.copy()
    out[:3, :3] = Rotation.from_rotvec(rng.normal(0, sr, 3)).as_matrix() @ T[:3, :3]
    out[:3, 3] += rng.normal(0, sp, 3)
    return out


def test_compound_fusion_of_two_markers_exact_and_better_on_average():
    cube = box_compound("hand", {"-y": 1, "+x": 2}, [0.04, 0.04, 0.04])
    world_T_compound = pose_to_matrix([0.3, 0.2, 1.0], Rotation.from_euler("zyx", [0.4, -0.2, 0.3]).as_quat())
    world_T_camera = look_at([1.0, -0.8, 1.2], [0.3, 0.2, 1.0])
    markers = {i: world_T_compound @ cube.compound_T_markers[i] for i in (1, 2)}
    exact = observe_compound(cube, [_detection(i, T, world_T_camera) for i, T in markers.items()])
    assert exact.marker_ids == (1, 2)
    assert_allclose(exact.world_T_compound, world_T_compound, atol=1e-9)
    assert observe_compound(cube, [_detection(7, markers[1], world_T_camera)]) is None
    rng = np.random.default_rng(1)
    fused_p, fused_r, single_p, single_r = [], [], {1: [], 2: []}, {1: [], 2: []}
    for _ in range(300):
        dets = [_detection(i, _perturbed(T, rng, 0.004, 0.02), world_T_camera) for i, T in markers.items()]
        for weighting in ("noise",):
            obs = observe_compound(cube, dets, weighting=weighting)
            fused_p.append(np.linalg.norm(obs.position - world_T_compound[:3, 3]))
            fused_r.append(_rot_err_deg(obs.world_T_compound, world_T_compound))
        for det in dets:
            alone = observe_compound(cube, [det])
            single_p[det.marker_id].append(np.linalg.norm(alone.position - world_T_compound[:3, 3]))
            single_r[det.marker_id].append(_rot_err_deg(alone.world_T_compound, world_T_compound))
        assert obs.sigma_position < min(observe_compound(cube, [d]).sigma_position for d in dets)
    for i in (1, 2):
        assert np.mean(fused_p) <= np.mean(single_p[i])
        assert np.mean(fused_r) <= np.mean(single_r[i])


def test_fuse_poses_two_rotations_lies_on_slerp_geodesic():
    qa = Rotation.from_euler("z", 0.0).as_quat()
    qb = Rotation.from_euler("z", 1.0).as_quat()
    p, q = fuse_poses(np.array([[0.0, 0, 0], [1.0, 0, 0]]), np.array([qa, qb]), np.array([3.0, 1.0]))
    assert_allclose(p, [0.25, 0, 0])
    rv = Rotation.from_quat(q).as_rotvec()
    assert_allclose(rv[:2], 0.0, atol=1e-12)
    assert 0.0 < rv[2] < 0.5  # weighted towards the heavier estimate


def test_compound_resolves_flip_ambiguity_from_a_second_marker():
    cube = box_compound("c", {"-y": 1, "+x": 2}, [0.04, 0.04, 0.04])
    world_T_compound = pose_to_matrix([0.0, 0.0, 1.0], [0, 0, 0, 1])
    world_T_camera = look_at([0.5, -1.0, 1.0], [0.0, 0.0, 1.0])
    good = {i: world_T_compound @ cube.compound_T_markers[i] for i in (1, 2)}
    flipped = good[1].copy()
    flipped[:3, :3] = Rotation.from_euler("x", 25, degrees=True).as_matrix() @ good[1][:3, :3]
    d1 = _detection(1, flipped, world_T_camera)
    d1 = MarkerDetection(**{**d1.__dict__, "alternative_world_T_marker": good[1], "ambiguity": 0.9})
    obs = observe_compound(cube, [d1, _detection(2, good[2], world_T_camera)])
    assert_allclose(obs.world_T_compound, world_T_compound, atol=1e-9)
    alone = observe_compound(cube, [d1])
    assert alone.alternative_quat is not None
    assert_allclose(pose_to_matrix(alone.alternative_position, alone.alternative_quat), world_T_compound, atol=1e-9)


# ------------------------------------------------------------------------------------- tracking
def _spinning_trajectory(T: int = 80, fps: float = 5.0):
    t = np.arange(T) / fps
    pos = np.column_stack([0.3 * np.sin(0.5 * t), 0.2 * np.cos(0.4 * t), 0.05 * t])
    rot = Rotation.from_rotvec(np.column_stack([np.zeros(T), np.zeros(T), 0.9 * t])) * Rotation.from_euler("x", 0.3)
    return t, pos, rot  # the z angle passes +-pi twice


def test_tracker_reduces_noise_and_fills_gaps_across_pi():
    t, pos, rot = _spinning_trajectory()
    rng = np.random.default_rng(2)
    sp, sr = 0.005, 0.03
    meas_p = pos + rng.normal(0, sp, pos.shape)
    meas_r = Rotation.from_rotvec(rng.normal(0, sr, (len(t), 3))) * rot
    raw_p = np.linalg.norm(meas_p - pos, axis=1).mean()
    raw_r = (meas_r * rot.inv()).magnitude().mean()
    settings = TrackerSettings(acceleration_noise=0.05, angular_acceleration_noise=0.05)
    full = track_poses(t, meas_p, meas_r.as_quat(), sp, sr, settings)
    assert np.linalg.norm(full.position - pos, axis=1).mean() < 0.8 * raw_p
    assert (Rotation.from_quat(full.quat) * rot.inv()).magnitude().mean() < 0.8 * raw_r
    assert np.all(np.sum(full.quat[1:] * full.quat[:-1], axis=1) > 0)  # sign-continuous
    gap = np.zeros(len(t), bool)
    gap[30:36] = True
    gap[rng.random(len(t)) < 0.2] = True
    gap[0] = False
    p, q = meas_p.copy(), meas_r.as_quat()
    p[gap], q[gap] = np.nan, np.nan
    for smooth in (False, True):
        tracked = track_poses(t, p, q, sp, sr, TrackerSettings(acceleration_noise=0.05, angular_acceleration_noise=0.05,
                                                                 smooth=smooth))
        assert not tracked.measured[gap].any() and tracked.measured[~gap].all()
        err_p = np.linalg.norm(tracked.position - pos, axis=1)
        err_r = (Rotation.from_quat(tracked.quat) * rot.inv()).magnitude()
        assert err_p[gap].mean() < 0.03 and err_r[gap].mean() < 0.1
        # covariance grows inside the 6-frame gap (filter) / peaks in its middle (smoother)
        std = tracked.position_std
        if smooth:
            assert std[32] > std[29] and std[33] > std[36]
        else:
            assert np.all(np.diff(std[30:36]) > 0)
    assert_allclose(track_poses(t, meas_p, meas_r.as_quat(), sp, sr).t, t)


def test_tracker_picks_the_alternative_that_fits_the_motion():
    t, pos, rot = _spinning_trajectory(40)
    wrong = Rotation.from_euler("y", 40, degrees=True) * rot
    use_wrong = np.zeros(len(t), bool)
    use_wrong[5::4] = True
    quats = np.where(use_wrong[:, None], wrong.as_quat(), rot.as_quat())
    alt = np.where(use_wrong[:, None], rot.as_quat(), np.nan)
    alt_p = np.where(use_wrong[:, None], pos, np.nan)
    tracked = track_poses(t, pos, quats, 0.002, 0.01, None, alt_p, alt)
    assert (Rotation.from_quat(tracked.quat) * rot.inv()).magnitude().max() < np.radians(2)
    with pytest.raises(DataError, match="no frame"):
        track_poses(t, np.full((len(t), 3), np.nan), np.full((len(t), 4), np.nan), 0.01, 0.01)


# ------------------------------------------------------------------------------------ HAL joints
def test_hal_joint_angles_round_trip_against_the_hal_chain():
    import dbnimit.robots

    chain = dbnimit.robots.load("hal")
    rng = np.random.default_rng(4)
    q = rng.uniform(-1.3, 1.3, (40, 6))
    frames = chain.fk(q, all_links=True)
    names = chain.link_names
    R = {n: Rotation.from_matrix(frames[:, names.index(n), :3, :3]) for n in ("torso", "upper_arm", "forearm")}
    recovered = hal_joint_angles(R["upper_arm"].as_quat(), R["forearm"].as_quat(), R["torso"].as_quat(), unwrap=False)
    assert_allclose(recovered, q, atol=1e-9)
    upper, fore = hal_segment_rotations(q)
    assert_allclose(upper.as_matrix(), frames[:, names.index("upper_arm"), :3, :3], atol=1e-9)
    assert_allclose(fore.as_matrix(), frames[:, names.index("forearm"), :3, :3], atol=1e-9)
    # the thesis's printed order rot(M_i+1)^-1 rot(M_i) would give the inverse joint rotation instead
    thesis_order = (R["upper_arm"].inv() * R["torso"]).as_euler("ZYX")
    assert not np.allclose(thesis_order, q[:, :3], atol=1e-3)
    # synthetic compounds sit on the chain: the hand compound at the effector
    poses = hal_compound_poses(q, frames[0, names.index("shoulder")])
    assert_allclose(poses["hand"], chain.fk(q), atol=1e-9)


def test_hal_joint_angles_continuous_over_time():
    s = np.linspace(0, 1, 50)
    q = np.column_stack([2.5 + 1.5 * s, 0.2 * s, -2.8 - s, 0.1 * s, 0.3 * s, 3.0 + s])  # crosses +-pi
    upper, fore = hal_segment_rotations(q)
    recovered = hal_joint_angles(upper.as_quat(), fore.as_quat())
    assert np.max(np.abs(np.diff(recovered, axis=0))) < 0.2
    assert_allclose(np.cos(recovered - q), 1.0, atol=1e-9)


# --------------------------------------------------------------------------------- record / CLI
MAP = {
    "dictionary": "DICT_4X4_50",
    "marker_length": 0.05,
    "compounds": {
        "upper": {"box": {"half_extents": [0.04, 0.04, 0.04], "faces": {"+y": 0, "-y": 1, "+z": 2, "-z": 3}}},
        "fore": {"box": {"half_extents": [0.04, 0.04, 0.04], "faces": {"+y": 4, "-y": 5, "+z": 6, "-z": 7}}},
        "hand": {"box": {"half_extents": [0.04, 0.04, 0.04], "faces": {"+y": 8, "-y": 9, "+z": 10, "-z": 11, "+x": 12}}},
        "mug": {"marker_length": 0.06, "markers": {20: {"position": [0.0, -0.05, 0.0],
                                                        "orientation": [0.7071068, 0.0, 0.0, 0.7071068]}}},
    },
    "effector": "hand",
    "arm": {"upper_arm": "upper", "forearm": "fore"},
}


def _hal_scene(frames: int):
    s = np.linspace(0, 1, frames)
    q = np.column_stack([0.4 * np.sin(2 * np.pi * s), 0.2 * s, 0.5 * np.sin(np.pi * s), 0.6 * s, 0.2 * s, -0.4 + 0.2 * s])
    shoulder = np.eye(4)
    shoulder[:3, 3] = [0.0, 0.0, 1.05]
    return q, hal_compound_poses(q, shoulder), look_at([0.35, -0.8, 1.15], [0.35, 0.0, 1.0])


def test_record_command_on_a_folder_of_synthetic_images(tmp_path):
    from dbnimit import load_demonstrations
    from dbnimit.cli import main

    marker_map = MarkerMap.from_dict(MAP)
    q, poses, world_T_camera = _hal_scene(8)
    mug = pose_to_matrix([0.5, -0.1, 0.8], [0, 0, 0, 1])
    folder = tmp_path / "take 1"
    folder.mkdir()
    rng = np.random.default_rng(5)
    for k in range(len(q)):
        placed = [(marker_map.compounds["upper"], poses["upper_arm"][k]), (marker_map.compounds["fore"], poses["forearm"][k]),
                  (marker_map.compounds["hand"], poses["hand"][k]), (marker_map.compounds["mug"], mug)]
        cv2.imwrite(str(folder / f"frame_{k:03d}.png"), render_compounds(K, world_T_camera, placed, marker_map.dictionary,
                                                                          noise_std=2.0, rng=rng))
    (tmp_path / "notes.txt").write_text("not an image")
    p, quat = world_T_camera[:3, 3], Rotation.from_matrix(world_T_camera[:3, :3]).as_quat()
    (tmp_path / "camera.yaml").write_text(yaml.safe_dump({**K.to_dict(), "world_T_camera": {
        "position": p.tolist(), "orientation": quat.tolist()}}))
    (tmp_path / "markers.yaml").write_text(yaml.safe_dump(MAP))
    out = tmp_path / "demos"
    code = main(["record", str(folder), "--intrinsics", str(tmp_path / "camera.yaml"),
                 "--markers", str(tmp_path / "markers.yaml"), "-o", str(out)])
    assert code == 0
    (demo,) = load_demonstrations(out)
    assert demo.name == "take_1" and demo.length == len(q)
    assert_allclose(demo.t, np.arange(len(q)) / 5.0)
    assert np.median(np.linalg.norm(demo.effector.position - poses["hand"][:, :3, 3], axis=1)) < 0.03
    assert np.median(np.abs(demo.joints - q)) < np.radians(6)
    assert np.linalg.norm(demo.objects["mug"].position - mug[:3, 3], axis=1).max() < 0.02
    assert set(demo.objects) == {"mug"} and demo.metadata["seen_fraction"]["mug"] == 1.0


def test_record_errors_name_the_file_and_the_key(tmp_path):
    bad = tmp_path / "camera.yaml"
    bad.write_text(yaml.safe_dump({"fx": 500, "fy": 500, "cx": 320, "width": 640, "height": 480}))
    with pytest.raises(ConfigError, match=r"camera.yaml: cy"):
        load_camera(bad)
    bad.write_text(yaml.safe_dump({**K.to_dict(), "dist": [0.1, 0.2]}))
    with pytest.raises(ConfigError, match=r"camera.yaml: dist"):
        load_camera(bad)
    markers = tmp_path / "markers.yaml"
    markers.write_text(yaml.safe_dump({**MAP, "dictionary": "DICT_9X9_7"}))
    with pytest.raises(ConfigError, match=r"markers.yaml: dictionary: unknown ArUco dictionary 'DICT_9X9_7'"):
        load_marker_map(markers)
    markers.write_text(yaml.safe_dump({**MAP, "effector": "paw"}))
    with pytest.raises(ConfigError, match=r"markers.yaml: effector"):
        load_marker_map(markers)
    dup = {**MAP, "compounds": {**MAP["compounds"], "mug": {"markers": {3: None}}}}
    markers.write_text(yaml.safe_dump(dup))
    with pytest.raises(ConfigError, match=r"markers.yaml: compounds.(mug|upper): marker id 3 already belongs to compound '(upper|mug)'"):
        load_marker_map(markers)
    markers.write_text(yaml.safe_dump({**MAP, "compounds": {"hand": {"markers": {99: None}}}}))
    with pytest.raises(ConfigError, match=r"compounds.hand.markers.99: expected a marker id 0..49"):
        load_marker_map(markers)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataError, match="found none"):
        list(iter_frames(empty))
    (empty / "broken.png").write_bytes(b"not a png")
    with pytest.raises(DataError, match=r"broken.png: not a readable image"):
        list(iter_frames(empty))
    with pytest.raises(DataError, match="not a readable video"):
        list(iter_frames(tmp_path / "markers.yaml"))
    blank = [(k / 5.0, np.full((480, 640), 200, np.uint8), f"f{k}") for k in range(3)]
    with pytest.raises(DataError, match=r"compound '(hand|upper|fore)' .* not detected in any of the 3 frames"):
        record_frames(blank, K, MarkerMap.from_dict(MAP))


def test_record_reads_a_video_file(tmp_path):
    marker_map = MarkerMap.from_dict({**MAP, "arm": None, "compounds": {"hand": MAP["compounds"]["hand"]}})
    _, poses, world_T_camera = _hal_scene(30)  # the first 6 of 30 frames: a hand moving at under 1 m/s
    path = tmp_path / "take.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (640, 480))
    if not writer.isOpened():
        pytest.skip("no MJPG video writer in this OpenCV build")
    for k in range(6):
        image = render_compounds(K, world_T_camera, [(marker_map.compounds["hand"], poses["hand"][k])], marker_map.dictionary)
        writer.write(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
    writer.release()
    frames = list(iter_frames(path))
    assert len(frames) == 6 and frames[1][0] == pytest.approx(0.1)
    rec = record_frames(frames, K, marker_map, world_T_camera)
    assert rec.demonstration.joints is None
    assert np.median(np.linalg.norm(rec.demonstration.effector.position - poses["hand"][:6, :3, 3], axis=1)) < 0.03


# ----------------------------------------------------------------------------------- PyBullet
def test_marker_on_a_pybullet_rendered_box():
    from dbnimit.sim import Camera, World

    half = 0.05
    margin = 0.25
    length = 2 * half / (1 + 2 * margin)
    texture = cv2.cvtColor(generate_marker_image(DICT, 3, pixels=400, margin=margin), cv2.COLOR_GRAY2RGB)
    world_T_box = pose_to_matrix([0.6, 0.1, 0.35], Rotation.from_euler("z", 15, degrees=True).as_quat())
    with World(robot=None) as world:
        world.add_textured_box("cube", [half] * 3, {"position": world_T_box[:3, 3].tolist(),
                                                    "orientation": Rotation.from_matrix(world_T_box[:3, :3]).as_quat().tolist()},
                               texture)
        camera = Camera.look_at([0.45, -0.45, 0.5], world_T_box[:3, 3])
        image = world.render(camera)
    Kc = camera.intrinsics
    intr = CameraIntrinsics(Kc[0, 0], Kc[1, 1], Kc[0, 2], Kc[1, 2], camera.width, camera.height)
    detections = MarkerDetector(DICT, intr, length).detect(cv2.cvtColor(image, cv2.COLOR_RGB2BGR), camera.world_T_camera)
    truth = world_T_box @ face_T_marker("-y", [half] * 3)
    best = min(detections, key=lambda d: np.linalg.norm(d.world_T_marker[:3, 3] - truth[:3, 3]))
    assert np.linalg.norm(best.world_T_marker[:3, 3] - truth[:3, 3]) < 0.008
    assert _rot_err_deg(best.world_T_marker, truth) < 3.0


def _holder_track(T: int = 30):
    from dbnimit.perception.tracking import TrackedPoses

    t = np.linspace(0.0, 6.0, T)
    position = np.c_[0.3 + 0.05 * t, -0.2 + 0.04 * t, 0.9 + 0.02 * np.sin(t)]
    quat = Rotation.from_euler("zx", np.c_[0.3 * t, 0.2 * np.sin(t)]).as_quat()
    zeros = np.zeros((T, 3))
    return t, TrackedPoses(t=t, position=position, quat=quat, velocity=zeros, angular_velocity=zeros,
                           covariance=np.tile(np.eye(12), (T, 1, 1)), measured=np.ones(T, bool))


def test_held_gap_is_filled_from_the_hand_and_a_left_object_is_not():
    from dbnimit.perception.compounds import CompoundObservation
    from dbnimit.perception.held import fill_held_gaps

    t, hand = _holder_track()
    offset, turn = np.array([0.01, -0.02, -0.07]), Rotation.from_euler("y", 0.4)
    R = Rotation.from_quat(hand.quat)
    held_p, held_q = hand.position + R.apply(offset), (R * turn).as_quat()

    def obs(p, q):
        return CompoundObservation("bottle", p, q, 0.003, 0.01, (30,))

    observations = [obs(held_p[k], held_q[k]) if (k < 8 or k > 22) else None for k in range(len(t))]
    observations[7] = obs(held_p[7] + [0.04, 0.0, 0.0], held_q[7])      # half hidden by the closing hand
    filled = fill_held_gaps(t, observations, hand)
    for k in range(8, 23):
        assert filled[k] is not None and filled[k].marker_ids == ()
        assert_allclose(filled[k].position, held_p[k], atol=1e-9)
        assert (Rotation.from_quat(filled[k].quat).inv() * Rotation.from_quat(held_q[k])).magnitude() < 1e-9
    assert filled[7].marker_ids == ()                 # the outlier between the agreeing pair is replaced
    # an object left on the table while the hand moves on: its hand-relative pose changes, no fill
    resting = [obs(np.array([0.4, -0.1, 0.8]), np.array([0, 0, 0, 1.0])) if (k < 8 or k > 22) else None
               for k in range(len(t))]
    assert all(o is None for o in fill_held_gaps(t, resting, hand)[8:23])
