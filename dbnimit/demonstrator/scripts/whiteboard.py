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
from scipy.spatial.transform import Rotation

from ...demonstration import Demonstration, Trajectory
from ...poses import pose_to_matrix
from ..paths import HandPath
from ..script import TaskScript
from ..task_space import frame_from_axes, home, placed, via
from ..timewarp import TimeWarp, random_time_warp
from ..variation import Variation

__all__ = ["NAME", "OBJECTS", "HAND_AXIS", "sample_context", "script", "bodies", "board_axes", "hand_T_tool",
           "synthetic", "tool_zigzag"]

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
    draw = Variation(rng)
    u = draw.uniform
    warp = TimeWarp() if rng is None else random_time_warp(rng, 0.3)
    width, height = u(0.22, 0.32), u(0.16, 0.26)
    centre = np.array([BOARD_X, u(-0.235, -0.205), u(1.08, 1.14)])
    R = board_axes()
    origin = centre - 0.5 * width * R[:, 0] - 0.5 * height * R[:, 1]
    jitter = draw.jitter(0.008, 2 * STROKES)
    home = np.array([0.22, -0.30, 0.95]) + draw.jitter(0.015)
    end = np.array([0.24, -0.28, 0.97]) + draw.jitter(0.015)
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
    from ..arm import aligned_rotation

    T = np.eye(4)
    T[:3, :3] = aligned_rotation([0.0, 0.0, 1.0], HAND_AXIS).as_matrix()
    T[:3, 3] = (0.015 + 0.5 * SPONGE_THICKNESS) * HAND_AXIS
    return T


def bodies(context: dict) -> list[dict]:
    """The board (a white panel on a stand) and its four corner markers (ids 40-43)."""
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


def hand_T_tool() -> np.ndarray:
    """The robot's tool in the hand frame (4, 4): the tool point on the sponge's face (``CONTACT_OFFSET`` along the
    sponge normal), the tool z the normal into the board."""
    axis = HAND_AXIS / np.linalg.norm(HAND_AXIS)
    T = np.eye(4)
    T[:3, :3] = frame_from_axes(axis, [0.0, 1.0, 0.0])
    T[:3, 3] = CONTACT_OFFSET * axis
    return T


def tool_zigzag(size: tuple[float, float], strokes: int, margin: np.ndarray) -> np.ndarray:
    """Board-frame via points (K, 2) of the tool's zig-zag wipe from the upper-left to the upper-right corner,
    ``margin`` (x, y) inside the edges: down and up strokes across the width, then back along the top edge."""
    w, h = size
    xs = np.linspace(margin[0], w - margin[0], strokes)
    pts = [[margin[0], margin[1]]]
    for i, x in enumerate(xs):
        top, bottom = [x, margin[1]], [x, h - margin[1]]
        pts += [top, bottom] if i % 2 == 0 else [bottom, top]
    pts.append([w - margin[0], margin[1]])
    return np.array(pts, float)


def synthetic(task, rng: np.random.Generator, k: int, samples: int) -> Demonstration:
    """Demonstration ``k`` made up in the tool's task space (thesis §6.3.1): a five-stroke zig-zag over a small or a
    large board (alternating with ``k``), the tool's footprint (``tool.footprint``) inside the edges; board size,
    height and sideways position, the timings and the duration (16-20 s) vary. The board's frames (``frame_of``:
    the corners) are objects too, and ``metadata["board_size"]`` the board's (width, height)."""
    size = (0.22, 0.16) if k % 2 == 0 else (0.32, 0.26)
    size = (size[0] + rng.uniform(-0.01, 0.01), size[1] + rng.uniform(-0.01, 0.01))
    yz = rng.uniform([-0.05, 1.0], [0.05, 1.1])
    board = task.bodies["board"]
    ctx = placed(task, {"board": [board.placement.position[0], yz[0], yz[1]]},
                 {"board": [size[0], size[1], board.size[2]]})
    origin, quat = ctx.position("board"), ctx.orientation("board")
    R = Rotation.from_quat(quat)
    pts2 = tool_zigzag(size, 5, np.asarray(task.tool.footprint, float) / 2)
    local = np.c_[pts2, np.zeros(len(pts2))]
    away = np.array([0.0, 0.0, -0.06])                    # 6 cm off the board, towards the robot
    board_pts = origin + R.apply(local)
    start = home(task) + rng.uniform(-0.02, 0.02, 3)
    points = np.vstack([start, origin + R.apply(local[0] + away), board_pts, origin + R.apply(local[-1] + away)])
    K = len(points)
    knots = np.r_[0.0, 0.12, np.linspace(0.2, 0.9, K - 3), 1.0]
    knots[2:-1] += rng.uniform(-0.005, 0.005, K - 3)
    duration = rng.uniform(16.0, 20.0)
    t = np.linspace(0.0, duration, samples)
    effector = via(t / duration, knots, points)
    objects = {"board": Trajectory(position=origin, orientation=quat)}
    for name in task.frames:
        objects[name] = Trajectory(position=ctx.position(name), orientation=quat)
    return Demonstration(t=t, effector=Trajectory(position=effector), objects=objects, name=f"demo_{k:02d}",
                         metadata={"generator": "dbnimit.execution.synthetic", "task": task.name,
                                   "board_size": list(size)})
