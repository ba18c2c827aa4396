"""A cluttered shelf for pick-and-place: boxes and cylinders standing on the table around the pick and the place.

The task's table is the shelf board; ``count`` items (boxes 3–8 cm wide, cylinders 3–7 cm across, 6–20 cm tall,
half of each, boxes turned about the vertical) are drawn uniformly over the board and kept where they leave the
task solvable: every item's footprint stays ``corridor`` m (horizontally) from the *work region* — the pick and
the place, the straight transport between them, and the side of it towards the robot (the path shifted
``approach`` m towards −x, where the arm reaches in from) — and 1 cm from the items kept before it. So the
target stands among items beyond it and beside it, the object among items beside it, and the arm's way in,
down, across and out stays as wide as the corridor. Items that do not fit after many draws are left out (the
count is then lower: it is reported by the variant's obstacle list).
"""

from __future__ import annotations

import numpy as np

__all__ = ["shelf_clutter", "segment_distance_2d"]


def segment_distance_2d(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Horizontal distance (N,) of points (N, 2) to the segment a–b (2,)."""
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def _work_distance(xy: np.ndarray, a: np.ndarray, b: np.ndarray, approach: float) -> np.ndarray:
    """Horizontal distance (N,) of points to the quadrilateral a, b, b − approach·x, a − approach·x (0 inside)."""
    shift = np.array([approach, 0.0])
    corners = [a, b, b - shift, a - shift]
    edges = np.min([segment_distance_2d(xy, corners[k], corners[(k + 1) % 4]) for k in range(4)], axis=0)
    # inside the convex quadrilateral: on the same side of every edge
    signs = []
    for k in range(4):
        p, q = corners[k], corners[(k + 1) % 4]
        signs.append((q[0] - p[0]) * (xy[:, 1] - p[1]) - (q[1] - p[1]) * (xy[:, 0] - p[0]))
    signs = np.array(signs)
    inside = np.all(signs >= 0, axis=0) | np.all(signs <= 0, axis=0)
    return np.where(inside, 0.0, edges)


def shelf_clutter(pick: np.ndarray, place: np.ndarray, table, count: int = 20, corridor: float = 0.12,
                  approach: float = 0.3, seed: int = 0, tries: int = 4000) -> list:
    """Up to ``count`` boxes and cylinders standing on ``table`` (a :class:`dbnimit.task_scene.Table`) clear of the
    work region between ``pick`` and ``place`` (module docstring); the draw depends on ``seed`` and the two points,
    so each context gets its own clutter, the same every run."""
    from scipy.spatial.transform import Rotation

    from dbnimit.scene import Box, Cylinder

    pick, place = np.asarray(pick, float), np.asarray(place, float)
    key = [int(seed)] + [int(v) % (1 << 31) for v in np.round(np.r_[pick, place] * 1e4).astype(np.int64)]
    rng = np.random.default_rng(key)
    cx, cy = float(table.center[0]), float(table.center[1])
    sx, sy = float(table.size[0]), float(table.size[1])
    top = float(table.top)
    a, b = pick[:2], place[:2]
    kept, footprints = [], []  # footprints: (xy, radius) of the kept items
    for _ in range(tries):
        if len(kept) >= count:
            break
        height = rng.uniform(0.06, 0.20)
        is_box = rng.random() < 0.5
        if is_box:
            half = np.array([rng.uniform(0.015, 0.04), rng.uniform(0.015, 0.04), 0.5 * height])
            radius = float(np.hypot(half[0], half[1]))
        else:
            radius = float(rng.uniform(0.015, 0.035))
        xy = np.array([rng.uniform(cx - 0.5 * sx + radius + 0.01, cx + 0.5 * sx - radius - 0.01),
                       rng.uniform(cy - 0.5 * sy + radius + 0.01, cy + 0.5 * sy - radius - 0.01)])
        if _work_distance(xy[None], a, b, approach)[0] < corridor + radius:
            continue
        if any(np.linalg.norm(xy - p) < radius + q + 0.01 for p, q in footprints):
            continue
        center = [float(xy[0]), float(xy[1]), top + 0.5 * height]
        if is_box:
            yaw = rng.uniform(0, np.pi)
            kept.append(Box(center=center, half_extents=half, orientation=Rotation.from_euler("z", yaw).as_quat()))
        else:
            kept.append(Cylinder(center=center, radius=radius, half_length=0.5 * height))
        footprints.append((xy, radius))
    return kept
