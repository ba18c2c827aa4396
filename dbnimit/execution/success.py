"""Per-task success, measured in the simulator on an :class:`~dbnimit.execution.Execution`.

- pick-and-place (§6.1): the object was grasped, ends within 2 cm (horizontally) of the target,
  rests on the table (its bottom within 1 cm of the table top) and the robot touched no obstacle;
- pouring (§6.2): the bottle was grasped, at some moment tilts ≥ 70° with its mouth within 5 cm
  (horizontally) of the glass's axis and 0–10 cm above its rim, and ends upright (≤ 10°) within
  3 cm of where it started;
- whiteboard (§6.3): the union of the sponge's footprints (a rectangle of SPONGE_SIZE centred at
  the gripper tip, wherever the tip is within 2 cm of the board's plane) covers ≥ 90 % of the
  board, rasterised in 5 mm cells; with a forbidden patch (fig 6.17) at most 5 % of the patch is
  wiped and the 90 % is counted over the rest of the board less a band of half the sponge's size
  around the patch (wiping there would wipe the patch); no obstacle touched.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from .contexts import BOTTLE_HALF, GLASS_HALF, OBJECT_HALF, SPONGE_SIZE, TABLE_TOP

__all__ = ["Outcome", "evaluate", "pick_and_place_success", "pouring_success", "whiteboard_success",
           "swept_cells", "THRESHOLDS"]

THRESHOLDS = {
    "place_error": 0.02,       # m, horizontal distance object - target
    "rest_error": 0.01,        # m, object bottom above the table top
    "pour_tilt_deg": 70.0,     # bottle tilt while pouring
    "pour_radius": 0.05,       # m, mouth from the glass axis
    "pour_height": 0.10,       # m, mouth above the rim (at most)
    "upright_deg": 10.0,       # final tilt
    "return_error": 0.03,      # m, bottle end vs start (horizontal)
    "coverage": 0.90,          # swept fraction of the board
    "patch_wiped": 0.05,       # swept fraction of the forbidden patch (at most)
    "contact": 0.02,           # m, tip to board plane for the sponge to touch
    "cell": 0.005,             # m, raster of the board
}


@dataclass
class Outcome:
    """``success`` and the measured quantities behind it (``metrics``, JSON-serialisable)."""

    success: bool
    metrics: dict[str, Any] = field(default_factory=dict)


def _tilt_deg(quats: np.ndarray) -> np.ndarray:
    """Angle (deg) between each body's z axis and the world vertical."""
    z = Rotation.from_quat(quats).apply([0.0, 0.0, 1.0])
    return np.degrees(np.arccos(np.clip(z[:, 2], -1.0, 1.0)))


def _collision_free(ex) -> bool:
    return not ex.collisions and bool(np.all(ex.obstacle_distance >= 0.0))


def _common(ex) -> dict[str, Any]:
    d = ex.obstacle_distance
    return {"collision_free": _collision_free(ex), "collisions": [list(c) for c in ex.collisions],
            "min_obstacle_distance_m": float(np.min(d)) if d.size and np.isfinite(np.min(d)) else None,
            "grasp_events": ex.events,
            "joint_limit_excess_rad": float(getattr(ex, "limit_excess", 0.0))}


def pick_and_place_success(ex) -> Outcome:
    """Object grasped, ends ≤ 2 cm from the target, resting on the table; no obstacle touched."""
    final = ex.objects["object"][-1]
    target = ex.context.position("target")
    place_error = float(np.linalg.norm(final[:2] - target[:2]))
    rest_error = float(abs(final[2] - OBJECT_HALF[2] - TABLE_TOP))
    m = {"place_error_m": place_error, "rest_error_m": rest_error, "grasped": ex.grasped, **_common(ex)}
    ok = ex.grasped and place_error <= THRESHOLDS["place_error"] and rest_error <= THRESHOLDS["rest_error"]
    return Outcome(bool(ok and m["collision_free"]), m)


def pouring_success(ex) -> Outcome:
    """Bottle tilted ≥ 70° with its mouth above the glass, then back upright near its start."""
    bottle = ex.objects["bottle"]
    R = Rotation.from_quat(bottle[:, 3:])
    tilt = _tilt_deg(bottle[:, 3:])
    mouth = bottle[:, :3] + R.apply([0.0, 0.0, BOTTLE_HALF[2]])
    rim = ex.context.position("glass") + np.array([0.0, 0.0, GLASS_HALF[2]])
    radial = np.linalg.norm(mouth[:, :2] - rim[:2], axis=1)
    height = mouth[:, 2] - rim[2]
    pouring = (tilt >= THRESHOLDS["pour_tilt_deg"]) & (radial <= THRESHOLDS["pour_radius"]) & \
              (height >= 0.0) & (height <= THRESHOLDS["pour_height"])
    start = ex.context.position("bottle")
    return_error = float(np.linalg.norm(bottle[-1, :2] - start[:2]))
    final_tilt = float(tilt[-1])
    over = tilt >= THRESHOLDS["pour_tilt_deg"]
    m = {"max_tilt_deg": float(np.max(tilt)), "pour_seconds": float(np.sum(pouring) * _dt(ex)),
         "mouth_radial_m_at_max_tilt": float(radial[int(np.argmax(tilt))]),
         "mouth_height_m_at_max_tilt": float(height[int(np.argmax(tilt))]),
         "min_mouth_radial_m_while_tilted": float(np.min(radial[over])) if over.any() else None,
         "final_tilt_deg": final_tilt, "return_error_m": return_error, "grasped": ex.grasped, **_common(ex)}
    ok = ex.grasped and pouring.any() and final_tilt <= THRESHOLDS["upright_deg"] and \
        return_error <= THRESHOLDS["return_error"]
    return Outcome(bool(ok and m["collision_free"]), m)


def _dt(ex) -> float:
    return float(np.median(np.diff(ex.t))) if len(ex.t) > 1 else 0.0


def swept_cells(points: np.ndarray, touching: np.ndarray, size: tuple[float, float],
                sponge: np.ndarray = SPONGE_SIZE, cell: float = THRESHOLDS["cell"]) -> np.ndarray:
    """Boolean raster (ny, nx) of the board (cells of ``cell`` m) swept by the sponge footprint
    (``sponge`` (w, h) rectangle centred at each touching point (K, 2) in board coordinates);
    consecutive touching samples are joined by straight strokes."""
    w, h = size
    nx, ny = max(1, int(round(w / cell))), max(1, int(round(h / cell)))
    grid = np.zeros((ny, nx), bool)
    dense = []
    for k in range(len(points)):
        if not touching[k]:
            continue
        if k > 0 and touching[k - 1]:
            steps = max(1, int(np.ceil(np.linalg.norm(points[k] - points[k - 1]) / cell)))
            s = np.linspace(0.0, 1.0, steps + 1)[1:, None]
            dense.append(points[k - 1] + s * (points[k] - points[k - 1]))
        else:
            dense.append(points[k][None])
    if not dense:
        return grid
    pts = np.concatenate(dense)
    half = np.asarray(sponge, float) / 2
    xs = (np.arange(nx) + 0.5) * cell
    ys = (np.arange(ny) + 0.5) * cell
    for x, y in pts:
        ix = (xs >= x - half[0]) & (xs <= x + half[0])
        iy = (ys >= y - half[1]) & (ys <= y + half[1])
        if ix.any() and iy.any():
            grid[np.ix_(iy, ix)] = True
    return grid


def whiteboard_success(ex) -> Outcome:
    """≥ 90 % of the board (outside a forbidden patch) swept by the sponge; ≤ 5 % of the patch."""
    c = ex.context
    origin, R = c.position("board"), Rotation.from_quat(c.orientation("board"))
    local = R.inv().apply(ex.tip[:, :3, 3] - origin)
    touching = np.abs(local[:, 2]) <= THRESHOLDS["contact"]
    grid = swept_cells(local[:, :2], touching, c.board_size)
    cell = THRESHOLDS["cell"]
    ny, nx = grid.shape
    xs, ys = (np.arange(nx) + 0.5) * cell, (np.arange(ny) + 0.5) * cell
    in_patch = np.zeros_like(grid)
    free = np.ones_like(grid)
    if c.patch is not None:
        x0, y0, x1, y1 = c.patch
        in_patch = ((ys[:, None] >= y0) & (ys[:, None] <= y1)) & ((xs[None, :] >= x0) & (xs[None, :] <= x1))
        # a sponge touching the board outside the patch still overlaps it within half its size: that
        # band cannot be wiped without wiping the patch, so coverage counts the rest
        hx, hy = SPONGE_SIZE / 2
        near = ((ys[:, None] >= y0 - hy) & (ys[:, None] <= y1 + hy)) & ((xs[None, :] >= x0 - hx) & (xs[None, :] <= x1 + hx))
        free = ~near
    coverage = float(grid[free].mean()) if free.any() else 0.0
    patch_wiped = float(grid[in_patch].mean()) if in_patch.any() else None
    m = {"coverage": coverage, "patch_wiped": patch_wiped, "touching_fraction": float(touching.mean()),
         "board_size_m": list(c.board_size), **_common(ex)}
    ok = coverage >= THRESHOLDS["coverage"] and (patch_wiped is None or patch_wiped <= THRESHOLDS["patch_wiped"])
    return Outcome(bool(ok and m["collision_free"]), m)


_BY_TASK = {"pick_and_place": pick_and_place_success, "pouring": pouring_success, "whiteboard": whiteboard_success}


def evaluate(ex) -> Outcome:
    """The success of an execution by its task's metric."""
    if ex.task not in _BY_TASK:
        raise ConfigError(f"evaluate: task: expected one of {', '.join(_BY_TASK)}, got {ex.task!r}")
    return _BY_TASK[ex.task](ex)
