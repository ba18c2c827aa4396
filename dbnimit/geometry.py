"""Signed distance of points to obstacles (spheres, oriented boxes, cylinders, capsules), vectorised, with a broad phase.

The one implementation behind the obstacle factors (``dbnimit.factors.obstacle``, the hinge of
GPMP2 on the robot spheres' signed distance), the collision judge and the baselines
(``dbnimit.baselines.geometry``: the potential field of thesis §5.4.2 and A*'s sphere-model collision
check, §5.4.3). Works in any dimension D (2-D point mode, 3-D arms). The per-shape formulas (distance,
gradient, Hessian) are in :mod:`dbnimit.shapes`.

An obstacle is read by attribute: ``kind`` ("sphere" | "box" | "cylinder" | "capsule" | "convex"; without it,
a sphere when it has a radius, else a box), ``center``, ``radius`` (sphere, cylinder, capsule),
``half_extents`` (box), ``half_length`` (cylinder, capsule: half the axis length), ``vertices`` (convex: a
piece of a mesh, world coordinates; its centre the vertices' mean), and either a rotation
matrix ``R`` (``dbnimit.inference.problem.ObstacleData``) or an ``orientation`` (xyzw quaternion in 3-D, an
angle in 2-D, as ``dbnimit.Box``). The gradient ∇sd is the unit outward direction (at a sphere's exact centre
+z, +y in 2-D). The closest surface point of a point p is p − sd(p)·∇sd(p).

Broad phase (:func:`near_pairs`): each obstacle is bounded by a sphere about its centre, and a (point,
obstacle) pair can be closer than w only if the point is within w of that sphere. A uniform grid over the
obstacles (:class:`ObstacleGrid`) lists per cell the obstacles whose grown bounding sphere reaches into it;
each point looks up its own cell, the bounding-sphere test prunes those, and only the pairs left get exact
distances, one vectorised pass per shape kind. The cost grows with the obstacles *near* the points, not with
all of them. A support (a box objects stand on, the table: ``support`` set) is tested by its top face instead, the
points less than w above it: its bounding sphere holds the whole arm. :func:`distances` with ``within`` returns exact
distances below w and w itself (a lower bound) elsewhere.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, Callable, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from .shapes import KINDS, bounding_radius, box_sd, capsule_sd, convex_planes_and_triangles, convex_sd, cylinder_sd, sphere_sd

__all__ = ["ObstacleArrays", "sphere_distance", "box_distance", "signed_distance", "distances", "obstacle_kind",
           "rotation_of", "near_pairs", "pair_distances", "arrays_of", "support_half_width", "ObstacleGrid", "box_points"]


def obstacle_kind(obstacle: Any) -> str:
    """The shape's kind: an explicit ``kind`` attribute, else sphere when it has a radius, else box."""
    kind = getattr(obstacle, "kind", None)
    if kind is not None:
        return str(kind)
    return "sphere" if getattr(obstacle, "radius", None) is not None else "box"


def rotation_of(obstacle: Any, dim: int) -> np.ndarray:
    """World-from-shape rotation (D, D): ``R`` if the obstacle has one, else from its ``orientation``."""
    R = getattr(obstacle, "R", None)
    if R is not None:
        return np.asarray(R, dtype=float)
    o = getattr(obstacle, "orientation", None)
    if o is None:
        return np.eye(dim)
    if dim == 2:
        a = float(np.asarray(o, dtype=float).reshape(-1)[0])
        return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return Rotation.from_quat(np.asarray(o, dtype=float)).as_matrix()


def sphere_distance(points: np.ndarray, center: np.ndarray, radius: float,
                    gradient: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """Signed distance (...,) of ``points`` (..., D) to a sphere and, if asked, its gradient (..., D)."""
    points = np.asarray(points, dtype=float)
    flat = points.reshape(-1, points.shape[-1])
    sd, grad, _ = sphere_sd(flat, np.asarray(center, float), np.full(len(flat), float(radius)), gradient)
    return sd.reshape(points.shape[:-1]), None if grad is None else grad.reshape(points.shape)


def box_distance(points: np.ndarray, center: np.ndarray, half_extents: np.ndarray, R: np.ndarray,
                 gradient: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """Signed distance (...,) of ``points`` (..., D) to an oriented box (negative inside: minus the
    depth below the nearest face) and, if asked, its gradient (..., D) (outward face normal inside)."""
    points = np.asarray(points, dtype=float)
    flat = points.reshape(-1, points.shape[-1])
    P, D = flat.shape
    sd, grad, _ = box_sd(flat, np.asarray(center, float), np.broadcast_to(np.asarray(R, float), (P, D, D)),
                         np.asarray(half_extents, float), gradient)
    return sd.reshape(points.shape[:-1]), None if grad is None else grad.reshape(points.shape)


class ObstacleArrays:
    """Obstacles as arrays, prepared once: per obstacle its kind, centre (O, D), rotation (O, D, D), sizes
    (radius, half extents, half length) and bounding radius, for :func:`distances` over many queries."""

    def __init__(self, obstacles: Sequence[Any]) -> None:
        self.obstacles = list(obstacles)
        O = len(self.obstacles)
        D = len(np.asarray(self.obstacles[0].center).reshape(-1)) if O else 3
        self.dim = D
        self.kinds = [obstacle_kind(o) for o in self.obstacles]
        unknown = [k for k in self.kinds if k not in KINDS]
        if unknown:
            raise ValueError(f"obstacle kind {unknown[0]!r}; expected one of {', '.join(KINDS)}")
        self.kind_codes = np.array([KINDS.index(k) for k in self.kinds], dtype=np.intp)
        self.centers = np.array([np.asarray(o.center, float).reshape(-1) for o in self.obstacles]).reshape(O, D)
        self.rotations = np.array([rotation_of(o, D) if k != "sphere" else np.eye(D)
                                   for o, k in zip(self.obstacles, self.kinds)]).reshape(O, D, D)
        self.radii = np.array([float(getattr(o, "radius", 0.0) or 0.0) if k != "box" else 0.0
                               for o, k in zip(self.obstacles, self.kinds)])
        self.half_extents = np.array([np.asarray(o.half_extents, float) if k == "box" else np.zeros(D)
                                      for o, k in zip(self.obstacles, self.kinds)]).reshape(O, D)
        self.half_lengths = np.array([float(getattr(o, "half_length", 0.0) or 0.0) if k in ("cylinder", "capsule")
                                      else 0.0 for o, k in zip(self.obstacles, self.kinds)])
        self.bounds = np.array([bounding_radius(k, r, h, l) if k != "convex" else 0.0 for k, r, h, l in
                                zip(self.kinds, self.radii, self.half_extents, self.half_lengths)])
        # convex pieces: facet planes and boundary triangles, padded to the most any piece has (repeating its first)
        convex = [j for j, k in enumerate(self.kinds) if k == "convex"]
        self.convex_row = np.full(O, -1, dtype=np.intp)
        if convex:
            pieces = [convex_planes_and_triangles(np.asarray(self.obstacles[j].vertices, float)) for j in convex]
            F, T = max(len(pl) for pl, _ in pieces), max(len(tr) for _, tr in pieces)
            self.convex_planes = np.array([np.concatenate([pl, np.repeat(pl[:1], F - len(pl), 0)]) for pl, _ in pieces])
            self.convex_triangles = np.array([np.concatenate([tr, np.repeat(tr[:1], T - len(tr), 0)]) for _, tr in pieces])
            for row, j in enumerate(convex):
                self.convex_row[j] = row
                verts = np.asarray(self.obstacles[j].vertices, float)
                self.bounds[j] = float(np.max(np.linalg.norm(verts - self.centers[j], axis=1)))
        self.only_spheres = all(k == "sphere" for k in self.kinds)
        # supports (boxes objects stand on: the table): the broad phase tests their top face, not their bounding
        # sphere, which holds the whole arm (height above the top face = points @ up − level, a lower bound)
        self.supports = np.array([j for j, (o, k) in enumerate(zip(self.obstacles, self.kinds))
                                  if k == "box" and getattr(o, "support", False)], dtype=np.intp)
        self.support_up = self.rotations[self.supports][:, :, -1].reshape(len(self.supports), D)
        self.support_level = (np.einsum("od,od->o", self.centers[self.supports], self.support_up)
                              + self.half_extents[self.supports][:, -1])
        self.centers_T2 = -2.0 * self.centers.T
        self.center_sq = np.sum(self.centers ** 2, axis=1)
        self._by_kind = [(code, np.flatnonzero(self.kind_codes == code)) for code in range(len(KINDS))]
        self._by_kind = [(code, idx) for code, idx in self._by_kind if len(idx)]

    def __len__(self) -> int:
        return len(self.obstacles)


_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 16


def arrays_of(obstacles: Sequence[Any] | ObstacleArrays) -> ObstacleArrays:
    """:class:`ObstacleArrays` of ``obstacles``, reused while the same obstacle objects are asked for again (the
    judge and the solvers ask for the same problem's obstacles many times; the cache holds the objects, so their
    ids stay theirs)."""
    if isinstance(obstacles, ObstacleArrays):
        return obstacles
    obstacles = list(obstacles)
    key = tuple(id(o) for o in obstacles)
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit[1]
    arrays = ObstacleArrays(obstacles)
    _CACHE[key] = (obstacles, arrays)
    if len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return arrays


def pair_distances(arrays: ObstacleArrays, points: np.ndarray, obs: np.ndarray, gradient: bool = True,
                   hessian: bool = False) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Exact signed distance (P,) of ``points[i]`` (P, D) to obstacle ``obs[i]``, with gradients (P, D) and
    Hessians (P, D, D) if asked: one vectorised pass per shape kind."""
    points = np.asarray(points, dtype=float)
    obs = np.asarray(obs, dtype=np.intp)
    P, D = points.shape
    sd = np.empty(P)
    grad = np.empty((P, D)) if gradient else None
    hess = np.empty((P, D, D)) if gradient and hessian else None
    if not P:
        return sd, grad, hess
    codes = arrays.kind_codes[obs]
    for code, _ in arrays._by_kind:
        sel = np.flatnonzero(codes == code) if len(arrays._by_kind) > 1 else slice(None)
        o = obs[sel]
        if not len(o):
            continue
        p, c = points[sel], arrays.centers[o]
        if code == 0:
            out = sphere_sd(p, c, arrays.radii[o], gradient, hessian)
        elif code == 1:
            out = box_sd(p, c, arrays.rotations[o], arrays.half_extents[o], gradient, hessian)
        elif code == 2:
            out = cylinder_sd(p, c, arrays.rotations[o], arrays.radii[o], arrays.half_lengths[o], gradient, hessian)
        elif code == 3:
            out = capsule_sd(p, c, arrays.rotations[o], arrays.radii[o], arrays.half_lengths[o], gradient, hessian)
        else:
            row = arrays.convex_row[o]
            out = convex_sd(p, arrays.convex_planes[row], arrays.convex_triangles[row], gradient, hessian)
        sd[sel] = out[0]
        if gradient:
            grad[sel] = out[1]
            if hessian:
                hess[sel] = out[2]
    return sd, grad, hess


def _center_distances_sq(arrays: ObstacleArrays, flat: np.ndarray) -> np.ndarray:
    """|p − c_o|² (N, O) of points (N, D) to every obstacle centre, by one matrix product."""
    sq = flat @ arrays.centers_T2
    sq += np.einsum("ij,ij->i", flat, flat)[:, None]
    sq += arrays.center_sq
    return sq


class ObstacleGrid:
    """A uniform grid over the obstacles: cell → the obstacles whose bounding sphere, grown by ``inflation``, reaches
    into the cell (compressed rows: ``owners[starts[c] : starts[c] + counts[c]]``). A point looks up its one cell,
    so the broad phase costs O(points × obstacles per cell), not O(points × obstacles). Cells are a fourth of the
    median grown bounding radius wide (at most 200 000 of them)."""

    MAX_CELLS = 200_000
    #: cell width ÷ the median grown bounding radius (cells within the grown spheres only: a fourth lists about 1.8×
    #: the sphere's volume, a half 2.9×)
    CELL = 0.25

    def __init__(self, arrays: ObstacleArrays, inflation: float, members: np.ndarray | None = None) -> None:
        members = np.arange(len(arrays)) if members is None else np.asarray(members, dtype=np.intp)
        reach = arrays.bounds[members] + inflation
        lo = arrays.centers[members] - reach[:, None]
        hi = arrays.centers[members] + reach[:, None]
        self.origin = lo.min(axis=0)
        extent = hi.max(axis=0) - self.origin
        h = max(self.CELL * float(np.median(reach)), 1e-3)
        dims = np.maximum(1, np.ceil(extent / h)).astype(int)
        while np.prod(dims) > self.MAX_CELLS:
            h *= 1.5
            dims = np.maximum(1, np.ceil(extent / h)).astype(int)
        self.h, self.dims = h, dims
        first = np.clip(np.floor((lo - self.origin) / h).astype(int), 0, dims - 1)
        last = np.clip(np.floor((hi - self.origin) / h).astype(int), 0, dims - 1)
        cells, owners = [], []
        for row, o in enumerate(members):
            axes = np.meshgrid(*[np.arange(a, b + 1) for a, b in zip(first[row], last[row])], indexing="ij")
            index = np.stack([a.ravel() for a in axes], axis=1)
            # only the cells the grown bounding sphere reaches (not its bounding box's corners: 2-3x the candidates)
            corner = self.origin + index * h
            gap = np.maximum(np.maximum(corner - arrays.centers[o], arrays.centers[o] - (corner + h)), 0.0)
            near = np.einsum("cd,cd->c", gap, gap) <= (reach[row] * (1.0 + 1e-9) + 1e-9) ** 2
            ids = np.ravel_multi_index(tuple(index[near].T), dims)
            cells.append(ids)
            owners.append(np.full(len(ids), o))
        cells, owners = np.concatenate(cells), np.concatenate(owners)
        self.counts = np.bincount(cells, minlength=int(np.prod(dims)))
        self.starts = np.cumsum(self.counts) - self.counts
        self.owners = owners[np.argsort(cells, kind="stable")]  # cell-major: cell c's at starts[c] …

    def candidates(self, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(point index, obstacle) of every obstacle listed in each point's cell (points outside the grid: none)."""
        # one coordinate column at a time: numpy's inner loops then run over the points, not over the D = 2 or 3
        # coordinates of each (broadcasting (P, 3) − (3,) and np.all(axis=1) cost 3–10× as much)
        inv = 1.0 / self.h
        ok, cell = None, None
        for a in range(flat.shape[1]):
            column = np.floor((flat[:, a] - self.origin[a]) * inv).astype(np.intp)
            inside_a = (column >= 0) & (column < self.dims[a])
            if cell is None:
                ok, cell = inside_a, column
            else:
                ok &= inside_a
                cell *= self.dims[a]
                cell += column
        inside = np.flatnonzero(ok)
        cell = cell[inside]   # row-major, as np.ravel_multi_index
        count = self.counts[cell]
        busy = count > 0
        inside, cell, count = inside[busy], cell[busy], count[busy]
        which = np.repeat(np.arange(len(inside)), count)
        offset = np.arange(len(which)) - np.repeat(np.cumsum(count) - count, count)
        return inside[which], self.owners[self.starts[cell][which] + offset]


def _grid(arrays: ObstacleArrays, inflation: float) -> ObstacleGrid:
    """The arrays' grid over the obstacles that are not supports, for this inflation (cached on the arrays, a few
    inflations at most)."""
    grids = arrays.__dict__.setdefault("_grids", {})
    key = round(float(inflation), 6)
    grid = grids.get(key)
    if grid is None:
        if len(grids) > 8:
            grids.clear()
        grid = grids[key] = ObstacleGrid(arrays, key + 1e-6, np.setdiff1d(np.arange(len(arrays)), arrays.supports))
    return grid


def _support_pairs(arrays: ObstacleArrays, flat: np.ndarray, w: np.ndarray, rows: np.ndarray | None = None
                   ) -> list[tuple[int, np.ndarray]]:
    """Per support (row of ``arrays.supports``, or those of ``rows``) the points whose height above its top face is
    below ``w``: one product per point."""
    rows = range(len(arrays.supports)) if rows is None else rows
    out = []
    for row in rows:
        j = arrays.supports[row]
        height = flat @ arrays.support_up[row] - arrays.support_level[row]
        out.append((int(j), np.flatnonzero((height < w) & (w + arrays.bounds[j] > 0))))
    return out


#: Up to this many obstacles besides the supports (each tested by its top face) :func:`near_pairs` tests every
#: (point, obstacle) pair directly (a scene with one or two spheres: 2–3× faster than the grid's cell lookups, measured
#: on 50 000 sphere centres); beyond, the grid.
DIRECT_OBSTACLES = 2


def _squared_distances(flat: np.ndarray, center: np.ndarray) -> np.ndarray:
    """|p − c|² (P,) of points (P, D) to one centre, a coordinate column at a time (a (P, 3) − (3,) broadcast and
    its row-wise sum run numpy's inner loops over 3 coordinates per point: 3× the time)."""
    out = None
    for a in range(flat.shape[1]):
        d = flat[:, a] - center[a]
        d *= d
        out = d if out is None else out + d
    return out


def _all_pairs_within(arrays: ObstacleArrays, flat: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bounding-sphere test of :func:`near_pairs` on every (point, obstacle) pair (a support's top-face test),
    point-major."""
    found, owners = [], []
    supports = {int(j): row for row, j in enumerate(arrays.supports)}
    for o in range(len(arrays)):
        if o in supports:
            (_, hit), = _support_pairs(arrays, flat, w, [supports[o]])
            found.append(hit)
            owners.append(np.full(len(hit), o, dtype=np.intp))
            continue
        reach = w + arrays.bounds[o]
        grown = np.maximum(reach, 0.0)
        hit = np.flatnonzero((_squared_distances(flat, arrays.centers[o]) < grown * grown * (1.0 + 1e-9) + 1e-12)
                             & (reach > 0))
        found.append(hit)
        owners.append(np.full(len(hit), o, dtype=np.intp))
    i, o = np.concatenate(found), np.concatenate(owners)
    if len(arrays) > 1:
        order = np.argsort(i, kind="stable")
        i, o = i[order], o[order]
    return i, o


def near_pairs(arrays: ObstacleArrays, points: np.ndarray, within: Any) -> tuple[np.ndarray, np.ndarray]:
    """Broad phase: the (point, obstacle) pairs (flat point index (P,), obstacle (P,)) whose bounding sphere
    comes within ``within`` (a number, or one per point, broadcast to ``points.shape[:-1]``) of the point; every
    pair with signed distance < within is among them (a superset: the exact test is the caller's), point-major and
    by obstacle within a point. Candidates come from the :class:`ObstacleGrid` cell of each point, then the
    bounding-sphere test; a support's pairs from its top face (the points less than ``within`` above it)."""
    points = np.asarray(points, dtype=float)
    flat = points.reshape(-1, points.shape[-1])
    if not len(arrays) or not len(flat):
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    w = np.broadcast_to(np.asarray(within, dtype=float), points.shape[:-1]).reshape(-1)
    top = float(w.max())
    if top + float(arrays.bounds.max()) <= 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    if len(arrays) - len(arrays.supports) <= DIRECT_OBSTACLES:   # one pass per obstacle beats the grid's lookups
        i, o = _all_pairs_within(arrays, flat, w)
        return i, o
    i, o = np.zeros(0, np.intp), np.zeros(0, np.intp)
    if len(arrays.supports) < len(arrays):
        i, o = _grid(arrays, max(top, 0.0)).candidates(flat)
        reach = np.maximum(w[i] + arrays.bounds[o], 0.0)
        diff = flat[i] - arrays.centers[o]
        keep = np.einsum("pd,pd->p", diff, diff) < reach * reach * (1.0 + 1e-9) + 1e-12
        keep &= w[i] + arrays.bounds[o] > 0
        i, o = i[keep], o[keep]
    if len(arrays.supports):
        found = _support_pairs(arrays, flat, w)
        i = np.concatenate([i] + [hit for _, hit in found])
        o = np.concatenate([o] + [np.full(len(hit), j, dtype=np.intp) for j, hit in found])
        order = np.lexsort((o, i))
        i, o = i[order], o[order]
    return i, o


def distances(obstacles: Sequence[Any] | ObstacleArrays, points: np.ndarray, within: Any = None
              ) -> tuple[np.ndarray, Callable[[np.ndarray], np.ndarray]]:
    """Signed distances (..., O) of ``points`` (..., D) to every obstacle (a list or :class:`ObstacleArrays`),
    and ``gradient(mask) -> (P, O, D)``: ∇sd at the points selected by a boolean ``mask`` (...,) only.

    ``within`` (a number or one per point, broadcast to ``points.shape[:-1]``): distances are exact where they
    are below it and elsewhere ``within`` itself, a lower bound of the true distance there (the broad phase,
    :func:`near_pairs`: only the near pairs are computed); None: exact everywhere.
    """
    arr = arrays_of(obstacles)
    points = np.asarray(points, dtype=float)
    O, D = len(arr), points.shape[-1]
    lead = points.shape[:-1]
    flat = points.reshape(-1, D)
    if within is None:
        if O:
            sd = np.sqrt(np.maximum(_center_distances_sq(arr, flat), 0.0)) - arr.bounds  # exact for spheres
        else:
            sd = np.empty((len(flat), 0))
        if not arr.only_spheres and len(flat):
            others = np.flatnonzero(arr.kind_codes != 0)
            i, o = np.repeat(np.arange(len(flat)), len(others)), np.tile(others, len(flat))
            sd[i, o] = pair_distances(arr, flat[i], o, gradient=False)[0]
    else:
        w = np.broadcast_to(np.asarray(within, dtype=float), lead).reshape(-1)
        sd = np.repeat(w[:, None], O, axis=1)
        i, o = near_pairs(arr, points, within)
        exact = pair_distances(arr, flat[i], o, gradient=False)[0]
        sd[i, o] = np.minimum(exact, w[i])
    sd = sd.reshape(lead + (O,))

    def gradient(mask: np.ndarray) -> np.ndarray:
        selected = points[mask]  # (P, D)
        P = len(selected)
        i, o = np.repeat(np.arange(P), O), np.tile(np.arange(O), P)
        return pair_distances(arr, selected[i], o)[1].reshape(P, O, D)

    return sd, gradient


def signed_distance(obstacle: Any, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (...,) of ``points`` (..., D) to one obstacle and its gradient (..., D)."""
    points = np.asarray(points, dtype=float)
    flat = points.reshape(-1, points.shape[-1])
    sd, grad, _ = pair_distances(ObstacleArrays([obstacle]), flat, np.zeros(len(flat), np.intp))
    return sd.reshape(points.shape[:-1]), grad.reshape(points.shape)


def support_half_width(obstacle: Any, direction: np.ndarray) -> float:
    """How far the obstacle reaches from its centre along the unit ``direction`` (its support function)."""
    arr = ObstacleArrays([obstacle])
    u = np.asarray(direction, dtype=float)
    kind, R = arr.kinds[0], arr.rotations[0]
    if kind == "sphere":
        return float(arr.radii[0])
    if kind == "box":
        return float(np.abs(R.T @ u) @ arr.half_extents[0])
    if kind == "convex":
        return float(np.max((np.asarray(obstacle.vertices, float) - arr.centers[0]) @ u))
    along = abs(float(R[:, -1] @ u))
    if kind == "capsule":
        return float(arr.radii[0] + arr.half_lengths[0] * along)
    return float(arr.radii[0] * np.sqrt(max(0.0, 1.0 - along * along)) + arr.half_lengths[0] * along)


def box_points(half_extents: np.ndarray, per_edge: int = 5, surface: bool = False) -> np.ndarray:
    """A grid of ``per_edge`` points per axis over a box of ``half_extents`` (its own frame, centred), all of them or
    only those on its surface: samples for a box's clearance to obstacles (a carried object, a place to keep free)."""
    g = np.linspace(-1.0, 1.0, int(per_edge))
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    if surface:
        grid = grid[np.any(np.abs(grid) == 1.0, axis=1)]
    return grid * np.asarray(half_extents, float)
