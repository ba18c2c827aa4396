"""Boards as bodies of the marker map (perception.boards) and the robust compound pose on them, against one plain
OpenCV PnP over all corners, on boards rendered with exact truth."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dbnimit.errors import ConfigError
from dbnimit.perception.boards import BoardSpec, board_compound
from dbnimit.perception.camera_model import CameraIntrinsics
from dbnimit.perception.compounds import compound_pnp, observe_compound
from dbnimit.perception.marker_map import MarkerMap
from dbnimit.perception.markers import MarkerDetector, marker_corner_points
from dbnimit.perception.synthetic import render_board

K = CameraIntrinsics(fx=620.0, fy=620.0, cx=319.5, cy=239.5, width=640, height=480,
                     dist=np.array([-0.12, 0.03, 0.0, 0.0, 0.0]))
BOARD = {"type": "charuco", "squares": [7, 5], "square_length": 0.04, "marker_length": 0.03}
SPEC = BoardSpec.from_dict(BOARD, default_dictionary="DICT_4X4_50")


def test_board_markers_sit_where_opencv_puts_them_turned_180_degrees_about_x():
    compound = board_compound("board", SPEC)
    board = SPEC.opencv_board()
    for marker_id, corners in zip(np.asarray(board.getIds()).ravel(), board.getObjPoints()):
        T = compound.compound_T_markers[int(marker_id)]
        mine = marker_corner_points(compound.marker_lengths[int(marker_id)]) @ T[:3, :3].T + T[:3, 3]
        assert np.allclose(mine, np.asarray(corners).reshape(4, 3), atol=1e-9)
        assert np.allclose(T[:3, :3], np.diag([1.0, -1.0, -1.0]))   # Rx(180°): y down, z into the print
    assert len(compound.compound_T_markers) == 17


def board_pose(rng, distance: float) -> np.ndarray:
    R = Rotation.from_rotvec(np.r_[rng.uniform(-0.7, 0.7, 2), rng.uniform(-np.pi, np.pi)]).as_matrix()
    centre = np.array([0.14, 0.10, 0.0])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.r_[rng.uniform(-0.1, 0.1, 2) * distance, distance] - R @ centre
    return T


def errors(camera_T_board: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    p = float(np.linalg.norm(camera_T_board[:3, 3] - truth[:3, 3]))
    r = float((Rotation.from_matrix(camera_T_board[:3, :3]).inv() * Rotation.from_matrix(truth[:3, :3])).magnitude())
    return p, r


def plain_pnp(detections, board) -> np.ndarray:
    """One cv2.solvePnP over every detected marker corner, in OpenCV's board frame (the baseline)."""
    where = {int(i): np.asarray(c).reshape(4, 3) for i, c in zip(np.asarray(board.getIds()).ravel(), board.getObjPoints())}
    obj = np.concatenate([where[d.marker_id] for d in detections])
    img = np.concatenate([d.corners for d in detections])
    ok, rvec, tvec = cv2.solvePnP(obj, img, K.K, K.dist, flags=cv2.SOLVEPNP_ITERATIVE)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = cv2.Rodrigues(rvec)[0], tvec.ravel()
    return T


@pytest.fixture(scope="module")
def views():
    rng = np.random.default_rng(11)
    compound = board_compound("board", SPEC)
    detector = MarkerDetector("DICT_4X4_50", K, None, compound.marker_lengths)
    out = []
    for k in range(8):
        truth = board_pose(rng, rng.uniform(0.45, 0.9))
        image = render_board(K, truth, SPEC, noise_std=2.0, blur_px=0.6, rng=rng)
        dets = detector.detect(image)
        if len(dets) >= 6:
            out.append((truth, dets))
    return compound, out


def test_board_pose_is_as_accurate_as_one_pnp_over_all_corners(views):
    compound, seen = views
    assert len(seen) >= 6
    ours, plain = [], []
    for truth, dets in seen:
        obs = observe_compound(compound, dets, intrinsics=K)
        assert len(obs.marker_ids) >= 0.8 * len(dets)          # sharp renders: (almost) nothing dropped
        ours.append(errors(obs.world_T_compound, truth))
        plain.append(errors(plain_pnp(dets, SPEC.opencv_board()), truth))
    ours, plain = np.array(ours), np.array(plain)
    assert np.median(ours[:, 0]) <= 1.2 * np.median(plain[:, 0]) + 1e-4
    assert np.median(ours[:, 1]) <= 1.2 * np.median(plain[:, 1]) + 1e-4
    assert np.median(ours[:, 0]) < 0.003


def test_board_outliers_are_dropped_but_never_most_markers(views):
    """Three markers' corners moved by 4 px (mis-detections): they are dropped and the pose stays as good;
    with more than half the markers moved, at most a minority is ever dropped."""
    compound, seen = views
    for truth, dets in seen[:3]:
        clean = observe_compound(compound, dets, intrinsics=K)
        moved = [replace(d, corners=d.corners + [4.0, -3.0]) if i in (1, 4, 6) else d for i, d in enumerate(dets)]
        obs = observe_compound(compound, moved, intrinsics=K)
        assert not {moved[i].marker_id for i in (1, 4, 6)} & set(obs.marker_ids)
        assert len(obs.marker_ids) == len(dets) - 3
        assert np.linalg.norm(obs.position - clean.position) < 0.002
        noisy = [replace(d, corners=d.corners + np.random.default_rng(i).normal(0, 3.0, (4, 2)))
                 if i % 3 else d for i, d in enumerate(dets)]
        joint = compound_pnp(compound, noisy, K, clean.world_T_compound)
        assert joint is not None and len(joint.marker_ids) >= (len(dets) + 1) // 2


def test_a_board_marker_may_also_be_read_alone_and_maps_are_checked():
    data = {"dictionary": "DICT_4X4_50",
            "compounds": {"board": {"board": BOARD},
                          "cup": {"marker_length": 0.03, "markers": {3: {"position": [0, 0, 0.05]}}},
                          "hand": {"marker_length": 0.05, "markers": {30: None}}},
            "effector": "hand", "ink_spread": 0.0003}
    marker_map = MarkerMap.from_dict(data, "map.yaml")
    assert marker_map.boards == ("board",) and marker_map.ink_spread == 0.0003
    assert 3 in marker_map.compounds["board"].compound_T_markers and 3 in marker_map.compounds["cup"].compound_T_markers
    bad = {**data, "compounds": {**data["compounds"], "cup": {"marker_length": 0.05, "markers": {3: None}}}}
    with pytest.raises(ConfigError, match="marker id 3 is 0.05 m here but 0.03 m"):
        MarkerMap.from_dict(bad, "map.yaml")
    twice = {**data, "compounds": {**data["compounds"], "mug": {"marker_length": 0.03, "markers": {3: None}}}}
    with pytest.raises(ConfigError, match="already belongs"):
        MarkerMap.from_dict(twice, "map.yaml")
    with pytest.raises(ConfigError, match=r"compounds.board.board.squares"):
        MarkerMap.from_dict({**data, "compounds": {"board": {"board": {**BOARD, "squares": [7]}}}}, "map.yaml")


def test_record_reads_markers_at_their_apparent_size():
    """A print whose white spread 0.4 mm into every black edge: the 30 mm markers appear 29.2 mm wide, and a pose
    from one of them is 2.7 % too far (the board as a whole hardly suffers: its scale is the spacing of its
    markers). With the map's ink_spread (what dbnimit calibrate measures) record reads them at their apparent
    size. Marker 3 is read alone and as part of the board."""
    from dbnimit.perception.record import record_frames

    rng = np.random.default_rng(21)
    truths = [board_pose(rng, d) for d in (0.6, 0.75, 0.9)]
    frames = [(k / 5.0, render_board(K, T, SPEC, ink_spread=0.0004, noise_std=1.5, rng=rng), f"p{k}")
              for k, T in enumerate(truths)]
    data = {"dictionary": "DICT_4X4_50", "effector": "board",
            "compounds": {"board": {"board": BOARD}, "m3": {"marker_length": 0.03, "markers": {3: None}}}}
    board_T_m3 = board_compound("board", SPEC).compound_T_markers[3]
    errors = {}
    for spread in (None, 0.0004):
        marker_map = MarkerMap.from_dict({**data, **({"ink_spread": spread} if spread else {})}, "map.yaml")
        rec = record_frames(frames, K, marker_map, motion="stills")
        errors[spread] = np.median([np.linalg.norm(o.position - (T @ board_T_m3)[:3, 3])
                                    for o, T in zip(rec.observations["m3"], truths)])
        assert rec.demonstration.metadata["ink_spread"] == (spread or 0.0)
    assert errors[None] > 0.01                     # ~2.7 % of 0.6-0.9 m
    assert errors[0.0004] < 0.2 * errors[None]
    # the camera file's value is used when the map states none
    rec = record_frames(frames, K, MarkerMap.from_dict(data, "map.yaml"), motion="stills", ink_spread=0.0004)
    assert rec.demonstration.metadata["ink_spread"] == 0.0004


def test_predicted_marker_sigma_matches_the_errors_of_rendered_markers():
    """Single 5 cm markers at 0.3-1.5 m seen at 0-60 deg (grey noise 2, the renderer the default corner noise
    0.11 px was measured on): median position error / predicted per-axis sigma near 1, near and far alike."""
    from dbnimit.perception.camera_model import CornerNoiseModel
    from dbnimit.perception.markers import get_dictionary
    from dbnimit.perception.synthetic import render_markers

    camera = CameraIntrinsics(fx=554.0, fy=554.0, cx=319.5, cy=239.5, width=640, height=480)
    dictionary = get_dictionary("DICT_4X4_50")
    detector = MarkerDetector(dictionary, camera, 0.05)
    model = CornerNoiseModel()
    rng = np.random.default_rng(8)
    ratios = {"near": [], "far": []}
    for k in range(60):
        distance = rng.uniform(0.3, 0.6) if k % 2 else rng.uniform(0.9, 1.5)
        ray = np.r_[rng.uniform(-0.15, 0.15, 2), 1.0]
        ray /= np.linalg.norm(ray)
        facing = Rotation.align_vectors([-ray], [[0.0, 0.0, 1.0]])[0]
        axis = np.cross(ray, rng.normal(size=3))
        tilt = Rotation.from_rotvec(rng.uniform(0.0, np.radians(60)) * axis / np.linalg.norm(axis))
        T = np.eye(4)
        T[:3, :3] = (tilt * facing * Rotation.from_euler("z", rng.uniform(0, 2 * np.pi))).as_matrix()
        T[:3, 3] = distance * ray
        found = detector.detect(render_markers(camera, [T], [7], dictionary, 0.05, noise_std=2.0, rng=rng))
        if not found:
            continue
        d = found[0]
        sigma_p, _ = model.marker_sigmas(d.camera_T_marker, d.marker_length, d.cos_angle, camera)
        error = np.linalg.norm(d.camera_T_marker[:3, 3] - T[:3, 3])
        ratios["near" if k % 2 else "far"].append(error * np.sqrt(np.pi / 8.0) / sigma_p)
    everything = ratios["near"] + ratios["far"]
    assert len(everything) >= 50
    assert 0.7 <= np.median(everything) <= 1.5, np.median(everything)
    assert 0.5 <= np.median(ratios["near"]) / np.median(ratios["far"]) <= 2.0
