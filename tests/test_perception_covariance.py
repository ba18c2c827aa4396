"""The joint board pose's 3 × 3 position covariance (compounds.compound_pnp, CompoundObservation.position_covariance)
against the spread of plain ``cv2.solvePnP`` refits, and the calibration's own term along and across the ray."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from dbnimit.perception.boards import BoardSpec, board_compound
from dbnimit.perception.camera_model import CameraIntrinsics, CornerNoiseModel, marker_corner_points
from dbnimit.perception.compounds import compound_pnp, observe_compound
from dbnimit.perception.markers import MarkerDetector

K = CameraIntrinsics(fx=600.0, fy=600.0, cx=319.5, cy=239.5, width=640, height=480)
SPEC = BoardSpec.from_dict({"type": "charuco", "squares": [7, 5], "square_length": 0.04, "marker_length": 0.03},
                           default_dictionary="DICT_4X4_50")


def _truth() -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.35, -0.25, 0.1]).as_matrix()
    T[:3, 3] = np.array([0.05, -0.03, 0.9]) - T[:3, :3] @ np.array([0.14, 0.10, 0.0])
    return T


def test_board_position_covariance_matches_monte_carlo_refits():
    """A board at 0.9 m, corners drawn with σ 0.2 px: the covariance of 300 ``cv2.solvePnP`` refits against the
    joint pose's predicted covariance (which is in the world frame; here the camera's): the long axis within 5°
    of the refits' (nearly the viewing ray), the variances along it and across within 25 %, and the long axis
    ≥ 4× the others (a board's depth is its weakest direction, which one isotropic σ cannot say)."""
    rng = np.random.default_rng(1)
    compound = board_compound("board", SPEC)
    truth = _truth()
    rvec = cv2.Rodrigues(truth[:3, :3])[0]
    ids = sorted(compound.compound_T_markers)
    obj = {i: (compound.compound_T_markers[i][:3, :3] @ marker_corner_points(SPEC.marker_length).T).T
           + compound.compound_T_markers[i][:3, 3] for i in ids}
    true_px = {i: cv2.projectPoints(obj[i], rvec, truth[:3, 3], K.K, K.dist)[0].reshape(4, 2) for i in ids}
    sigma = 0.2
    all_obj = np.concatenate([obj[i] for i in ids])
    refits = []
    for _ in range(300):
        img = np.concatenate([true_px[i] + sigma * rng.normal(size=(4, 2)) for i in ids])
        _, _, tv = cv2.solvePnP(all_obj, img, K.K, None, rvec.copy(), truth[:3, 3].copy().reshape(3, 1), True)
        refits.append(tv.ravel())
    measured = np.cov(np.array(refits).T)
    detector = MarkerDetector("DICT_4X4_50", K, None)
    dets = [replace(detector._pose(i, c, SPEC.marker_length, np.eye(4), 0.05), cos_angle=1.0, corner_sigma=None)
            for i, c in true_px.items()]
    joint = compound_pnp(compound, dets, K, truth, CornerNoiseModel(corner_sigma=sigma))
    predicted = joint.position_covariance
    assert predicted is not None and predicted.shape == (3, 3)
    assert abs(3 * joint.sigma_position ** 2 - np.trace(predicted)) < 1e-12
    wp, vp = np.linalg.eigh(predicted)
    wm, vm = np.linalg.eigh(measured)
    assert np.degrees(np.arccos(min(abs(vp[:, 2] @ vm[:, 2]), 1.0))) < 5.0
    ray = truth[:3, 3] / np.linalg.norm(truth[:3, 3])
    assert abs(vp[:, 2] @ ray) > 0.9
    along, across = vp[:, 2], vp[:, :2]
    assert 0.75 < (along @ measured @ along) / wp[2] < 1.25
    assert 0.75 < np.trace(across.T @ measured @ across) / (wp[0] + wp[1]) < 1.25
    assert wp[2] > 4 * wp[1]


def test_calibration_uncertainty_adds_depth_along_the_ray_and_lateral_across():
    """A relative focal σ of 0.2 % at ~0.9 m adds (d · 0.002)² along the viewing ray and nothing across; a principal
    point σ adds (d σ_c)² across and nothing along. ``observe_compound`` hands the joint pose's covariance on."""
    compound = board_compound("board", SPEC)
    truth = _truth()
    rvec = cv2.Rodrigues(truth[:3, :3])[0]
    detector = MarkerDetector("DICT_4X4_50", K, None)
    dets = []
    for i, T in compound.compound_T_markers.items():
        pts = (T[:3, :3] @ marker_corner_points(SPEC.marker_length).T).T + T[:3, 3]
        px = cv2.projectPoints(pts, rvec, truth[:3, 3], K.K, K.dist)[0].reshape(4, 2)
        dets.append(replace(detector._pose(i, px, SPEC.marker_length, np.eye(4), 0.05), corner_sigma=None))
    base = CornerNoiseModel(corner_sigma=0.1)
    plain = compound_pnp(compound, dets, K, truth, base).position_covariance
    focal = compound_pnp(compound, dets, K, truth, replace(base, focal_sigma=0.002)).position_covariance
    principal = compound_pnp(compound, dets, K, truth, replace(base, principal_sigma=0.001)).position_covariance
    d = np.linalg.norm(truth[:3, 3])
    ray = truth[:3, 3] / d
    lateral = np.linalg.svd(ray[None])[2][1:]          # two unit vectors across the ray
    extra = focal - plain
    assert abs(ray @ extra @ ray - (d * 0.002) ** 2) < 1e-10
    assert np.abs(lateral @ extra @ lateral.T).max() < 1e-12
    extra = principal - plain
    assert abs(ray @ extra @ ray) < 1e-12
    assert np.allclose(lateral @ extra @ lateral.T, (d * 0.001) ** 2 * np.eye(2), atol=1e-12)
    obs = observe_compound(compound, dets, base, intrinsics=K)
    assert obs.position_covariance is not None
    assert np.allclose(obs.position_covariance, plain, rtol=1e-3, atol=1e-12)


def test_a_camera_motion_correction_turns_the_covariance_with_the_pose():
    """Carried into the fixed frame by a correction turned 90° about z, a covariance long along x is long along y."""
    from dbnimit.perception.camera_motion import apply_correction
    from dbnimit.perception.compounds import CompoundObservation

    obs = CompoundObservation("board", np.array([0.1, 0.0, 0.5]), np.array([0.0, 0.0, 0.0, 1.0]), 0.002, 0.01, (0,),
                              position_covariance=np.diag([9e-6, 1e-6, 4e-6]))
    C = np.eye(4)
    C[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    C[:3, 3] = [0.3, 0.0, 0.0]
    moved = apply_correction(obs, C)
    assert np.allclose(moved.position, [0.3, 0.1, 0.5])
    assert np.allclose(moved.position_covariance, np.diag([1e-6, 9e-6, 4e-6]), atol=1e-15)
