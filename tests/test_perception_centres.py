"""The photos bench's marker-centre estimate (bench/_perception_photos._centre_pixels): the crossing of a marker's
detected corners' diagonals is the image of its centre, unmoved by ink spread that shrinks the marker."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dbnimit.perception.boards import BoardSpec, board_compound
from dbnimit.perception.camera_model import CameraIntrinsics
from dbnimit.perception.markers import MarkerDetector
from dbnimit.perception.synthetic import render_board

SPEC = BoardSpec.from_dict({"type": "charuco", "squares": [7, 5], "square_length": 0.04, "marker_length": 0.03,
                            "dictionary": "DICT_4X4_50"})
K = CameraIntrinsics(fx=600.0, fy=600.0, cx=321.5, cy=238.0, width=640, height=480,
                     dist=np.array([-0.2, 0.08, 0.0, 0.0, 0.0]))


def test_marker_centres_are_the_true_centres_under_ink_spread():
    """A board tilted 35° at 0.45 m through a distorting lens, printed with 0.6 mm ink spread: the markers' corners
    (read with the printed side) sit ≥ 0.3 px inside their true projections; the diagonals' crossings stay within
    0.15 px of the true centres' projections. The PnP over the corners at the printed size is pushed ≥ 0.5 mm
    farther (the markers read small), the PnP over the centres stays within half of that of the truth. The render's
    print is exact, so the markers' layout measured on the plane of the true pose is the declared one (within 0.1 %;
    the OpenCV tutorial print's markers measure 0.17–0.28 %, docs/perception.md), and one declared 0.3 % too small
    reads 0.3 % larger."""
    from dbnimit.bench._perception_photos import _centre_pixels, _layout_scale

    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.6, 0.2, 0.1]).as_matrix()
    T[:3, 3] = np.array([0.0, 0.0, 0.45]) - T[:3, :3] @ np.array([0.14, 0.10, 0.0])
    image = render_board(K, T, SPEC, ink_spread=0.0006, noise_std=1.0, rng=np.random.default_rng(2))
    compound = board_compound("board", SPEC)
    dets = MarkerDetector("DICT_4X4_50", K, None, compound.marker_lengths).detect(image)
    assert len(dets) >= 10
    rvec = cv2.Rodrigues(T[:3, :3])[0]
    centres = np.array([compound.compound_T_markers[d.marker_id][:3, 3] for d in dets])
    true_centres = cv2.projectPoints(centres, rvec, T[:3, 3], K.K, None)[0].reshape(-1, 2)   # undistorted image
    found = _centre_pixels(dets, K)
    assert np.median(np.linalg.norm(found - true_centres, axis=1)) < 0.15
    exact = _layout_scale(dets, compound, K, T)
    assert abs(exact) < 1e-3
    stretched = board_compound("board", SPEC)
    for T_m in stretched.compound_T_markers.values():
        T_m[:3, 3] /= 1.003
    assert _layout_scale(dets, stretched, K, T) - exact == pytest.approx(0.003, abs=2e-4)
    # the corners themselves are pulled in by the spread: the markers read small
    board = SPEC.opencv_board()
    where = {int(i): np.asarray(c).reshape(4, 3) for i, c in zip(np.asarray(board.getIds()).ravel(), board.getObjPoints())}
    true_corners = np.concatenate([cv2.projectPoints(where[d.marker_id], rvec, T[:3, 3], K.K, K.dist)[0].reshape(4, 2)
                                   for d in dets])
    corners = np.concatenate([d.corners for d in dets])
    assert np.median(np.linalg.norm(corners - true_corners, axis=1)) > 0.3
    _, _, t_centres = cv2.solvePnP(centres, found, K.K, None)
    _, _, t_corners = cv2.solvePnP(np.concatenate([where[d.marker_id] for d in dets]), corners, K.K, K.dist)
    farther = np.linalg.norm(t_corners.ravel()) - np.linalg.norm(T[:3, 3])     # measured 0.72 mm
    assert farther > 5e-4
    assert np.linalg.norm(t_centres.ravel() - T[:3, 3]) < 0.5 * farther                 # measured 0.23 mm
