"""``covers``: the tool's footprint (the task's ``tool.footprint``, a sponge) swept at least ``fraction`` of a
surface's x-y rectangle (its frame's origin to its size), rasterised in ``cell`` m cells, counting where the
tool point is within ``contact`` m of the surface's plane. With a forbidden region in the context (a
variant's ``forbidden``) at most ``forbidden_max`` of the region is swept and the fraction is counted over
the rest less a band of half the footprint around the region (wiping there would wipe the region)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError, where
from ._common import Verdict, body_name, number, params

NAME = "covers"
DESCRIPTION = "the tool's footprint swept at least a fraction of a surface (and little of a forbidden region on it)"


def parse(source, value, key, names, bodies) -> dict:
    p = params(source, value, key, ("surface", "fraction", "contact", "cell", "forbidden_max"), ("surface",))
    body_name(source, p["surface"], f"{key}.surface", bodies)
    p["fraction"] = number(source, p.get("fraction", 0.9), f"{key}.fraction", 0.0, 1.0)
    p["contact"] = number(source, p.get("contact", 0.02), f"{key}.contact", 0.0, 1.0)
    p["cell"] = number(source, p.get("cell", 0.005), f"{key}.cell", 1e-4, 1.0)
    p["forbidden_max"] = number(source, p.get("forbidden_max", 0.05), f"{key}.forbidden_max", 0.0, 1.0)
    return p


def swept_cells(points: np.ndarray, touching: np.ndarray, size: tuple[float, float], footprint: np.ndarray,
                cell: float = 0.005) -> np.ndarray:
    """Boolean raster (ny, nx) of a surface (cells of ``cell`` m) swept by a ``footprint`` (w, h) rectangle
    centred at each touching point (K, 2) in surface coordinates; consecutive touching samples are joined
    by straight strokes."""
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
    half = np.asarray(footprint, float) / 2
    xs = (np.arange(nx) + 0.5) * cell
    ys = (np.arange(ny) + 0.5) * cell
    for x, y in pts:
        ix = (xs >= x - half[0]) & (xs <= x + half[0])
        iy = (ys >= y - half[1]) & (ys <= y + half[1])
        if ix.any() and iy.any():
            grid[np.ix_(iy, ix)] = True
    return grid


def surface_sweep(context, p: dict, points: np.ndarray, footprint, keep: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The raster of ``p``'s surface (:func:`swept_cells`) a tool's ``footprint`` sweeps from its points (K, 3) that
    are within ``p["contact"]`` of the surface's plane (and, with ``keep`` (K,) bool, only those), and which points
    touch (K,)."""
    surface = p["surface"]
    R = Rotation.from_quat(context.orientation(surface))
    local = R.inv().apply(np.asarray(points, float) - context.position(surface))
    touching = np.abs(local[:, 2]) <= p["contact"]
    size = tuple(float(v) for v in context.size(surface)[:2])
    counted = touching if keep is None else touching & keep
    return swept_cells(local[:, :2], counted, size, np.asarray(footprint, float), p["cell"]), touching


def measure(ex, p) -> Verdict:
    c = ex.context
    footprint = c.spec.tool.footprint if c.spec.tool is not None else None
    if footprint is None:
        raise ConfigError(f"{where(c.spec.source, 'tool.footprint')}: expected the tool's footprint [w, h] (m) "
                          f"for the covers predicate")
    surface, cell = p["surface"], p["cell"]
    grid, touching = surface_sweep(c, p, ex.tip[:, :3, 3], footprint)
    ny, nx = grid.shape
    xs, ys = (np.arange(nx) + 0.5) * cell, (np.arange(ny) + 0.5) * cell
    in_region = np.zeros_like(grid)
    free = np.ones_like(grid)
    if c.forbidden is not None and c.forbidden[0] == surface:
        x0, y0, x1, y1 = c.forbidden[1]
        in_region = ((ys[:, None] >= y0) & (ys[:, None] <= y1)) & ((xs[None, :] >= x0) & (xs[None, :] <= x1))
        hx, hy = np.asarray(footprint, float) / 2
        near = ((ys[:, None] >= y0 - hy) & (ys[:, None] <= y1 + hy)) & ((xs[None, :] >= x0 - hx) & (xs[None, :] <= x1 + hx))
        free = ~near
    coverage = float(grid[free].mean()) if free.any() else 0.0
    wiped = float(grid[in_region].mean()) if in_region.any() else None
    m = {"coverage": coverage, "forbidden_wiped": wiped, "touching_fraction": float(touching.mean()),
         "surface_size_m": [float(v) for v in c.size(surface)[:2]]}
    failed = []
    if wiped is not None and wiped > p["forbidden_max"]:
        failed.append("forbidden region wiped")
    if coverage < p["fraction"]:
        failed.append(f"coverage < {p['fraction']:.0%}")
    return Verdict(not failed, m, failed)
