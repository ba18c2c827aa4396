"""Building blocks of a script's task-space demonstrations (its ``synthetic``, :mod:`dbnimit.execution.synthetic`).

Made-up demonstrations move the robot's tool — not HAL's hand — along minimum-jerk segments through
via points, in a context of the task file: :func:`placed` puts the task's bodies at given anchors,
:func:`placement_range` and :func:`home` read the file's ranges and start, :func:`phases` jitters the
knots of the via points per demonstration, and :func:`frame_from_axes` builds a tool frame (a
script's ``hand_T_tool``) from its approach axis.
"""

from __future__ import annotations

import numpy as np

from ..placement import Context, place_body

__all__ = ["min_jerk", "via", "phases", "placed", "placement_range", "home", "frame_from_axes"]


def min_jerk(s: np.ndarray) -> np.ndarray:
    """The minimum-jerk profile 10 s³ − 15 s⁴ + 6 s⁵ of progress ``s`` (clipped to [0, 1])."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def via(times: np.ndarray, knots: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Positions at ``times`` (normalised) through ``points`` (K, d) at ``knots`` (K,), min-jerk per segment."""
    seg = np.clip(np.searchsorted(knots, times, side="right") - 1, 0, len(knots) - 2)
    s = (times - knots[seg]) / (knots[seg + 1] - knots[seg])
    return points[seg] + min_jerk(s)[:, None] * (points[seg + 1] - points[seg])


def phases(rng: np.random.Generator, knots: list[float], jitter: float = 0.012) -> np.ndarray:
    """``knots`` with every inner one moved by up to ``jitter`` (uniform), the first and last kept."""
    k = np.array(knots, float)
    k[1:-1] += rng.uniform(-jitter, jitter, len(k) - 2)
    return k


def placed(task, anchors: dict, sizes: dict | None = None) -> Context:
    """A context of ``task`` (a Task) with its bodies' anchors at ``anchors`` (x, y on the table, or x, y, z;
    a body not named stays at its ``at.position``) and of ``sizes`` (default: the file's sizes)."""
    objects, out_sizes = {}, {}
    for name, body in task.bodies.items():
        size = np.asarray((sizes or {}).get(name, body.size), float)
        a = np.asarray(anchors.get(name, body.placement.position), float)
        if a.shape == (2,):
            a = np.r_[a, 0.0]
        objects[name] = place_body(task, body, size, a)
        if body.size_ranges:
            out_sizes[name] = size
    return Context(task.name, objects, sizes=out_sizes, spec=task)


def placement_range(task, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of body ``name``'s ``at.range`` in the task file, one entry per ranged axis."""
    ranges = task.bodies[name].placement.ranges
    return np.array([r[0] for r in ranges.values()]), np.array([r[1] for r in ranges.values()])


def home(task) -> np.ndarray:
    """The tool's start position (``start.effector``) of the task file."""
    return np.asarray(task.start.effector, float)


def frame_from_axes(z: np.ndarray, y_hint: np.ndarray) -> np.ndarray:
    """Rotation matrix (columns x, y, z) with z along ``z`` and y as close to ``y_hint`` as possible."""
    z = np.asarray(z, float) / np.linalg.norm(z)
    y = np.asarray(y_hint, float) - np.dot(y_hint, z) * z
    y /= np.linalg.norm(y)
    return np.column_stack([np.cross(y, z), y, z])
