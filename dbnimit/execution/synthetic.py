"""Task-space demonstrations of the three thesis tasks, made up without a demonstrator body.

Minimum-jerk paths through via points (start → approach → grasp → transport → place …), with
per-demonstration variation of the start, the object positions, the phase timings and the
duration, as the demonstrator varies them (thesis §6.1.1, §6.2.1, §6.3.1). They stand in for the
HAL demonstrations in fast tests and in ``dbnimit demo --synthetic``; the effector's orientation
is the tool's (Zora's gripper) orientation, so no retargeting is needed.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..demonstration import Demonstration, Trajectory
from ..errors import ConfigError
from .contexts import BOTTLE_HALF, CORNERS, GLASS_HALF, OBJECT_HALF, _place, task_of


def _placed(task_name: str, anchors: dict, sizes: dict | None = None):
    """A context of a shipped task with its bodies' anchors at ``anchors`` (x, y on the table, or x, y, z)."""
    from .contexts import Context

    task = task_of(task_name)
    objects, out_sizes = {}, {}
    for name, body in task.bodies.items():
        size = np.asarray((sizes or {}).get(name, body.size), float)
        a = np.asarray(anchors.get(name, body.placement.position), float)
        if a.shape == (2,):
            a = np.r_[a, 0.0]
        objects[name] = _place(task, body, size, a)
        if body.size_ranges:
            out_sizes[name] = size
    return Context(task.name, objects, sizes=out_sizes, spec=task)


def _range(task_name: str, name: str) -> tuple[np.ndarray, np.ndarray]:
    ranges = task_of(task_name).bodies[name].placement.ranges
    return np.array([r[0] for r in ranges.values()]), np.array([r[1] for r in ranges.values()])


def _home(task_name: str) -> np.ndarray:
    return np.asarray(task_of(task_name).start.effector, float)


SPONGE_SIZE = np.asarray(task_of("whiteboard").tool.footprint, float)

__all__ = ["synthetic_demonstrations", "GRASP_HEIGHT", "POUR_ROTATION"]

GRASP_HEIGHT = 0.02
"""Where the gripper tip holds the pick-and-place object: this far above its centre (m)."""
POUR_ROTATION = np.radians(100.0)
"""Tilt of the bottle while pouring (about the gripper's approach axis)."""


def _min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def _via(times: np.ndarray, knots: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Positions at ``times`` (normalised) through ``points`` (K, d) at ``knots`` (K,), min-jerk per segment."""
    seg = np.clip(np.searchsorted(knots, times, side="right") - 1, 0, len(knots) - 2)
    s = (times - knots[seg]) / (knots[seg + 1] - knots[seg])
    return points[seg] + _min_jerk(s)[:, None] * (points[seg + 1] - points[seg])


def _phases(rng: np.random.Generator, knots: list[float], jitter: float = 0.012) -> np.ndarray:
    k = np.array(knots, float)
    k[1:-1] += rng.uniform(-jitter, jitter, len(k) - 2)
    return k


def top_grasp_rotation(yaw: float = 0.0) -> Rotation:
    """Zora's gripper pointing straight down (approach axis z = world −z), turned by ``yaw`` about the vertical."""
    return Rotation.from_euler("z", yaw) * Rotation.from_euler("x", np.pi)


def _pick_and_place_demo(rng: np.random.Generator, k: int, samples: int) -> Demonstration:
    ctx = _placed("pick_and_place", {"object": rng.uniform(*_range("pick_and_place", "object"))})
    obj, target = ctx.position("object"), ctx.position("target")
    grasp_p = obj + [0, 0, GRASP_HEIGHT]
    place_p = target + [0, 0, OBJECT_HALF[2] + GRASP_HEIGHT + 0.003]
    lift = np.array([0, 0, 0.15 + rng.uniform(-0.005, 0.005)])
    up = np.array([0, 0, 0.08])
    start = _home("pick_and_place") + rng.uniform(-0.03, 0.03, 3)
    points = np.stack([start, grasp_p + up, grasp_p, grasp_p, grasp_p + lift, place_p + lift, place_p, place_p,
                       place_p + up])
    knots = _phases(rng, [0.0, 0.2, 0.28, 0.36, 0.45, 0.72, 0.8, 0.88, 1.0])
    duration = rng.uniform(10.0, 14.0)
    t = np.linspace(0.0, duration, samples)
    s = t / duration
    effector = _via(s, knots, points)
    closes, opens = 0.5 * (knots[2] + knots[3]), 0.5 * (knots[6] + knots[7])  # mid-way through each pause
    held = (s >= closes) & (s < opens)
    obj_traj = np.where(held[:, None], effector - [0, 0, GRASP_HEIGHT],
                        np.where((s < closes)[:, None], obj, place_p - [0, 0, GRASP_HEIGHT]))
    yaw = np.interp(s, [0, knots[2], knots[7], 1], np.r_[0.0, rng.uniform(-0.25, 0.25, 2), 0.0])
    R = Rotation.from_euler("z", yaw[:, None]) * Rotation.from_euler("x", np.pi)
    return Demonstration(t=t, effector=Trajectory(position=effector, orientation=R.as_quat()),
                         objects={"object": Trajectory(position=obj_traj), "target": Trajectory(position=target)},
                         grasp=held.astype(float), name=f"demo_{k:02d}",
                         metadata={"generator": "dbnimit.execution.synthetic", "task": "pick_and_place"})


def side_grasp_rotation(yaw: float = 0.0) -> Rotation:
    """Zora's gripper holding an upright bottle from the side: approach axis z along world +x (turned
    by ``yaw`` about the vertical), fingers closing along world y, gripper y pointing up."""
    R = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # columns: x_g = y_w, y_g = z_w, z_g = x_w
    return Rotation.from_euler("z", yaw) * Rotation.from_matrix(R)


def _pouring_demo(rng: np.random.Generator, k: int, samples: int) -> Demonstration:
    ctx = _placed("pouring", {"bottle": rng.uniform([0.46, -0.26], [0.56, -0.14]),
                              "glass": rng.uniform([0.47, 0.0], [0.57, 0.1])})
    bottle, glass = ctx.position("bottle"), ctx.position("glass")
    hold = side_grasp_rotation()
    grasp_p = bottle + [0, 0, 0.03]                      # tip 3 cm above the bottle's centre
    bottle_T = np.array([0, 0, -0.03])                   # bottle centre relative to the tip (world, upright)
    back = np.array([-0.08, 0, 0])                       # approach from the robot's side
    lift = np.array([0, 0, 0.12])
    # pour: the mouth goes over the glass's rim; the bottle turns about the gripper's z axis (world x)
    tilt = Rotation.from_rotvec([-POUR_ROTATION, 0, 0])  # mouth towards +y (the glass)
    mouth_local = np.array([0, 0, BOTTLE_HALF[2]]) - bottle_T  # mouth relative to the tip, bottle upright
    rim = glass + [0, 0, GLASS_HALF[2] + 0.04]
    pour_p = rim - tilt.apply(mouth_local)
    pre_pour = pour_p + np.array([0, -0.06, 0.06])
    start = _home("pouring") + rng.uniform(-0.03, 0.03, 3)
    points = np.stack([start, grasp_p + back, grasp_p, grasp_p, grasp_p + lift, pre_pour, pour_p, pour_p,
                       pre_pour, grasp_p + lift, grasp_p, grasp_p, grasp_p + back])
    knots = _phases(rng, [0.0, 0.12, 0.2, 0.24, 0.32, 0.42, 0.5, 0.6, 0.68, 0.78, 0.86, 0.9, 1.0])
    duration = rng.uniform(18.0, 22.0)
    t = np.linspace(0.0, duration, samples)
    s = t / duration
    effector = _via(s, knots, points)
    angle = np.interp(s, [0, knots[5], knots[6], knots[7], knots[8], 1.0], [0, 0, 1, 1, 0, 0])
    angle = _min_jerk(angle) * POUR_ROTATION
    R_tilt = Rotation.from_rotvec(np.outer(-angle, [1.0, 0.0, 0.0]))
    R_ee = R_tilt * hold
    held = (s >= knots[3]) & (s < knots[11])
    b_pos = np.where(held[:, None], effector + R_tilt.apply(bottle_T), bottle)
    b_rot = np.where(held[:, None], R_tilt.as_quat(), np.array([0.0, 0.0, 0.0, 1.0]))
    return Demonstration(t=t, effector=Trajectory(position=effector, orientation=R_ee.as_quat()),
                         objects={"bottle": Trajectory(position=b_pos, orientation=b_rot),
                                  "glass": Trajectory(position=glass, orientation=[0.0, 0.0, 0.0, 1.0])},
                         grasp=held.astype(float), name=f"demo_{k:02d}",
                         metadata={"generator": "dbnimit.execution.synthetic", "task": "pouring"})


def zigzag(size: tuple[float, float], strokes: int, margin: np.ndarray = SPONGE_SIZE / 2) -> np.ndarray:
    """Board-frame via points (K, 2) of a zig-zag wipe from the upper-left to the upper-right corner:
    down and up strokes across the width, then back along the top edge."""
    w, h = size
    xs = np.linspace(margin[0], w - margin[0], strokes)
    pts = [[margin[0], margin[1]]]
    for i, x in enumerate(xs):
        top, bottom = [x, margin[1]], [x, h - margin[1]]
        pts += [top, bottom] if i % 2 == 0 else [bottom, top]
    pts.append([w - margin[0], margin[1]])
    return np.array(pts, float)


def _whiteboard_demo(rng: np.random.Generator, k: int, samples: int) -> Demonstration:
    size = (0.22, 0.16) if k % 2 == 0 else (0.32, 0.26)
    size = (size[0] + rng.uniform(-0.01, 0.01), size[1] + rng.uniform(-0.01, 0.01))
    yz = rng.uniform([-0.05, 1.0], [0.05, 1.1])
    board = task_of("whiteboard").bodies["board"]
    ctx = _placed("whiteboard", {"board": [board.placement.position[0], yz[0], yz[1]]},
                  {"board": [size[0], size[1], board.size[2]]})
    origin, quat = ctx.position("board"), ctx.orientation("board")
    R = Rotation.from_quat(quat)
    pts2 = zigzag(size, 5)
    local = np.c_[pts2, np.zeros(len(pts2))]
    away = np.array([0.0, 0.0, -0.06])                    # 6 cm off the board, towards the robot
    board_pts = origin + R.apply(local)
    start = _home("whiteboard") + rng.uniform(-0.02, 0.02, 3)
    points = np.vstack([start, origin + R.apply(local[0] + away), board_pts, origin + R.apply(local[-1] + away)])
    K = len(points)
    knots = np.r_[0.0, 0.12, np.linspace(0.2, 0.9, K - 3), 1.0]
    knots[2:-1] += rng.uniform(-0.005, 0.005, K - 3)
    duration = rng.uniform(16.0, 20.0)
    t = np.linspace(0.0, duration, samples)
    effector = _via(t / duration, knots, points)
    objects = {"board": Trajectory(position=origin, orientation=quat)}
    for name in CORNERS:
        objects[name] = Trajectory(position=ctx.position(name), orientation=quat)
    return Demonstration(t=t, effector=Trajectory(position=effector), objects=objects, name=f"demo_{k:02d}",
                         metadata={"generator": "dbnimit.execution.synthetic", "task": "whiteboard",
                                   "board_size": list(size)})


_BUILDERS = {"pick_and_place": _pick_and_place_demo, "pouring": _pouring_demo, "whiteboard": _whiteboard_demo}


def synthetic_demonstrations(task: str, n: int, seed: int = 0, samples: int = 150) -> list[Demonstration]:
    """``n`` made-up demonstrations of ``task`` (pick_and_place, pouring, whiteboard), reproducible from ``seed``."""
    if task not in _BUILDERS:
        raise ConfigError(f"task: expected one of {', '.join(_BUILDERS)}, got {task!r}")
    if n < 1:
        raise ConfigError(f"n: expected at least one demonstration, got {n}")
    rng = np.random.default_rng(seed)
    return [_BUILDERS[task](rng, k, samples) for k in range(n)]
