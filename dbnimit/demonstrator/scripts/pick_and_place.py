"""Pick-and-place (thesis §6.1.1, figs 6.1-6.3): grasp a box, carry it at a constant height, set it on the target.

The demonstrator's right hand starts near its body, approaches the box from above, grasps it,
lifts it to one transport height (the same in every demonstration, thesis fig 6.2), carries it
from right to left along a slightly bowed path, lowers it onto the fixed target marker, lets go
and retreats. Per demonstration the box's start position and yaw, the hand's via points, the
duration (10-14 s) and the time warp vary. The palm keeps one tilt (its axis HAND_AXIS stays
vertical), so the box — hanging GRASP_OFFSET below the palm along that axis — stays upright and
ends exactly on the target whatever yaw the arm needs.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ...demonstration import Demonstration, Trajectory
from ...poses import pose_to_matrix
from ..paths import HandPath
from ..script import Hold, TaskScript
from ..task_space import frame_from_axes, home, phases, placed, placement_range, via
from ..timewarp import TimeWarp, random_time_warp
from ..variation import Variation

__all__ = ["NAME", "OBJECTS", "HAND_AXIS", "GRASP_HEIGHT", "sample_context", "script", "bodies", "hand_T_tool",
           "synthetic", "top_grasp_rotation"]

NAME = "pick_and_place"
OBJECTS = ("object", "target")
TABLE_HEIGHT = 0.72
BOX_HALF = 0.05
PALM_TILT = np.radians(20.0)           # the forearm points 20 degrees below the horizontal
HAND_AXIS = np.array([-np.sin(PALM_TILT), 0.0, np.cos(PALM_TILT)])  # hand-frame axis kept vertical
GRASP_OFFSET = 0.075                   # box centre below the hand centre along HAND_AXIS (m)
TRANSPORT_HEIGHT = TABLE_HEIGHT + 0.24  # hand height while carrying (m), constant over demonstrations
TARGET = (0.40, 0.10)                  # target marker (x, y) on the table, fixed
PROGRESS = (0.0, 0.18, 0.27, 0.31, 0.40, 0.55, 0.68, 0.76, 0.80, 0.90, 1.0)
GRASP_AT, RELEASE_AT = 0.29, 0.78
GRASP_HEIGHT = 0.02
"""Where the robot's tool tip holds the box: this far above its centre (m)."""


def sample_context(rng: np.random.Generator | None) -> dict:
    """Scene and variation of one demonstration; ``rng=None`` gives the nominal one (no variation)."""
    draw = Variation(rng)
    u, jitter = draw.uniform, draw.jitter
    warp = TimeWarp() if rng is None else random_time_warp(rng, 0.35)
    return {
        "task": NAME,
        "table_height": TABLE_HEIGHT,
        "object_half_extents": [BOX_HALF] * 3,
        "object_start": [u(0.33, 0.45), u(-0.30, -0.16), TABLE_HEIGHT + BOX_HALF],
        "object_yaw_deg": u(-25.0, 25.0),
        "target": [TARGET[0], TARGET[1], TABLE_HEIGHT],
        "transport_height": TRANSPORT_HEIGHT,
        "grasp_offset": GRASP_OFFSET,
        "home": (np.array([0.20, -0.30, 0.86]) + jitter(0.015)).tolist(),
        "end": (np.array([0.22, -0.26, 0.88]) + jitter(0.015)).tolist(),
        "approach_jitter": jitter(0.015),
        "retreat_jitter": jitter(0.015),
        "transport_bow": [u(0.0, 0.06), 0.0],
        "duration": u(10.0, 14.0),
        "time_warp": list(warp.coefficients),
    }


def script(context: dict) -> TaskScript:
    """The demonstration described by ``context`` as a task script."""
    obj = np.asarray(context["object_start"], float)
    target = np.asarray(context["target"], float)
    half = float(context["object_half_extents"][2])
    up = np.array([0.0, 0.0, 1.0])
    grasp = obj + GRASP_OFFSET * up
    place = target + (half + GRASP_OFFSET) * up
    z_t = float(context["transport_height"])
    mid = 0.5 * (obj + target)
    mid[:2] += np.asarray(context["transport_bow"], float)
    positions = [
        context["home"],
        grasp + 0.10 * up + np.asarray(context["approach_jitter"]),
        grasp, grasp,
        [obj[0], obj[1], z_t],
        [mid[0], mid[1], z_t],
        [target[0], target[1], z_t],
        place, place,
        place + 0.10 * up + np.asarray(context["retreat_jitter"]),
        context["end"],
    ]
    path = HandPath(np.array(PROGRESS), np.array(positions, float), np.tile(up, (len(PROGRESS), 1)))
    world_T_object = pose_to_matrix(obj, Rotation.from_euler("z", context["object_yaw_deg"], degrees=True).as_quat())
    world_T_target = pose_to_matrix(target)
    return TaskScript(task=NAME, duration=float(context["duration"]), path=path, hand_axis=HAND_AXIS,
                      warp=TimeWarp(tuple(context["time_warp"])),
                      objects={"object": world_T_object, "target": world_T_target},
                      holds=(Hold("object", GRASP_AT, RELEASE_AT),))


def bodies(context: dict) -> list[dict]:
    """The scene's bodies with their markers (see :mod:`.markers`): box with side markers, target plate."""
    h = float(context["table_height"])
    return [
        {"name": "table", "kind": "table", "half_extents": [0.35, 0.55, h / 2], "position": [0.45, -0.05, 0.0]},
        {"name": "object", "half_extents": context["object_half_extents"], "rgba": [0.9, 0.5, 0.15, 1.0],
         "faces": {"+x": 20, "-x": 21, "+y": 22, "-y": 23, "+z": 24}},
        {"name": "target", "half_extents": [0.06, 0.06, 0.001], "rgba": [1.0, 1.0, 1.0, 1.0],
         "faces": {"+z": 25}, "offset": [0.0, 0.0, 0.001]},
    ]


def hand_T_tool() -> np.ndarray:
    """The robot's tool in the hand frame (4, 4): the box hangs ``GRASP_OFFSET`` below the palm along the hand axis
    that stays vertical; the tool tip holds it ``GRASP_HEIGHT`` above its centre, pointing down (tool z = −hand
    axis), fingers closing along the hand's y."""
    axis = HAND_AXIS / np.linalg.norm(HAND_AXIS)
    T = np.eye(4)
    T[:3, :3] = frame_from_axes(-axis, np.cross(-axis, [0.0, 1.0, 0.0]))  # fingers (tool x) along the hand's y
    T[:3, 3] = -(GRASP_OFFSET - GRASP_HEIGHT) * axis
    return T


def top_grasp_rotation(yaw: float = 0.0) -> Rotation:
    """The robot's tool pointing straight down (approach axis z = world −z), turned by ``yaw`` about the vertical."""
    return Rotation.from_euler("z", yaw) * Rotation.from_euler("x", np.pi)


def synthetic(task, rng: np.random.Generator, k: int, samples: int) -> Demonstration:
    """Demonstration ``k`` made up in the tool's task space (thesis §6.1.1): from near the task's start over the box,
    down, grasp, up to a transport height, across, down onto the target, release, up; the box's start in its
    ``at.range``, the phase timings, the yaw and the duration (10-14 s) vary."""
    ctx = placed(task, {"object": rng.uniform(*placement_range(task, "object"))})
    obj, target = ctx.position("object"), ctx.position("target")
    half = np.asarray(task.bodies["object"].size) / 2
    grasp_p = obj + [0, 0, GRASP_HEIGHT]
    place_p = target + [0, 0, half[2] + GRASP_HEIGHT + 0.003]
    lift = np.array([0, 0, 0.15 + rng.uniform(-0.005, 0.005)])
    up = np.array([0, 0, 0.08])
    start = home(task) + rng.uniform(-0.03, 0.03, 3)
    points = np.stack([start, grasp_p + up, grasp_p, grasp_p, grasp_p + lift, place_p + lift, place_p, place_p,
                       place_p + up])
    knots = phases(rng, [0.0, 0.2, 0.28, 0.36, 0.45, 0.72, 0.8, 0.88, 1.0])
    duration = rng.uniform(10.0, 14.0)
    t = np.linspace(0.0, duration, samples)
    s = t / duration
    effector = via(s, knots, points)
    closes, opens = 0.5 * (knots[2] + knots[3]), 0.5 * (knots[6] + knots[7])  # mid-way through each pause
    held = (s >= closes) & (s < opens)
    obj_traj = np.where(held[:, None], effector - [0, 0, GRASP_HEIGHT],
                        np.where((s < closes)[:, None], obj, place_p - [0, 0, GRASP_HEIGHT]))
    yaw = np.interp(s, [0, knots[2], knots[7], 1], np.r_[0.0, rng.uniform(-0.25, 0.25, 2), 0.0])
    R = Rotation.from_euler("z", yaw[:, None]) * Rotation.from_euler("x", np.pi)
    return Demonstration(t=t, effector=Trajectory(position=effector, orientation=R.as_quat()),
                         objects={"object": Trajectory(position=obj_traj), "target": Trajectory(position=target)},
                         grasp=held.astype(float), name=f"demo_{k:02d}",
                         metadata={"generator": "dbnimit.execution.synthetic", "task": task.name})
