"""From a run's camera frames back to a Demonstration through dbnimit.perception, and its error.

:func:`perceive` uses only the images, the camera calibration and the marker map (what a real
recording would have): markers are detected, fused per compound, tracked and smoothed, HAL's
joint angles come from the upper-arm and forearm compounds (thesis §4.1). The grasp signal is
read off the perceived trajectories: an object that moves is held while it is carried, and from
the middle of the hand's dwell at its grasp distance before the lift to the middle of its dwell
after the set-down.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from ..demonstration import Demonstration, Trajectory
from ..errors import DataError
from ..perception.camera_model import CameraIntrinsics
from ..perception.record import record_frames
from ..perception.held import fill_held_gaps
from ..perception.tracking import TrackerSettings, track_observations

__all__ = ["perceive", "perception_error", "camera_intrinsics", "grasp_from_motion"]

MOVED = 0.01          # m: an object this far from its resting pose is being carried
GRASP_SLACK = 0.02    # m: hand-object distance above the held distance that still counts as grasping

def carried(run) -> str | None:
    """The object the demonstrator's hand carries (the task file's graspable body; its hidden frames are
    filled from the hand's pose), None when it carries none."""
    from ..task import Task

    spec = run.spec if run.spec is not None else Task.load(run.task)
    names = [n for n, b in spec.bodies.items() if b.graspable]
    return names[0] if names else None

REST_FRACTION = 0.1   # the object rests during the first and the last tenth of a demonstration
# A hand seen at 5 fps turns and accelerates more between frames than perception's default process noise
# allows: with it one outlier frame can lock the tracker onto the wrong rotation (measured: 119 deg median
# effector error on pick_and_place seed 1); these values track all measured runs (docs/demonstrator.md).
TRACKER = TrackerSettings(acceleration_noise=5.0, angular_acceleration_noise=30.0)


def camera_intrinsics(camera) -> CameraIntrinsics:
    """Perception's intrinsics of a dbnimit.sim.Camera (its measured K, no distortion)."""
    K = camera.intrinsics
    return CameraIntrinsics(fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]),
                            width=camera.width, height=camera.height)


def grasp_from_motion(hand: np.ndarray, obj: np.ndarray) -> np.ndarray:
    """Grasp signal (T,) from perceived hand and object positions (T, 3): 1 while the object is
    carried (the longest stretch farther than MOVED from its resting positions at the start and at the end), extended
    into the dwell before the lift and after the set-down (the hand within GRASP_SLACK of the
    carried distance) up to the dwell's middle: the hand closes and opens somewhere in that dwell,
    and its middle is the estimate without bias (the whole dwell started the grasp too early)."""
    n = len(obj)
    rest = max(1, int(round(REST_FRACTION * n)))
    start = np.linalg.norm(obj - np.median(obj[:rest], axis=0), axis=1) > MOVED
    end = np.linalg.norm(obj - np.median(obj[-rest:], axis=0), axis=1) > MOVED
    grasp = np.zeros(n)
    run = _longest_run(start & end)       # a brief misperception of the resting object is no carry
    if run is None:
        return grasp
    k0, k1 = run
    distance = np.linalg.norm(hand - obj, axis=1)
    held = np.median(distance[k0:k1 + 1]) + GRASP_SLACK
    arrived, left = k0, k1
    while arrived > 0 and distance[arrived - 1] <= held:
        arrived -= 1
    while left < n - 1 and distance[left + 1] <= held:
        left += 1
    grasp[(arrived + k0) // 2:(k1 + left + 1) // 2 + 1] = 1.0
    return grasp


def _longest_run(flags: np.ndarray) -> tuple[int, int] | None:
    """(first, last) index of the longest run of True in ``flags``, None if there is none."""
    best, first = None, None
    for k, flag in enumerate(list(flags) + [False]):
        if flag and first is None:
            first = k
        elif not flag and first is not None:
            if best is None or k - 1 - first > best[1] - best[0]:
                best = (first, k - 1)
            first = None
    return best


def perceive(run, **options) -> Demonstration:
    """The Demonstration perception recovers from ``run.frames`` (timestamps = ``run.times``);
    ``options`` go to :func:`dbnimit.perception.record.record_frames` (noise, tracker — default
    :data:`TRACKER` —, weighting)."""
    if not run.frames:
        raise DataError(f"{run.name}: no camera frames; demonstrate with render=True first")
    options.setdefault("tracker", TRACKER)
    frames = ((float(t), cv2.cvtColor(image, cv2.COLOR_RGB2BGR), f"{run.name}#{k}")
              for k, (t, image) in enumerate(zip(run.times, run.frames)))
    recording = record_frames(frames, camera_intrinsics(run.camera), run.marker_map, run.camera.world_T_camera,
                              name=run.name, metadata={"task": run.task, "source": "dbnimit.demonstrator (perceived)",
                                                       "context": run.context}, **options)
    demo = recording.demonstration
    objects = dict(demo.objects)
    grasp = None
    carried_name = carried(run)
    if carried_name in objects:
        filled = fill_held_gaps(demo.t, recording.observations[carried_name], recording.tracks[run.marker_map.effector])
        track = track_observations(demo.t, filled, options["tracker"])
        objects[carried_name] = Trajectory(track.position, track.quat)
        if run.truth.grasp is not None:
            grasp = grasp_from_motion(demo.effector.position, objects[carried_name].position)
    return Demonstration(t=demo.t, effector=demo.effector, objects=objects, joints=demo.joints,
                         grasp=grasp, name=demo.name, metadata=dict(demo.metadata))


def perception_error(run, demo: Demonstration) -> dict:
    """Medians over the frames of the perceived effector's position (mm) and orientation (deg) error,
    of the joint-angle error (deg, wrapped) and of each object's position error (mm) vs the ground truth."""
    truth = run.truth.resample(demo.t)
    out = {
        "position_error_mm_median": float(np.median(np.linalg.norm(demo.effector.position - truth.effector.position, axis=1)) * 1e3),
        "angle_error_deg_median": _angle_error(demo.effector.orientation, truth.effector.orientation),
        "joint_error_deg_median": float("nan"),
        "objects_mm_median": {},
    }
    if demo.joints is not None and truth.joints is not None:
        diff = (demo.joints - truth.joints + np.pi) % (2 * np.pi) - np.pi
        out["joint_error_deg_median"] = float(np.degrees(np.median(np.abs(diff))))
    for name, traj in demo.objects.items():
        if name in truth.objects:
            err = np.linalg.norm(traj.position - truth.objects[name].position, axis=1)
            out["objects_mm_median"][name] = float(np.median(err) * 1e3)
    if demo.grasp is not None and truth.grasp is not None:
        out["grasp_agreement"] = float(np.mean(np.round(demo.grasp) == np.round(truth.grasp)))
    return out


def _angle_error(q_a: np.ndarray, q_b: np.ndarray) -> float:
    return float(np.degrees(np.median((Rotation.from_quat(q_a).inv() * Rotation.from_quat(q_b)).magnitude())))
