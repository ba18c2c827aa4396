"""From camera frames to a Demonstration: detect, fuse per compound, track, HAL joint angles (thesis §4.1).

Frames come from a folder of images (PNG/JPG/BMP/TIFF, sorted by file name, stamped at a fixed
frame rate; the thesis recorded at 5 fps) or a video file (``cv2.VideoCapture``, stamped at
its own frame rate unless one is given).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterable, Iterator

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from ..demonstration import Demonstration, Trajectory
from ..errors import ConfigError, DataError
from .camera_model import CameraIntrinsics, CornerNoiseModel, MarkerNoiseModel
from .camera_motion import CameraMotion, apply_correction, camera_motion
from .compounds import CompoundObservation, observe_compound
from .flips import ambiguous_markers, choose_by_neighbours
from .hal_joints import hal_joint_angles
from .marker_map import MarkerMap
from .markers import MarkerDetector
from .stills import look_like_stills
from .tracking import TrackedPoses, TrackerSettings, per_frame_poses, track_observations

__all__ = ["IMAGE_SUFFIXES", "DEFAULT_FPS", "MOTIONS", "iter_frames", "Recording", "record_frames", "record"]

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
    """A recorded demonstration plus what perception saw: per-compound observations and tracks, how the frames
    were treated (``motion``: "video" or "stills"), the tracks' jumps and the camera's motion.

    ``demonstration`` is None when the map names no effector or there is a single frame (a demonstration needs
    an effector and two time steps); the poses are then the recording (:meth:`poses`)."""

    demonstration: Demonstration | None
    observations: dict[str, list[CompoundObservation | None]]
    tracks: dict[str, TrackedPoses]
    motion: str = "video"
    jumps: dict[str, list[dict]] = field(default_factory=dict)     # name -> [{frame, label, position_m, angle_deg}]
    camera: CameraMotion | None = None
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    labels: tuple[str, ...] = ()
    ambiguous: dict[str, list[str]] = field(default_factory=dict)  # stills: name -> labels of ambiguous poses

    def poses(self) -> dict:
        """Plain data (JSON): per frame its time and label, and per compound its recorded pose (position m, xyzw)
        where it was seen (None where not), with the per-axis σ of that frame's observation. In stills, a body
        seen by one marker whose two IPPE solutions its corners cannot tell apart has ``ambiguous: true`` and the
        other solution as ``alternative`` (position, orientation): either may be the true pose."""
        frames = []
        for k, (t, label) in enumerate(zip(self.t, self.labels)):
            bodies = {}
            for name, obs in self.observations.items():
                track, o = self.tracks.get(name), obs[k]
                if track is None or o is None:
                    bodies[name] = None
                    continue
                bodies[name] = {"position": [float(v) for v in track.position[k]],
                                "orientation": [float(v) for v in track.quat[k]],
                                "sigma_position_m": float(o.sigma_position),
                                "sigma_rotation_rad": float(o.sigma_rotation), "markers": list(o.marker_ids)}
                if label in self.ambiguous.get(name, ()) and o.alternative_quat is not None:
                    bodies[name]["ambiguous"] = True
                    bodies[name]["alternative"] = {"position": [float(v) for v in o.alternative_position],
                                                   "orientation": [float(v) for v in o.alternative_quat]}
            frames.append({"t": float(t), "label": label, "bodies": bodies})
        return {"motion": self.motion, "frames": frames}

    def seen_fraction(self) -> dict[str, float]:
        """Fraction of frames in which each compound had at least one detected marker."""
        return {name: float(np.mean([o is not None for o in obs])) for name, obs in self.observations.items()}


MOTIONS = ("auto", "video", "stills")


def _jumps(track: TrackedPoses, obs: list[CompoundObservation | None], labels: list[str]) -> list[dict]:
    """Each restart of ``track``: the frame, its label and how far the measurement was from the track before."""
    out = []
    for start in track.resets:
        before = [k for k in range(start) if track.measured[k]]
        o = obs[start]
        if not before or o is None:
            continue
        k = before[-1]
        angle = (Rotation.from_quat(track.quat[k]).inv() * Rotation.from_quat(o.quat)).magnitude()
        out.append({"frame": int(start), "label": labels[start],
                    "position_m": float(np.linalg.norm(o.position - track.position[k])),
                    "angle_deg": float(np.degrees(angle))})
    return out


def record_frames(frames: Iterable[tuple[float, np.ndarray, str]], intrinsics: CameraIntrinsics, marker_map: MarkerMap,
                  world_T_camera: np.ndarray | None = None, name: str = "demo",
                  noise: MarkerNoiseModel | CornerNoiseModel | None = None,
                  tracker: TrackerSettings | None = None, weighting: str = "noise",
                  metadata: dict | None = None, motion: str = "auto", ink_spread: float | None = None) -> Recording:
    """Turn frames (time, image, label) into a Demonstration: effector pose, object poses, HAL joints.

    Markers are read at their *apparent* side: printed minus twice the ink spread (the map's ``ink_spread``, else
    ``ink_spread`` — the camera file's, measured by ``dbnimit calibrate``). A camera that moved is told apart
    from moving objects (:mod:`.camera_motion`: the map's ``world`` body, or two or more objects rigid with one
    another) and its motion taken out. ``motion``: "video" tracks every body over time (jumps beyond the gate
    restart the track and are listed in ``Recording.jumps``); "stills" takes each frame on its own; "auto"
    chooses stills when the bodies' poses do not move smoothly from frame to frame (:mod:`.stills`).
    ``noise``: a :class:`CornerNoiseModel` (``dbnimit record`` passes the camera file's,
    :func:`~dbnimit.perception.camera_model.load_corner_noise`) gives each marker's σ from its corners' noise
    through the camera; default :class:`MarkerNoiseModel` (distance and angle only).
    A compound never seen is a DataError for the effector and arm segments; an object never seen is
    left out of the demonstration (listed in ``metadata['unseen_objects']``). Each frame's markers have their
    IPPE branch chosen by their neighbours on a shared compound (:func:`.flips.choose_by_neighbours`); in stills, a
    body seen by one lone marker whose corners cannot decide its branch (:func:`.flips.ambiguous_markers`) is listed
    in ``Recording.ambiguous`` and marked so in :meth:`Recording.poses`.
    A map without an effector, or a single frame, gives no demonstration: ``Recording.poses()`` is the result.
    """
    if motion not in MOTIONS:
        raise ConfigError(f"motion {motion!r}: expected one of {', '.join(MOTIONS)}")
    spread = marker_map.ink_spread if marker_map.ink_spread is not None else float(ink_spread or 0.0)
    lengths = {i: L - 2.0 * spread for i, L in marker_map.marker_lengths.items()}
    if min(lengths.values()) <= 0:
        raise ConfigError(f"ink_spread {spread}: expected less than half the smallest marker side")
    detector = MarkerDetector(marker_map.dictionary, intrinsics, default_length=None, marker_lengths=lengths)
    times: list[float] = []
    labels: list[str] = []
    observations: dict[str, list[CompoundObservation | None]] = {n: [] for n in marker_map.compounds}
    compounds = list(marker_map.compounds.values())
    for t, image, label in frames:
        detections = choose_by_neighbours(detector.detect(image, world_T_camera, source=label), compounds)
        unsure = ambiguous_markers(detections, compounds, intrinsics, noise)
        times.append(t)
        labels.append(label)
        for cname, compound in marker_map.compounds.items():
            o = observe_compound(compound, detections, noise, weighting, intrinsics)
            if o is not None and len(o.marker_ids) == 1 and o.marker_ids[0] in unsure:
                o = replace(o, ambiguous=True)
            observations[cname].append(o)
    if not times:
        raise DataError(f"{name}: expected at least 1 frame, got none")
    t = np.asarray(times)
    required = [c for c in (marker_map.effector, *marker_map.arm.values()) if c]
    unseen = []
    for cname, obs in observations.items():
        if not any(o is not None for o in obs):
            if cname in required:
                raise DataError(f"{name}: compound {cname!r} (markers {marker_map.compounds[cname].marker_ids}) "
                                f"was not detected in any of the {len(t)} frames")
            unseen.append(cname)
    seen = [c for c in observations if c not in unseen]
    # stills or video is judged in the camera's frame: a hand-held video moves every body smoothly there
    mode = "stills" if len(t) == 1 else motion
    if mode == "auto":
        mode = "stills" if look_like_stills({c: observations[c] for c in seen}) else "video"
    camera = camera_motion(observations, [n for n in marker_map.object_names if n in seen], marker_map.world,
                           t if mode == "video" else None)
    if camera is not None:
        observations = {n: [apply_correction(o, C) for o, C in zip(obs, camera.corrections)]
                        for n, obs in observations.items()}
    tracks: dict[str, TrackedPoses] = {}
    if mode == "video":
        tracks = {c: track_observations(t, observations[c], tracker) for c in seen}
    else:
        tracks = {c: per_frame_poses(t, observations[c]) for c in seen}
    if camera is not None and camera.moved:
        for c, pose in camera.rest.items():      # the static scene rests: one pose, not the markers' noise
            if c in tracks:
                tracks[c] = replace(tracks[c], position=np.tile(pose[:3, 3], (len(t), 1)),
                                    quat=np.tile(Rotation.from_matrix(pose[:3, :3]).as_quat(), (len(t), 1)),
                                    velocity=np.zeros((len(t), 3)), angular_velocity=np.zeros((len(t), 3)))
    jumps = {c: _jumps(tr, observations[c], labels) for c, tr in tracks.items() if tr.resets} if mode == "video" else {}
    # in a video the branch is chosen over time (flips.consistent_branch); a still has nothing more to decide by
    ambiguous = {} if mode == "video" else \
        {c: [lb for lb, o in zip(labels, observations[c]) if o is not None and o.ambiguous] for c in seen}
    ambiguous = {c: v for c, v in ambiguous.items() if v}
    joints = None
    if marker_map.arm:
        torso = marker_map.arm.get("torso")
        joints = hal_joint_angles(tracks[marker_map.arm["upper_arm"]].quat, tracks[marker_map.arm["forearm"]].quat,
                                  tracks[torso].quat if torso else None)
    objects = {n: Trajectory(tracks[n].position, tracks[n].quat) for n in marker_map.object_names if n in tracks}
    meta = dict(metadata or {})
    meta.update({"recorded_by": "dbnimit.perception", "dictionary": marker_map.dictionary_name,
                 "seen_fraction": {n: float(np.mean([o is not None for o in obs])) for n, obs in observations.items()},
                 "unseen_objects": unseen, "motion": mode, "ink_spread": spread,
                 "track_jumps": {c: [j["label"] for j in js] for c, js in jumps.items()},
                 "ambiguous_poses": ambiguous})
    if camera is not None:
        meta["camera_motion"] = {"static": list(camera.static), "moved": camera.moved, "declared": camera.declared}
    demo = None
    if marker_map.effector is not None and len(t) >= 2:
        effector = tracks[marker_map.effector]
        demo = Demonstration(t=t, effector=Trajectory(effector.position, effector.quat), objects=objects,
                             joints=joints, name=name, metadata=meta)
    return Recording(demonstration=demo, observations=observations, tracks=tracks, motion=mode, jumps=jumps,
                     camera=camera, t=t, labels=tuple(labels), ambiguous=ambiguous)


def record(source: str | Path, intrinsics: CameraIntrinsics, marker_map: MarkerMap,
           world_T_camera: np.ndarray | None = None, fps: float | None = None, name: str | None = None,
           **options) -> Recording:
    """Record one demonstration from a folder of images or a video file (see :func:`record_frames`)."""
    source = Path(source)
    demo_name = name or re.sub(r"[^A-Za-z0-9_.\-]", "_", source.stem) or "demo"
    return record_frames(iter_frames(source, fps), intrinsics, marker_map, world_T_camera, demo_name,
                         metadata={"source": str(source)}, **options)
