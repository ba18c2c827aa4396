"""From camera frames to a Demonstration: detect, fuse per compound, track, HAL joint angles (thesis §4.1).

Frames come from a folder of images (PNG/JPG/BMP/TIFF, sorted by file name, stamped at a fixed
frame rate; the thesis recorded at 5 fps) or a video file (``cv2.VideoCapture``, stamped at
its own frame rate unless one is given).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

import cv2
import numpy as np

from ..demonstration import Demonstration, Trajectory
from ..errors import ConfigError, DataError
from .camera_model import CameraIntrinsics, MarkerNoiseModel
from .compounds import CompoundObservation, observe_compound
from .hal_joints import hal_joint_angles
from .marker_map import MarkerMap
from .markers import MarkerDetector
from .tracking import TrackedPoses, TrackerSettings, track_observations

__all__ = ["IMAGE_SUFFIXES", "DEFAULT_FPS", "iter_frames", "Recording", "record_frames", "record"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
DEFAULT_FPS = 5.0


def iter_frames(source: str | Path, fps: float | None = None) -> Iterator[tuple[float, np.ndarray, str]]:
    """Yield (time s, BGR image, label) for each frame of a folder of images or a video file."""
    source = Path(source)
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise ConfigError(f"fps: expected a positive frame rate, got {fps!r}")
    if source.is_dir():
        files = sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
        if not files:
            raise DataError(f"{source}: expected image files ({', '.join(IMAGE_SUFFIXES)}), found none")
        rate = DEFAULT_FPS if fps is None else float(fps)
        for k, path in enumerate(files):
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is None:
                raise DataError(f"{path}: not a readable image")
            yield k / rate, image, path.name
        return
    if not source.is_file():
        raise DataError(f"{source}: expected a folder of images or a video file, not found")
    capture = cv2.VideoCapture(str(source))
    try:
        if not capture.isOpened():
            raise DataError(f"{source}: not a readable video (OpenCV could not open it)")
        video_fps = capture.get(cv2.CAP_PROP_FPS)
        rate = float(fps) if fps is not None else (video_fps if video_fps and video_fps > 0 else DEFAULT_FPS)
        k = 0
        while True:
            ok, image = capture.read()
            if not ok:
                break
            yield k / rate, image, f"{source.name}#{k}"
            k += 1
        if k == 0:
            raise DataError(f"{source}: video has no readable frames")
    finally:
        capture.release()


@dataclass(frozen=True)
class Recording:
    """A recorded demonstration plus what perception saw: per-compound observations and tracks."""

    demonstration: Demonstration
    observations: dict[str, list[CompoundObservation | None]]
    tracks: dict[str, TrackedPoses]

    def seen_fraction(self) -> dict[str, float]:
        """Fraction of frames in which each compound had at least one detected marker."""
        return {name: float(np.mean([o is not None for o in obs])) for name, obs in self.observations.items()}


def record_frames(frames: Iterable[tuple[float, np.ndarray, str]], intrinsics: CameraIntrinsics, marker_map: MarkerMap,
                  world_T_camera: np.ndarray | None = None, name: str = "demo", noise: MarkerNoiseModel | None = None,
                  tracker: TrackerSettings | None = None, weighting: str = "noise",
                  metadata: dict | None = None) -> Recording:
    """Turn frames (time, image, label) into a Demonstration: effector pose, object poses, HAL joints.

    A compound never seen is a DataError for the effector and arm segments; an object never seen is
    left out of the demonstration (listed in ``metadata['unseen_objects']``).
    """
    detector = MarkerDetector(marker_map.dictionary, intrinsics, default_length=None,
                              marker_lengths=marker_map.marker_lengths)
    times: list[float] = []
    observations: dict[str, list[CompoundObservation | None]] = {n: [] for n in marker_map.compounds}
    for t, image, label in frames:
        detections = detector.detect(image, world_T_camera, source=label)
        times.append(t)
        for cname, compound in marker_map.compounds.items():
            observations[cname].append(observe_compound(compound, detections, noise, weighting, intrinsics))
    if len(times) < 2:
        raise DataError(f"{name}: expected at least 2 frames, got {len(times)}")
    t = np.asarray(times)
    required = [marker_map.effector, *(v for v in marker_map.arm.values() if v)]
    tracks: dict[str, TrackedPoses] = {}
    unseen = []
    for cname, obs in observations.items():
        if not any(o is not None for o in obs):
            if cname in required:
                raise DataError(f"{name}: compound {cname!r} (markers {marker_map.compounds[cname].marker_ids}) "
                                f"was not detected in any of the {len(t)} frames")
            unseen.append(cname)
            continue
        tracks[cname] = track_observations(t, obs, tracker)
    effector = tracks[marker_map.effector]
    joints = None
    if marker_map.arm:
        torso = marker_map.arm.get("torso")
        joints = hal_joint_angles(tracks[marker_map.arm["upper_arm"]].quat, tracks[marker_map.arm["forearm"]].quat,
                                  tracks[torso].quat if torso else None)
    objects = {n: Trajectory(tracks[n].position, tracks[n].quat) for n in marker_map.object_names if n in tracks}
    meta = dict(metadata or {})
    meta.update({"recorded_by": "dbnimit.perception", "dictionary": marker_map.dictionary_name,
                 "seen_fraction": {n: float(np.mean([o is not None for o in obs])) for n, obs in observations.items()},
                 "unseen_objects": unseen})
    demo = Demonstration(t=t, effector=Trajectory(effector.position, effector.quat), objects=objects,
                         joints=joints, name=name, metadata=meta)
    return Recording(demonstration=demo, observations=observations, tracks=tracks)


def record(source: str | Path, intrinsics: CameraIntrinsics, marker_map: MarkerMap,
           world_T_camera: np.ndarray | None = None, fps: float | None = None, name: str | None = None,
           **options) -> Recording:
    """Record one demonstration from a folder of images or a video file (see :func:`record_frames`)."""
    source = Path(source)
    demo_name = name or re.sub(r"[^A-Za-z0-9_.\-]", "_", source.stem) or "demo"
    return record_frames(iter_frames(source, fps), intrinsics, marker_map, world_T_camera, demo_name,
                         metadata={"source": str(source)}, **options)
