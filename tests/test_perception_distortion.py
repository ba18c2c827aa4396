"""Edge-line corners through a distorting lens (perception.edge_refine with ``lens``): the lines are fitted to the
undistorted edge points, so a marker's curved edges do not bend its corners."""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from dbnimit.perception.boards import BoardSpec
from dbnimit.perception.camera_model import CameraIntrinsics
from dbnimit.perception.edge_refine import edge_corners
from dbnimit.perception.markers import get_dictionary
from dbnimit.perception.synthetic import render_board

SPEC = BoardSpec.from_dict({"type": "charuco", "squares": [7, 5], "square_length": 0.04, "marker_length": 0.03,
                            "dictionary": "DICT_4X4_50"})
K = CameraIntrinsics(fx=600.0, fy=600.0, cx=321.5, cy=238.0, width=640, height=480,
                     dist=np.array([-0.28, 0.12, 0.0, 0.0, 0.0]))


def test_edge_lines_fitted_undistorted_find_the_true_corners_near_the_border():
    """Boards seen through a k1 = -0.28 lens, markers up to the image's border: against the true corners' projections,
    straight lines through the distorted edges leave the corners 0.04 px off in the median (0.06 px beyond 200 px from
    the centre, measured), lines through the undistorted edge points 0.016 px — at most 0.6× of it, everywhere. With
    no distortion both are the same."""
    board = SPEC.opencv_board()
    where = {int(i): np.asarray(c).reshape(4, 3) for i, c in zip(np.asarray(board.getIds()).ravel(), board.getObjPoints())}
    detector = cv2.aruco.ArucoDetector(get_dictionary("DICT_4X4_50"), cv2.aruco.DetectorParameters())
    rng = np.random.default_rng(4)
    straight, undistorted, radius = [], [], []
    for k in range(3):
        T = np.eye(4)
        T[:3, :3] = Rotation.from_rotvec(np.r_[rng.uniform(-0.4, 0.4, 2), rng.uniform(-0.3, 0.3)]).as_matrix()
        d = rng.uniform(0.35, 0.6)
        T[:3, 3] = np.r_[rng.uniform(-0.25, 0.25, 2) * d, d] - T[:3, :3] @ np.array([0.14, 0.10, 0.0])
        gray = render_board(K, T, SPEC, noise_std=1.0, rng=np.random.default_rng(k)).astype(np.float32)
        corners, ids, _ = detector.detectMarkers(gray.astype(np.uint8))
        rvec = cv2.Rodrigues(T[:3, :3])[0]
        for c, i in zip(corners, ids.ravel()):
            truth = cv2.projectPoints(where[int(i)], rvec, T[:3, 3], K.K, K.dist)[0].reshape(4, 2)
            plain, _ = edge_corners(gray, c.reshape(4, 2), 6)
            bent, sigma = edge_corners(gray, c.reshape(4, 2), 6, lens=(K.K, K.dist))
            assert sigma is not None
            straight.append(np.linalg.norm(plain - truth, axis=1).mean())
            undistorted.append(np.linalg.norm(bent - truth, axis=1).mean())
            radius.append(np.linalg.norm(truth.mean(axis=0) - [K.cx, K.cy]))
    straight, undistorted, radius = map(np.array, (straight, undistorted, radius))
    assert len(straight) >= 20
    assert np.median(undistorted) < 0.6 * np.median(straight)
    far = radius > 200
    assert far.sum() >= 5 and np.median(undistorted[far]) < 0.6 * np.median(straight[far])
    assert np.median(undistorted) < 0.03
    # no distortion: the lens changes nothing
    c = np.array([[300.0, 200.0], [340.0, 201.0], [339.0, 241.0], [299.0, 240.0]])
    image = np.full((480, 640), 230, np.float32)
    cv2.fillConvexPoly(image, np.round(c * 16).astype(np.int32), 20, lineType=cv2.LINE_AA, shift=4)
    a, _ = edge_corners(image, c + 0.3, 6)
    b, _ = edge_corners(image, c + 0.3, 6, lens=(K.K, np.zeros(5)))
    assert np.array_equal(a, b)
