"""The corner covariance with a marker's translation and deformation apart (a board's σ), lone markers whose IPPE
branch their corners cannot decide reported as ambiguous, and ``bench perception --photos`` on a folder of photos."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dbnimit.perception.boards import BoardSpec, board_compound
from dbnimit.perception.camera_model import CameraIntrinsics, CornerNoiseModel, marker_corner_points
from dbnimit.perception.compounds import compound_pnp
from dbnimit.perception.flips import BRANCH_CHI2, ambiguous_markers, branch_chi2
from dbnimit.perception.marker_map import MarkerMap
from dbnimit.perception.markers import MarkerDetector
from dbnimit.perception.record import record_frames
from dbnimit.perception.synthetic import render_board, render_markers

K = CameraIntrinsics(fx=600.0, fy=600.0, cx=319.5, cy=239.5, width=640, height=480)
SPEC = BoardSpec.from_dict({"type": "charuco", "squares": [7, 5], "square_length": 0.04, "marker_length": 0.03},
                           default_dictionary="DICT_4X4_50")


def _pose(rotvec, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


def _facing(tilt, spin: float, t) -> np.ndarray:
    """camera_T_marker: the marker facing the camera (its z towards it), spun about its normal, then tilted."""
    R = Rotation.from_rotvec(tilt) * Rotation.from_euler("x", np.pi) * Rotation.from_euler("z", spin)
    return _pose(R.as_rotvec(), t)


def _board_detections(truth: np.ndarray, corners_of: dict[int, np.ndarray]):
    """Detections of the board's markers with the given corner pixels (poses by IPPE, as the detector does)."""
    detector = MarkerDetector("DICT_4X4_50", K, None)
    return [detector._pose(i, c, SPEC.marker_length, np.eye(4), 0.05) for i, c in corners_of.items()]


@pytest.mark.parametrize("kappa", [1.0, 0.4])
def test_board_sigma_matches_monte_carlo_pnp_under_correlated_corner_noise(kappa):
    """Corner errors drawn with covariance σ² (κ² P_t + P_d) per marker (a marker's four corners shifting together κ
    times as much as independent corners would, deforming as much): the spread of the board pose refitted by
    ``cv2.solvePnP`` over 300 draws against ``compound_pnp``'s predicted position σ for that noise — within 20 %;
    and with κ = 0.4 the board's predicted σ is below the independent-corner one, a lone marker's hardly."""
    rng = np.random.default_rng(0)
    compound = board_compound("board", SPEC)
    truth = _pose([0.3, -0.2, 0.1], [-0.13, -0.09, 0.7])
    rvec = cv2.Rodrigues(truth[:3, :3])[0]
    true_px = {}
    for i, T in compound.compound_T_markers.items():
        pts = (T[:3, :3] @ marker_corner_points(SPEC.marker_length).T).T + T[:3, 3]
        true_px[i] = cv2.projectPoints(pts, rvec, truth[:3, 3], K.K, K.dist)[0].reshape(4, 2)
    sigma = 0.2
    noise = CornerNoiseModel(corner_sigma=sigma, translation_ratio=kappa)
    L = np.linalg.cholesky(sigma ** 2 * noise.marker_corner_covariance() + 1e-12 * np.eye(8))
    ids = sorted(true_px)
    obj = np.concatenate([(compound.compound_T_markers[i][:3, :3] @ marker_corner_points(SPEC.marker_length).T).T
                          + compound.compound_T_markers[i][:3, 3] for i in ids])
    errors = []
    for _ in range(300):
        img = np.concatenate([true_px[i] + (L @ rng.normal(size=8)).reshape(4, 2) for i in ids])
        _, rv, tv = cv2.solvePnP(obj, img, K.K, K.dist, rvec.copy(), truth[:3, 3].copy().reshape(3, 1), True)
        errors.append(tv.ravel() - truth[:3, 3])
    measured = float(np.sqrt(np.mean(np.sum(np.square(errors), axis=1)) / 3.0))
    dets = _board_detections(truth, true_px)
    # the board at one viewing angle: the cos³ weights are equal, the fit is plain PnP, as above
    dets = [replace(d, cos_angle=1.0, corner_sigma=None) for d in dets]
    joint = compound_pnp(compound, dets, K, truth, noise)
    assert joint.sigma_position == pytest.approx(measured, rel=0.2), (joint.sigma_position, measured)
    if kappa < 1.0:
        independent = compound_pnp(compound, dets, K, truth, replace(noise, translation_ratio=1.0))
        assert joint.sigma_position < 0.8 * independent.sigma_position
        lone = noise.marker_sigmas(dets[0].camera_T_marker, SPEC.marker_length, 1.0, K)[0]
        lone_independent = replace(noise, translation_ratio=1.0).marker_sigmas(
            dets[0].camera_T_marker, SPEC.marker_length, 1.0, K)[0]
        assert lone > 0.85 * lone_independent


def test_calibrated_corner_sigma_is_the_markers_deformation():
    """calibrate's corner σ comes from each marker's deformation about its centre: residuals that only move whole
    markers (their corners alike) give none, independent ones give their σ."""
    from dbnimit.perception.calibration import _deformation_sigma

    rng = np.random.default_rng(3)
    shifts = [np.tile(rng.normal(size=2), 4) for _ in range(400)]
    assert _deformation_sigma(shifts) == pytest.approx(0.0, abs=1e-12)
    assert _deformation_sigma([0.3 * rng.normal(size=8) for _ in range(2000)]) == pytest.approx(0.3, rel=0.08)


def test_lone_markers_whose_branches_the_corners_cannot_tell_apart_are_reported():
    """Small markers nearly face-on at 1 m with grey noise: IPPE's two solutions reproject within a few corner
    variances and such a marker is reported ambiguous; a marker at 0.3 m turned 45° is decided by its corners; a
    marker with a neighbour of the same board in view is left to the neighbours' choice (never reported)."""
    rng = np.random.default_rng(4)
    dictionary_name = "DICT_4X4_50"
    detector = MarkerDetector(dictionary_name, K, 0.03)
    noise = CornerNoiseModel(corner_sigma=0.1)
    far_frontal, near_tilted = [], []
    from dbnimit.perception.markers import get_dictionary

    dictionary = get_dictionary(dictionary_name)
    for k in range(6):
        frontal = _facing([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), 0.0], rng.uniform(0, 6),
                          [0.02, -0.01, 1.0])
        tilted = _facing([0.8, 0.0, 0.0], rng.uniform(0, 6), [0.0, 0.01, 0.3])
        for T, out in ((frontal, far_frontal), (tilted, near_tilted)):
            image = render_markers(K, [T], [5], dictionary, 0.03, noise_std=2.0, rng=rng)
            dets = detector.detect(image)
            assert [d.marker_id for d in dets] == [5]
            out.append((ambiguous_markers(dets, [], K, noise) == {5},
                        branch_chi2(dets[0], K, noise.corner_px(dets[0].cos_angle))))
    assert sum(a for a, _ in far_frontal) >= 5, far_frontal
    assert not any(a for a, _ in near_tilted) and min(c for _, c in near_tilted) > BRANCH_CHI2, near_tilted
    compound = board_compound("board", SPEC)
    truth = _pose([0.05, 0.0, 0.0], [-0.14, -0.10, 1.0])
    dets = MarkerDetector(dictionary_name, K, None, compound.marker_lengths).detect(
        render_board(K, truth, SPEC, noise_std=2.0, rng=rng))
    assert len(dets) >= 10
    assert ambiguous_markers(dets, [compound], K, noise) == set()
    assert len(ambiguous_markers(dets, [], K, noise)) >= 1        # the same markers, each alone


def test_record_marks_an_ambiguous_lone_marker_in_stills(tmp_path):
    """Two stills of a lone small marker face-on at 1 m: the poses file marks its pose ambiguous and gives the other
    IPPE solution beside it."""
    from dbnimit.perception.markers import get_dictionary

    rng = np.random.default_rng(5)
    dictionary = get_dictionary("DICT_4X4_50")
    frames = []
    for k in range(2):
        T = _facing([0.02 * k, -0.03, 0.0], 0.5 * k, [0.01, 0.0, 1.0])
        frames.append((float(k), render_markers(K, [T], [3], dictionary, 0.03, noise_std=2.0, rng=rng), f"p{k}"))
    marker_map = MarkerMap.from_dict({"dictionary": "DICT_4X4_50", "marker_length": 0.03,
                                      "compounds": {"cup": {"markers": {3: None}}}}, "test")
    rec = record_frames(frames, K, marker_map, noise=CornerNoiseModel(corner_sigma=0.1), motion="stills")
    assert rec.ambiguous.get("cup"), rec.ambiguous
    body = [f["bodies"]["cup"] for f in rec.poses()["frames"] if f["label"] in rec.ambiguous["cup"]][0]
    assert body["ambiguous"] is True and len(body["alternative"]["orientation"]) == 4
    angle = (Rotation.from_quat(body["orientation"]).inv() * Rotation.from_quat(body["alternative"]["orientation"]))
    assert angle.magnitude() > np.radians(1.0)     # a different pose, not a copy


@pytest.mark.slow
def test_bench_photos_compares_dbnimit_with_opencv_on_a_folder(tmp_path):
    """``bench perception --photos`` on 6 rendered photos of a ChArUco board with a board.yaml: dbnimit's
    intrinsics within 0.5 % of OpenCV's own calibration on the same photos, and the board's pose against the
    ChArUco-corner pose within 1.5x of one PnP over all marker corners (and under 2 mm)."""
    from dbnimit.bench._perception_photos import photos_study

    rng = np.random.default_rng(6)
    for k in range(6):
        R = Rotation.from_rotvec(np.r_[rng.uniform(-0.6, 0.6, 2), rng.uniform(-0.4, 0.4)]).as_matrix()
        d = rng.uniform(0.3, 0.55)
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = np.r_[rng.uniform(-0.2, 0.2, 2) * d, d] - R @ np.array([0.14, 0.10, 0.0])
        cv2.imwrite(str(tmp_path / f"view{k:02d}.png"), render_board(K, T, SPEC, noise_std=1.5, rng=rng))
    (tmp_path / "board.yaml").write_text("type: charuco\nsquares: [7, 5]\nsquare_length: 0.04\n"
                                         "marker_length: 0.03\ndictionary: DICT_4X4_50\n")
    study = photos_study(Path(tmp_path))
    assert "refused" not in study["dbnimit"], study["dbnimit"]
    assert max(abs(v) for v in study["difference_pct"].values()) < 0.5, study["difference_pct"]
    assert study["dbnimit"]["rms_px"] < 0.6
    poses = study["poses"]
    assert poses["views"] == 6
    assert np.median(poses["board_mm"]) < max(1.5 * np.median(poses["plain_pnp_mm"]), 0.2)
    assert np.median(poses["board_mm"]) < 2.0


def test_bench_photos_without_a_board_declaration_says_what_is_missing(tmp_path, capsys):
    """``bench perception --photos FOLDER`` with no board.yaml beside the photos: a clear error naming the file."""
    from dbnimit.cli import main

    cv2.imwrite(str(tmp_path / "a.png"), np.full((48, 64), 200, np.uint8))
    code = main(["bench", "perception", "--photos", str(tmp_path)])
    err = capsys.readouterr().err
    assert code != 0 and "board.yaml" in err and "--photos-board" in err, err
