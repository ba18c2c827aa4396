"""Whiteboard cleaning (thesis §6.3.1, fig 6.14): wipe a marked area of an upright board in a zig-zag.

The board stands upright in front of the demonstrator, its cleaning area marked by four corner
markers. The sponge, held in the right hand with its face tilted towards the fingertips (HAL
has no wrist, so the tilt stands in for a bent wrist), is pressed onto the upper-left corner,
wiped down, across, up, across, ... in four vertical strokes and lifted off at the upper-right
corner. Board size and position, stroke jitter, duration and time warp vary per demonstration.

The board frame ("board" object): origin at the area's upper-left corner (as the demonstrator
sees it), x to the right along the board, y downwards along it, z the normal into the board.
"""

from __future__ import annotations

import numpy as np

from ..poses import pose_to_matrix
from .paths import HandPath
from .script import TaskScript
from .timewarp import TimeWarp, random_time_warp

__all__ = ["NAME", "OBJECTS", "HAND_AXIS", "sample_context", "script", "bodies", "board_axes"]

NAME = "whiteboard"
OBJECTS = ("board",)
BOARD_X = 0.46                 # the board's surface, x in the world (m)
SPONGE_TILT = np.radians(50.0)
HAND_AXIS = np.array([np.sin(SPONGE_TILT), 0.0, -np.cos(SPONGE_TILT)])  # sponge normal, palm -> board
SPONGE_THICKNESS = 0.04
CONTACT_OFFSET = 0.015 + SPONGE_THICKNESS   # hand centre to the wiped surface along HAND_AXIS (m)
STROKES = 4
STANDOFF = 0.06                # approach/lift-off distance from the board (m)


def board_axes() -> np.ndarray:
    """world_R_board (3, 3): columns x (right as seen by the demonstrator = -y), y (down = -z), z (+x, into the board)."""
    return np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def sample_context(rng: np.random.Generator | None) -> dict:
    """Scene and variation of one demonstration; ``rng=None`` gives the nominal one (no variation)."""
    def u(lo, hi):
        return 0.5 * (lo + hi) if rng is None else float(rng.uniform(lo, hi))

    warp = TimeWarp() if rng is None else random_time_warp(rng, 0.3)
    width, height = u(0.22, 0.32), u(0.16, 0.26)
    centre = np.array([BOARD_X, u(-0.235, -0.205), u(1.08, 1.14)])
    R = board_axes()
    origin = centre - 0.5 * width * R[:, 0] - 0.5 * height * R[:, 1]
    jitter = [0.0] * (2 * STROKES) if rng is None else (0.008 * rng.standard_normal(2 * STROKES)).tolist()
    home = np.array([0.22, -0.30, 0.95]) + (0.0 if rng is None else 0.015 * rng.standard_normal(3))
    end = np.array([0.24, -0.28, 0.97]) + (0.0 if rng is None else 0.015 * rng.standard_normal(3))
    from scipy.spatial.transform import Rotation

    return {
        "task": NAME,
        "board_origin": origin.tolist(),
        "board_orientation": Rotation.from_matrix(R).as_quat().tolist(),
        "board_size": [width, height],
        "board_margin": 0.05,
        "stroke_jitter": jitter,
        "home": home.tolist(),
        "end": end.tolist(),
        "duration": u(14.0, 18.0),
        "time_warp": list(warp.coefficients),
    }


def zigzag(width: float, height: float, jitter: np.ndarray) -> np.ndarray:
    """Board-frame wipe corners (2 * STROKES, 2): down the left edge, up the next column, ..., up the right edge."""
    points = []
    for k in range(STROKES):
        x = width * k / (STROKES - 1)
        ends = (0.0, height) if k % 2 == 0 else (height, 0.0)
        for j, y in enumerate(ends):
            points.append([x, y])
    points = np.array(points) + np.column_stack([np.zeros(2 * STROKES), jitter])
    points[0, 1] = points[-1, 1] = 0.0       # start and end exactly at the upper corners
    points[:, 1] = np.clip(points[:, 1], 0.0, height)
    return points


def script(context: dict) -> TaskScript:
    """The demonstration described by ``context`` as a task script."""
    from scipy.spatial.transform import Rotation

    origin = np.asarray(context["board_origin"], float)
    R = Rotation.from_quat(context["board_orientation"]).as_matrix()
    width, height = context["board_size"]
    normal = R[:, 2]
    corners = zigzag(width, height, np.asarray(context["stroke_jitter"], float))
    contact = origin + corners[:, :1] * R[:, 0] + corners[:, 1:] * R[:, 1]
    on_board = contact - CONTACT_OFFSET * normal
    positions = [context["home"], on_board[0] - STANDOFF * normal, *on_board, on_board[-1] - STANDOFF * normal,
                 context["end"]]
    lengths = np.linalg.norm(np.diff(np.array(positions, float), axis=0), axis=1) + 0.05
    s = np.concatenate([[0.0], np.cumsum(lengths) / lengths.sum()])
    s[-1] = 1.0
    path = HandPath(s, np.array(positions, float), np.tile(normal, (len(positions), 1)))
    return TaskScript(task=NAME, duration=float(context["duration"]), path=path, hand_axis=HAND_AXIS,
                      warp=TimeWarp(tuple(context["time_warp"])),
                      objects={"board": pose_to_matrix(origin, Rotation.from_matrix(R).as_quat())},
                      holds=(), grasp_signal=False,
                      carried={"sponge": _hand_T_sponge()})


def _hand_T_sponge() -> np.ndarray:
    """The sponge's pose in the hand frame: centred on HAND_AXIS, its face normal along it."""
    from .arm import aligned_rotation

    T = np.eye(4)
    T[:3, :3] = aligned_rotation([0.0, 0.0, 1.0], HAND_AXIS).as_matrix()
    T[:3, 3] = (0.015 + 0.5 * SPONGE_THICKNESS) * HAND_AXIS
    return T


def bodies(context: dict) -> list[dict]:
    """The board (a white panel on a stand) and its four corner markers (ids 40-43)."""
    from scipy.spatial.transform import Rotation

    width, height = context["board_size"]
    m = float(context["board_margin"])
    return [
        {"name": "board", "half_extents": [0.5 * width + m, 0.5 * height + m, 0.005], "rgba": [0.97, 0.97, 0.97, 1.0],
         "faces": {}, "offset": [0.5 * width, 0.5 * height, 0.005]},
        *({"name": f"board_corner_{k}", "frame": "board", "half_extents": [0.0375, 0.0375, 0.0005],
           "rgba": [1.0, 1.0, 1.0, 1.0], "faces": {"+z": 40 + k},
           "offset": [x, y, -0.0006], "rotation": Rotation.from_euler("x", np.pi).as_quat().tolist()}
          for k, (x, y) in enumerate([(0.0, 0.0), (width, 0.0), (0.0, height), (width, height)])),
        {"name": "sponge", "frame": "hand", "half_extents": [0.05, 0.035, 0.5 * SPONGE_THICKNESS],
         "rgba": [0.95, 0.85, 0.2, 1.0], "faces": {}},
    ]
