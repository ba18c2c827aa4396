"""Compound PnP (perception.compounds.compound_pnp) and the tracker's held ends, on synthetic frames with exact truth."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

from dbnimit.perception.camera_model import CameraIntrinsics
from dbnimit.perception.compounds import OUTLIER_PX, box_compound, observe_compound
from dbnimit.perception.markers import MarkerDetector, get_dictionary
from dbnimit.perception.synthetic import look_at, render_compounds
from dbnimit.perception.tracking import TrackerSettings, track_poses
from dbnimit.poses import pose_to_matrix

K = CameraIntrinsics(fx=420.0, fy=420.0, cx=239.5, cy=179.5, width=480, height=360)
DICT = get_dictionary("DICT_4X4_50")
CUBE = box_compound("hand", {"+y": 0, "-y": 1, "+z": 2, "-z": 3, "+x": 4}, [0.04, 0.04, 0.04], 0.05)


def _errors(obs, truth: np.ndarray) -> tuple[float, float]:
    p = float(np.linalg.norm(obs.position - truth[:3, 3]))
    r = float((Rotation.from_quat(obs.quat).inv() * Rotation.from_matrix(truth[:3, :3])).magnitude())
    return p, r


def _random_views(n: int, rng: np.random.Generator, facing: bool = False):
    """Views of the cube at random poses (``facing``: turned ≤ 25° from the pose that shows the camera its +x, −y
    and +z faces); only those where ≥ 2 of its markers are detected."""
    world_T_camera = look_at([0.9, -0.7, 1.4], [0.3, 0.0, 0.9])
    detector = MarkerDetector(DICT, K, None, {i: 0.05 for i in CUBE.marker_ids})
    for _ in range(n):
        R = Rotation.from_rotvec(rng.uniform(-0.25, 0.25, 3)) if facing else Rotation.random(random_state=rng)
        T = pose_to_matrix(np.array([0.3, 0.0, 0.9]) + rng.uniform(-0.1, 0.1, 3), R.as_quat())
        image = render_compounds(K, world_T_camera, [(CUBE, T)], DICT, noise_std=2.0, rng=rng)
        dets = [d for d in detector.detect(image, world_T_camera) if d.marker_id in CUBE.compound_T_markers]
        if len(dets) >= 2:
            yield T, dets


def test_joint_pnp_beats_fusing_per_marker_poses():
    """~1.2 m away with 5 cm markers on a cube: the joint PnP over all corners against the fusion of the markers'
    own IPPE poses, both against the rendered truth. Measured (seed 5, 18 views with >= 2 markers): position 7.2 -> 4.9 mm
    median, rotation 0.26 -> 0.24 deg."""
    rng = np.random.default_rng(5)
    fused, joint = [], []
    for T, dets in _random_views(50, rng):
        fused.append(_errors(observe_compound(CUBE, dets), T))
        obs = observe_compound(CUBE, dets, intrinsics=K)
        joint.append(_errors(obs, T))
        assert set(obs.marker_ids) <= {d.marker_id for d in dets}
    fused, joint = np.array(fused), np.array(joint)
    assert len(joint) >= 15, len(joint)
    assert np.median(joint[:, 0]) < 0.8 * np.median(fused[:, 0])
    assert np.median(joint[:, 1]) < 1.05 * np.median(fused[:, 1])
    assert np.median(joint[:, 0]) < 0.006 and np.median(joint[:, 1]) < np.radians(0.4)


def test_an_outlier_marker_is_dropped_before_the_pose_is_used():
    """One marker's corners moved 6 px (a mis-detection), on the marker the camera sees best in some views (its
    weight pulls the joint fit onto it): the joint pose leaves that marker out and is the pose of the others."""
    rng = np.random.default_rng(9)
    checked = 0
    for T, dets in _random_views(8, rng, facing=True):
        if len(dets) < 3:
            continue
        bad = replace(dets[0], corners=dets[0].corners + np.array([6.0, -4.0]))
        obs = observe_compound(CUBE, [bad] + dets[1:], intrinsics=K)
        others = observe_compound(CUBE, dets[1:], intrinsics=K)
        assert bad.marker_id not in obs.marker_ids and len(obs.marker_ids) == len(dets) - 1
        assert np.linalg.norm(obs.position - others.position) < 1e-4
        assert np.array_equal(observe_compound(CUBE, dets, intrinsics=K).marker_ids, [d.marker_id for d in dets])
        p_err, r_err = _errors(obs, T)
        assert p_err < 0.02 and r_err < np.radians(1.5)
        checked += 1
    assert checked >= 3
    assert OUTLIER_PX < 6.0


def test_tracker_holds_the_last_pose_where_nothing_is_seen_any_more():
    """A resting body measured with noise, then hidden for its last 12 frames: the held frames keep the last
    smoothed pose (the constant-velocity extrapolation of the noise's velocity would keep turning); a moving one
    keeps its extrapolation."""
    rng = np.random.default_rng(4)
    T = 60
    t = np.arange(T) / 5.0
    truth = Rotation.from_euler("xyz", [0.3, -0.2, 1.0])
    q = (Rotation.from_rotvec(rng.normal(0, 0.01, (T, 3))) * truth).as_quat()
    p = np.array([0.4, 0.1, 0.8]) + rng.normal(0, 0.002, (T, 3))
    q[-12:], p[-12:] = np.nan, np.nan
    settings = TrackerSettings(acceleration_noise=5.0, angular_acceleration_noise=30.0)
    held = track_poses(t, p, q, 0.002, 0.01, settings)
    free = track_poses(t, p, q, 0.002, 0.01, replace(settings, hold_ends=False))
    assert np.allclose(held.position[-12:], held.position[-13]) and np.allclose(held.quat[-12:], held.quat[-13])
    assert np.allclose(held.velocity[-12:], 0.0) and np.allclose(held.angular_velocity[-12:], 0.0)
    err_held = (Rotation.from_quat(held.quat[-12:]).inv() * truth).magnitude()
    err_free = (Rotation.from_quat(free.quat[-12:]).inv() * truth).magnitude()
    assert err_held.max() < np.radians(2.0)
    assert err_free[-1] > err_free[0]                # the extrapolation drifts on
    assert np.allclose(held.position[:-12], free.position[:-12]) and np.allclose(held.quat[:-12], free.quat[:-12])
    # the last measurement an outlier (a marker half covered as it disappears, 3 cm / 5 deg off): still held, at the
    # pose of the last frame that rests
    p2, q2 = p.copy(), q.copy()
    p2[-13] += [0.03, 0.0, 0.0]
    q2[-13] = (Rotation.from_euler("z", 5, degrees=True) * truth).as_quat()
    outlier = track_poses(t, p2, q2, 0.002, 0.01, settings)
    assert np.allclose(outlier.quat[-12:], outlier.quat[-14]) and np.allclose(outlier.position[-12:], outlier.position[-14])
    # a body moving (10 cm/s) when it disappears is extrapolated as before, not held
    moving = p + np.c_[0.1 * t, np.zeros(T), np.zeros(T)]
    assert np.allclose(track_poses(t, moving, q, 0.002, 0.01, settings).position,
                       track_poses(t, moving, q, 0.002, 0.01, replace(settings, hold_ends=False)).position)


def test_held_gap_ignores_two_outliers_that_agree_with_each_other():
    """The grasp's hand-relative pose across a hidden stretch: one observation on each side of the gap is 3 cm off
    in the same hand-relative direction (the same half of the marker hidden by the fingers), so that pair agrees
    perfectly, where the correct ones carry 2 mm of noise; the fill still follows the correct ones."""
    from dbnimit.perception.compounds import CompoundObservation
    from dbnimit.perception.held import fill_held_gaps
    from dbnimit.perception.tracking import TrackedPoses

    T = 30
    t = np.linspace(0.0, 6.0, T)
    hand_R = Rotation.from_euler("zx", np.c_[0.3 * t, 0.2 * np.sin(t)])
    hand = TrackedPoses(t=t, position=np.c_[0.3 + 0.05 * t, -0.2 + 0.04 * t, 0.9 + 0.02 * np.sin(t)],
                        quat=hand_R.as_quat(), velocity=np.zeros((T, 3)), angular_velocity=np.zeros((T, 3)),
                        covariance=np.tile(np.eye(12), (T, 1, 1)), measured=np.ones(T, bool))
    offset, turn, bias = np.array([0.01, -0.02, -0.07]), Rotation.from_euler("y", 0.4), np.array([0.0, 0.03, 0.0])
    held_p, held_q = hand.position + hand_R.apply(offset), (hand_R * turn).as_quat()
    noisy = held_p + np.random.default_rng(0).normal(0.0, 0.002, held_p.shape)
    observations = [CompoundObservation("bottle", noisy[k], held_q[k], 0.003, 0.01, (30,)) if (k < 8 or k > 22)
                    else None for k in range(T)]
    for k in (7, 23):    # nearest the gap on either side, the same hand-relative error
        observations[k] = replace(observations[k], position=held_p[k] + hand_R[k].apply(bias))
    filled = fill_held_gaps(t, observations, hand)
    for k in range(8, 23):
        assert filled[k] is not None and filled[k].marker_ids == ()
        assert np.linalg.norm(filled[k].position - held_p[k]) < 0.008     # the bias is 3 cm
