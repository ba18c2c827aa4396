"""Pouring (thesis §6.2.1, figs 6.11-6.12): grasp a bottle, tip it over a glass, put it back where it stood.

The right hand grasps the upright bottle from its side, lifts it, carries it next to the glass,
tilts it beyond horizontal (95-105°) towards the glass so that its mouth is above the glass,
holds it there, turns it upright again and puts it back on its starting place. Bottle and glass
positions, the tilt, the via points, the duration and the time warp vary per demonstration.
The constrained hand axis is the bottle's axis (HAND_AXIS in the hand frame); the roll about it
is left to the arm.
"""

from __future__ import annotations

import numpy as np

from scipy.spatial.transform import Rotation

from ...demonstration import Demonstration, Trajectory
from ...errors import DataError
from ...poses import pose_to_matrix
from ..arm import ArmGeometry, aligned_rotation, feasible_hand_rotation
from ..paths import HandPath
from ..script import Hold, TaskScript, hand_position_for, rotation_reached
from ..task_space import frame_from_axes, home, min_jerk, phases, placed, via
from ..timewarp import TimeWarp, random_time_warp
from ..variation import Variation

__all__ = ["NAME", "OBJECTS", "HAND_AXIS", "POUR_ROTATION", "sample_context", "script", "bodies", "hand_T_tool",
           "synthetic", "side_grasp_rotation"]

NAME = "pouring"
OBJECTS = ("bottle", "glass")
TABLE_HEIGHT = 0.72
BOTTLE_HALF = (0.035, 0.035, 0.10)
GLASS_HALF = (0.04, 0.04, 0.05)
FOREARM_TILT = np.radians(15.0)
HAND_AXIS = np.array([-np.sin(FOREARM_TILT), np.cos(FOREARM_TILT), 0.0])  # the bottle's axis in the hand frame
# bottle centre in the hand frame: on the palm side (-z), grasped 2 cm above its middle
HAND_P_BOTTLE = np.array([0.0, 0.0, -(BOTTLE_HALF[0] + 0.02)]) - 0.02 * HAND_AXIS
HAND_P_MOUTH = HAND_P_BOTTLE + BOTTLE_HALF[2] * HAND_AXIS
PROGRESS = (0.0, 0.14, 0.22, 0.26, 0.36, 0.46, 0.54, 0.64, 0.72, 0.82, 0.89, 0.93, 1.0)
GRASP_AT, RELEASE_AT = 0.24, 0.91
POUR = (6, 7)   # via points (indices) with the bottle tipped
GRASP_VIA = 2   # the via point where the hand closes on the bottle
ROOT_ITERATIONS = 4


def sample_context(rng: np.random.Generator | None) -> dict:
    """Scene and variation of one demonstration; ``rng=None`` gives the nominal one (no variation)."""
    draw = Variation(rng)
    u, jitter = draw.uniform, draw.jitter
    warp = TimeWarp() if rng is None else random_time_warp(rng, 0.3)
    return {
        "task": NAME,
        "table_height": TABLE_HEIGHT,
        "bottle_half_extents": list(BOTTLE_HALF),
        "glass_half_extents": list(GLASS_HALF),
        "bottle_start": [u(0.32, 0.42), u(-0.30, -0.20), TABLE_HEIGHT + BOTTLE_HALF[2]],
        "glass": [u(0.36, 0.46), u(-0.02, 0.08), TABLE_HEIGHT + GLASS_HALF[2]],
        "tilt_deg": u(95.0, 105.0),
        "home": (np.array([0.20, -0.32, 0.88]) + jitter(0.015)).tolist(),
        "end": (np.array([0.21, -0.30, 0.90]) + jitter(0.015)).tolist(),
        "lift": u(0.10, 0.14),
        "mouth_clearance": u(0.03, 0.05),
        "via_jitter": jitter(0.01, 3),
        "duration": u(16.0, 20.0),
        "time_warp": list(warp.coefficients),
    }


def script(context: dict) -> TaskScript:
    """The demonstration described by ``context`` as a task script.

    The hand is placed so that the bottle's centre lands on the bottle at the grasp and its mouth
    ``mouth_clearance`` above the glass's rim while pouring, each for the elbow root the continuous motion
    reaches there (:func:`rotation_reached`): placed for the other root, the roll about the bottle's axis
    moves the mouth by up to twice its 5.5 cm offset from the palm (two of four demonstrations poured 7 cm
    beside the glass before this check)."""
    import dbnimit.robots as robots

    geometry = ArmGeometry.from_chain(robots.load("hal"))
    up = np.array([0.0, 0.0, 1.0])
    tilt = np.radians(float(context["tilt_deg"]))
    pour_dir = np.array([0.0, np.sin(tilt), np.cos(tilt)])   # the bottle tips towards +y (the glass side)
    bottle = np.asarray(context["bottle_start"], float)
    glass = np.asarray(context["glass"], float)
    glass_top = glass + np.array([0.0, 0.0, float(context["glass_half_extents"][2])])
    mouth_at = glass_top + float(context["mouth_clearance"]) * up
    # the arm tips the bottle from its upright pose next to the glass: predict that orientation and
    # take the elbow root closest to it (the one the continuous motion reaches, checked below)
    upright = hand_position_for(geometry, HAND_P_MOUTH, glass_top + np.array([0.0, -0.10, 0.18]), HAND_AXIS, up)
    R_upright = feasible_hand_rotation(geometry, upright, HAND_AXIS, up)
    grasp_root, pour_root = None, aligned_rotation(up, pour_dir) * R_upright
    for _ in range(ROOT_ITERATIONS):
        grasp = hand_position_for(geometry, HAND_P_BOTTLE, bottle, HAND_AXIS, up, reference=grasp_root)
        pour = hand_position_for(geometry, HAND_P_MOUTH, mouth_at, HAND_AXIS, pour_dir, reference=pour_root)
        path = _path(context, geometry, grasp, pour, grasp_root, pour_dir, up)
        grasp_root = rotation_reached(geometry, path, PROGRESS[GRASP_VIA], HAND_AXIS)
        pour_root = rotation_reached(geometry, path, PROGRESS[POUR[0]], HAND_AXIS)
        misses = (np.linalg.norm(grasp + grasp_root.apply(HAND_P_BOTTLE) - bottle),
                  np.linalg.norm(pour + pour_root.apply(HAND_P_MOUTH) - mouth_at))
        if max(misses) < 1e-3:
            break
    else:
        raise DataError(f"pouring script: the hand reaches the bottle {misses[0] * 100:.1f} cm and the glass "
                        f"{misses[1] * 100:.1f} cm off for every elbow root tried (bottle {np.round(bottle, 3).tolist()}, "
                        f"glass {np.round(glass, 3).tolist()}); draw another context")
    return TaskScript(task=NAME, duration=float(context["duration"]), path=path, hand_axis=HAND_AXIS,
                      warp=TimeWarp(tuple(context["time_warp"])),
                      objects={"bottle": pose_to_matrix(bottle), "glass": pose_to_matrix(glass)},
                      holds=(Hold("bottle", GRASP_AT, RELEASE_AT),))


def _path(context: dict, geometry: ArmGeometry, grasp: np.ndarray, pour: np.ndarray, grasp_root: Rotation | None,
          pour_dir: np.ndarray, up: np.ndarray) -> HandPath:
    """The via-point hand path through ``grasp`` and ``pour`` (the approach backs off along the palm's normal)."""
    R_grasp = feasible_hand_rotation(geometry, grasp, HAND_AXIS, up, reference=grasp_root)
    palm_out = R_grasp.apply([0.0, 0.0, 1.0])            # from the bottle towards the back of the hand
    lift = grasp + float(context["lift"]) * up
    pre_pour = pour + np.array([0.0, -0.04, 0.06]) + np.asarray(context["via_jitter"])
    positions = [context["home"], grasp + 0.07 * palm_out + 0.03 * up, grasp, grasp, lift, pre_pour,
                 pour, pour + np.array([0.0, 0.0, 0.005]), pre_pour, lift, grasp, grasp, context["end"]]
    directions = np.tile(up, (len(PROGRESS), 1))
    directions[list(POUR)] = pour_dir
    return HandPath(np.array(PROGRESS), np.array(positions, float), directions)


def bodies(context: dict) -> list[dict]:
    """The scene's bodies with their markers: a square bottle and a glass, markers on their sides."""
    h = float(context["table_height"])
    return [
        {"name": "table", "kind": "table", "half_extents": [0.35, 0.55, h / 2], "position": [0.45, -0.05, 0.0]},
        {"name": "bottle", "half_extents": context["bottle_half_extents"], "rgba": [0.2, 0.55, 0.3, 1.0],
         "faces": {"+x": 30, "-x": 31, "+y": 32, "-y": 33}},
        {"name": "glass", "half_extents": context["glass_half_extents"], "rgba": [0.6, 0.8, 0.95, 1.0],
         "faces": {"+x": 34, "-x": 35, "+y": 36, "-y": 37}},
    ]


def hand_T_tool() -> np.ndarray:
    """The robot's tool in the hand frame (4, 4): the tip on the bottle's axis 2 cm above its middle (where the
    palm grasps it), approaching from the palm side (tool z = −hand z) with the bottle's axis along tool y."""
    axis = HAND_AXIS / np.linalg.norm(HAND_AXIS)
    T = np.eye(4)
    T[:3, :3] = frame_from_axes([0.0, 0.0, -1.0], axis)
    T[:3, 3] = HAND_P_BOTTLE + 0.02 * axis
    return T


POUR_ROTATION = np.radians(100.0)
"""Tilt of the bottle in the task-space demonstrations (about the tool's approach axis)."""


def side_grasp_rotation(yaw: float = 0.0) -> Rotation:
    """The robot's tool holding an upright bottle from the side: approach axis z along world +x (turned
    by ``yaw`` about the vertical), fingers closing along world y, tool y pointing up."""
    R = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # columns: x_g = y_w, y_g = z_w, z_g = x_w
    return Rotation.from_euler("z", yaw) * Rotation.from_matrix(R)


def synthetic(task, rng: np.random.Generator, k: int, samples: int) -> Demonstration:
    """Demonstration ``k`` made up in the tool's task space (thesis §6.2.1): grasp the bottle from the robot's side,
    lift it, tip it ``POUR_ROTATION`` with its mouth over the glass's rim, turn it back and put it where it stood;
    bottle and glass positions, the phase timings and the duration (18-22 s) vary. The bottle's and glass's sizes
    are the task file's."""
    bottle_half = np.asarray(task.bodies["bottle"].size) / 2
    glass_half = np.asarray(task.bodies["glass"].size) / 2
    ctx = placed(task, {"bottle": rng.uniform([0.46, -0.26], [0.56, -0.14]),
                        "glass": rng.uniform([0.47, 0.0], [0.57, 0.1])})
    bottle, glass = ctx.position("bottle"), ctx.position("glass")
    hold = side_grasp_rotation()
    grasp_p = bottle + [0, 0, 0.03]                      # tip 3 cm above the bottle's centre
    bottle_T = np.array([0, 0, -0.03])                   # bottle centre relative to the tip (world, upright)
    back = np.array([-0.08, 0, 0])                       # approach from the robot's side
    lift = np.array([0, 0, 0.12])
    # pour: the mouth goes over the glass's rim; the bottle turns about the tool's z axis (world x)
    tilt = Rotation.from_rotvec([-POUR_ROTATION, 0, 0])  # mouth towards +y (the glass)
    mouth_local = np.array([0, 0, bottle_half[2]]) - bottle_T  # mouth relative to the tip, bottle upright
    rim = glass + [0, 0, glass_half[2] + 0.04]
    pour_p = rim - tilt.apply(mouth_local)
    pre_pour = pour_p + np.array([0, -0.06, 0.06])
    start = home(task) + rng.uniform(-0.03, 0.03, 3)
    points = np.stack([start, grasp_p + back, grasp_p, grasp_p, grasp_p + lift, pre_pour, pour_p, pour_p,
                       pre_pour, grasp_p + lift, grasp_p, grasp_p, grasp_p + back])
    knots = phases(rng, [0.0, 0.12, 0.2, 0.24, 0.32, 0.42, 0.5, 0.6, 0.68, 0.78, 0.86, 0.9, 1.0])
    duration = rng.uniform(18.0, 22.0)
    t = np.linspace(0.0, duration, samples)
    s = t / duration
    effector = via(s, knots, points)
    angle = np.interp(s, [0, knots[5], knots[6], knots[7], knots[8], 1.0], [0, 0, 1, 1, 0, 0])
    angle = min_jerk(angle) * POUR_ROTATION
    R_tilt = Rotation.from_rotvec(np.outer(-angle, [1.0, 0.0, 0.0]))
    R_ee = R_tilt * hold
    held = (s >= knots[3]) & (s < knots[11])
    b_pos = np.where(held[:, None], effector + R_tilt.apply(bottle_T), bottle)
    b_rot = np.where(held[:, None], R_tilt.as_quat(), np.array([0.0, 0.0, 0.0, 1.0]))
    return Demonstration(t=t, effector=Trajectory(position=effector, orientation=R_ee.as_quat()),
                         objects={"bottle": Trajectory(position=b_pos, orientation=b_rot),
                                  "glass": Trajectory(position=glass, orientation=[0.0, 0.0, 0.0, 1.0])},
                         grasp=held.astype(float), name=f"demo_{k:02d}",
                         metadata={"generator": "dbnimit.execution.synthetic", "task": task.name})
