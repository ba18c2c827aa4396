"""Perception (thesis §4.1): ArUco marker poses, marker compounds, tracking and HAL joint angles.

From camera frames to :class:`dbnimit.Demonstration`: :mod:`.markers` detects markers and
estimates each one's pose, :mod:`.camera_model` holds intrinsics and the per-marker noise model,
:mod:`.compounds` fuses the markers of one rigid body, :mod:`.tracking` stabilises poses over time
and fills gaps, :mod:`.hal_joints` turns segment rotations into HAL joint angles, and
:mod:`.record` wires them over a folder of images or a video (``dbnimit record``). :mod:`.boards` declares
printed boards (ChArUco, chessboard, grid) and :mod:`.calibration` calibrates a camera from them
(``dbnimit calibrate``); :mod:`.camera_motion` and :mod:`.stills` tell a moving camera and independent photos
apart from moving objects.
"""

from __future__ import annotations

from .boards import BoardSpec, board_compound
from .camera_model import CameraIntrinsics, CornerNoiseModel, MarkerNoiseModel, fit_noise_model, load_camera
from .compounds import Compound, CompoundObservation, box_compound, fuse_poses, observe_compound
from .hal_joints import hal_joint_angles, hal_segment_rotations
from .markers import MarkerDetection, MarkerDetector, generate_marker_image, get_dictionary
from .tracking import TrackedPoses, TrackerSettings, track_observations, track_poses

__all__ = [
    "BoardSpec", "board_compound",
    "CameraIntrinsics", "CornerNoiseModel", "MarkerNoiseModel", "fit_noise_model", "load_camera",
    "Compound", "CompoundObservation", "box_compound", "fuse_poses", "observe_compound",
    "hal_joint_angles", "hal_segment_rotations",
    "MarkerDetection", "MarkerDetector", "generate_marker_image", "get_dictionary",
    "TrackedPoses", "TrackerSettings", "track_observations", "track_poses",
]
