"""Tracking that knows what it is given: jumps restart the track and are reported, stills are estimated frame by
frame, and a moving camera is told apart from moving objects (it never reads as a grasp). Frames rendered with
exact truth."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from dbnimit.commands.record import infer_grasp
from dbnimit.perception.camera_model import CameraIntrinsics
from dbnimit.perception.marker_map import MarkerMap
from dbnimit.perception.record import record_frames
from dbnimit.perception.synthetic import look_at, render_compounds
from dbnimit.perception.tracking import TrackerSettings, track_poses
from dbnimit.poses import pose_to_matrix

K = CameraIntrinsics(fx=480.0, fy=480.0, cx=239.5, cy=179.5, width=480, height=360)
MAP = {"dictionary": "DICT_4X4_50", "marker_length": 0.05,
       "compounds": {"hand": {"box": {"half_extents": [0.04, 0.04, 0.04],
                                      "faces": {"+y": 0, "-y": 1, "+z": 2, "-z": 3, "+x": 4}}},
                     "table": {"markers": {10: {"position": [-0.06, 0, 0]}, 11: {"position": [0.06, 0, 0]}}},
                     "shelf": {"markers": {12: {"position": [0, 0, 0]}}}},
       "effector": "hand"}
EYE = np.array([0.0, -0.75, 1.15])
TARGET = np.array([0.0, 0.0, 0.85])


def facing(position, eye=EYE) -> np.ndarray:
    """A pose at ``position`` whose z axis points at the camera (a marker there faces it)."""
    z = (eye - position) / np.linalg.norm(eye - position)
    R = Rotation.align_vectors([z, [0, 0, 1]], [[0, 0, 1], [0, 1, 0]], weights=[10, 1])[0]
    return pose_to_matrix(position, R.as_quat())


TABLE = facing(np.array([-0.2, 0.05, 0.8]))
SHELF = facing(np.array([0.22, 0.1, 0.95]))


def hand_pose(k: int) -> np.ndarray:
    s = k / 15.0
    R = Rotation.from_euler("zx", [-0.9 + 0.4 * s, 0.3])
    return pose_to_matrix(np.array([-0.05 + 0.1 * s, -0.1, 0.85 + 0.05 * np.sin(3 * s)]), R.as_quat())


def frames(cameras, hands, rng):
    marker_map = MarkerMap.from_dict(MAP, "map")
    c = marker_map.compounds
    for k, (cam, hand) in enumerate(zip(cameras, hands)):
        placed = [(c["hand"], hand), (c["table"], TABLE), (c["shelf"], SHELF)]
        yield k / 5.0, render_compounds(K, cam, placed, marker_map.dictionary, noise_std=1.5, rng=rng), f"f{k:02d}.png"


def test_a_jump_restarts_the_track_and_the_smoother_does_not_cross_it():
    rng = np.random.default_rng(0)
    T = 24
    t = np.arange(T) / 5.0
    p = np.where(np.arange(T)[:, None] < 12, [0.3, 0.0, 0.8], [0.55, 0.2, 0.8]) + rng.normal(0, 0.002, (T, 3))
    q = np.tile(Rotation.from_euler("z", 0.4).as_quat(), (T, 1))
    q[12:] = Rotation.from_euler("z", 1.2).as_quat()
    p[8] += [0.5, 0.0, 0.0]                       # one outlier beyond the motion model: rejected, not a jump
    track = track_poses(t, p, q, 0.003, 0.01)
    assert track.resets == (12,)
    assert track.rejected[8] and not track.rejected[12:].any()
    assert np.linalg.norm(track.position[11] - [0.3, 0.0, 0.8]) < 0.005     # no smoothing across the jump
    assert np.linalg.norm(track.position[13:] - [0.55, 0.2, 0.8], axis=1).max() < 0.006
    assert np.linalg.norm(track.position[8] - [0.3, 0.0, 0.8]) < 0.005
    assert track.measured[12:].all()


def test_independent_photos_are_estimated_one_by_one():
    """Hand-held photos of a scene: the camera anywhere for each photo (no motion between them). Auto mode takes
    them as stills, and each frame's pose is that frame's own estimate; forced video tracking reports the jumps."""
    rng = np.random.default_rng(1)
    cameras, hands = [], []
    for k in range(8):
        eye = EYE + rng.uniform(-0.25, 0.25, 3)
        cameras.append(look_at(eye, TARGET + rng.uniform(-0.05, 0.05, 3)))
        hands.append(pose_to_matrix(np.array([0.0, -0.1, 0.85]) + rng.uniform(-0.1, 0.1, 3),
                                    Rotation.from_euler("zx", [-0.9 + rng.uniform(-0.3, 0.3), 0.3]).as_quat()))
    # the world is the camera: every photo sees the scene from elsewhere
    images = list(frames(cameras, hands, rng))
    marker_map = MarkerMap.from_dict({**MAP, "compounds": {"hand": MAP["compounds"]["hand"]}}, "map")
    stills = record_frames(images, K, marker_map)
    assert stills.motion == "stills" and stills.demonstration.metadata["motion"] == "stills"
    truth = np.array([(np.linalg.inv(c) @ h)[:3, 3] for c, h in zip(cameras, hands)])
    per_frame = np.array([o.position for o in stills.observations["hand"]])
    assert np.allclose(stills.tracks["hand"].position, per_frame)
    assert np.median(np.linalg.norm(per_frame - truth, axis=1)) < 0.01
    video = record_frames(images, K, marker_map, motion="video")
    assert video.motion == "video" and video.jumps.get("hand")
    assert all(j["position_m"] > 0.05 for j in video.jumps["hand"])
    # the same scene filmed (a smooth motion, fixed camera): auto mode tracks it
    smooth = record_frames(frames([look_at(EYE, TARGET)] * 12, [hand_pose(k) for k in range(12)], rng), K, marker_map)
    assert smooth.motion == "video" and not smooth.jumps


def test_a_moving_camera_is_not_a_moving_object():
    """A hand-held camera sways (±6 cm, a few degrees) while the hand moves; the table and the shelf rest. Their
    poses stay put once the camera's motion is taken out, and no grasp is inferred from them."""
    rng = np.random.default_rng(2)
    T = 15
    cameras = [look_at(EYE + [0.06 * np.sin(k / 2.0), 0.03 * np.cos(k / 3.0), 0.05 * np.sin(k / 4.0)],
                       TARGET + [0.03 * np.sin(k / 3.0), 0.0, 0.0]) for k in range(T)]
    hands = [hand_pose(k) for k in range(T)]
    marker_map = MarkerMap.from_dict(MAP, "map")
    images = list(frames(cameras, hands, rng))
    rec = record_frames(images, K, marker_map, world_T_camera=cameras[0], tracker=TrackerSettings())
    assert rec.camera is not None and rec.camera.moved and set(rec.camera.static) == {"table", "shelf"}
    demo = rec.demonstration
    for name, truth in (("table", TABLE), ("shelf", SHELF)):      # they rest, where they are
        assert np.ptp(demo.objects[name].position, axis=0).max() < 1e-9
        assert np.median(np.linalg.norm(demo.objects[name].position - truth[:3, 3], axis=1)) < 0.01
    hand_truth = np.array([h[:3, 3] for h in hands])
    assert np.median(np.linalg.norm(demo.effector.position - hand_truth, axis=1)) < 0.01
    assert infer_grasp(demo) is None
    # without the correction the resting bodies moved with the camera (what made record infer a grasp)
    raw = np.array([(np.linalg.inv(C) @ pose_to_matrix(o.position, o.quat))[:3, 3]
                    for C, o in zip(rec.camera.corrections, rec.observations["table"])])
    assert np.ptp(raw, axis=0).max() > 0.05
    # a declared world body: every pose is in the table's frame
    declared = record_frames(images, K, MarkerMap.from_dict({**MAP, "world": "table"}, "map"))
    table_T_hand = np.array([(np.linalg.inv(TABLE) @ h)[:3, 3] for h in hands])
    assert declared.camera.declared
    # (the table's two face-on markers leave its own rotation a few degrees off: ~2 cm at the hand's 0.35 m)
    assert np.median(np.linalg.norm(declared.demonstration.effector.position - table_T_hand, axis=1)) < 0.03
    assert declared.motion == "video" and infer_grasp(declared.demonstration) is None
