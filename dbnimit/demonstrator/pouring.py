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

from ..poses import pose_to_matrix
from .arm import ArmGeometry, aligned_rotation, feasible_hand_rotation
from .paths import HandPath
from .script import Hold, TaskScript, hand_position_for
from .timewarp import TimeWarp, random_time_warp

__all__ = ["NAME", "OBJECTS", "HAND_AXIS", "sample_context", "script", "bodies"]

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


def sample_context(rng: np.random.Generator | None) -> dict:
    """Scene and variation of one demonstration; ``rng=None`` gives the nominal one (no variation)."""
    def u(lo, hi):
        return 0.5 * (lo + hi) if rng is None else float(rng.uniform(lo, hi))

    def jitter(scale, size=3):
        return [0.0] * size if rng is None else (scale * rng.standard_normal(size)).tolist()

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
    """The demonstration described by ``context`` as a task script."""
    import dbnimit.robots as robots

    geometry = ArmGeometry.from_chain(robots.load("hal"))
    up = np.array([0.0, 0.0, 1.0])
    tilt = np.radians(float(context["tilt_deg"]))
    pour_dir = np.array([0.0, np.sin(tilt), np.cos(tilt)])   # the bottle tips towards +y (the glass side)
    bottle = np.asarray(context["bottle_start"], float)
    glass = np.asarray(context["glass"], float)
    glass_top = glass + np.array([0.0, 0.0, float(context["glass_half_extents"][2])])
    grasp = hand_position_for(geometry, HAND_P_BOTTLE, bottle, HAND_AXIS, up)
    R_grasp = feasible_hand_rotation(geometry, grasp, HAND_AXIS, up)
    palm_out = R_grasp.apply([0.0, 0.0, 1.0])            # from the bottle towards the back of the hand
    lift = grasp + float(context["lift"]) * up
    # the arm tips the bottle from its upright pose next to the glass: predict that orientation and
    # take the elbow root closest to it (the one the continuous motion reaches)
    upright = hand_position_for(geometry, HAND_P_MOUTH, glass_top + np.array([0.0, -0.10, 0.18]), HAND_AXIS, up)
    R_upright = feasible_hand_rotation(geometry, upright, HAND_AXIS, up)
    predicted = aligned_rotation(up, pour_dir) * R_upright
    pour = hand_position_for(geometry, HAND_P_MOUTH, glass_top + float(context["mouth_clearance"]) * up,
                             HAND_AXIS, pour_dir, reference=predicted)
    pre_pour = pour + np.array([0.0, -0.04, 0.06]) + np.asarray(context["via_jitter"])
    positions = [context["home"], grasp + 0.07 * palm_out + 0.03 * up, grasp, grasp, lift, pre_pour,
                 pour, pour + np.array([0.0, 0.0, 0.005]), pre_pour, lift, grasp, grasp, context["end"]]
    directions = np.tile(up, (len(PROGRESS), 1))
    directions[list(POUR)] = pour_dir
    path = HandPath(np.array(PROGRESS), np.array(positions, float), directions)
    return TaskScript(task=NAME, duration=float(context["duration"]), path=path, hand_axis=HAND_AXIS,
                      warp=TimeWarp(tuple(context["time_warp"])),
                      objects={"bottle": pose_to_matrix(bottle), "glass": pose_to_matrix(glass)},
                      holds=(Hold("bottle", GRASP_AT, RELEASE_AT),))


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
