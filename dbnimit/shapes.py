"""Exact signed distance of points to sphere, box, cylinder, capsule and convex-polytope obstacles, with gradient and
Hessian (a mesh is given as convex pieces, each its own obstacle).

Every function takes P query points against P obstacles pair by pair (``points`` (P, D), the obstacle's
``center`` (P, D) and world-from-shape rotation ``R`` (P, D, D), its sizes (P, …)), so a caller evaluates the
near (point, obstacle) pairs of a broad phase in one vectorised pass per shape kind, whatever the number of
obstacles. Works in any dimension D (2-D point mode: a cylinder is a rectangle, a capsule a stadium).

The distance is negative inside (minus the depth below the nearest surface). The gradient ∇sd is the unit
outward direction; the Hessian ∇²sd (D, D) is the curvature the obstacle factor adds to the Gauss–Newton
model (:func:`dbnimit.factors.obstacle.hessian_curvature`). Outside a convex shape with closest point π(p),
∇²sd = (I − n nᵀ − Dπ)/d_f with d_f the distance to the closest *feature*: a point (a sphere's centre, a
box corner) gives (I − n nᵀ)/|p − c|, a line (a capsule's axis, a box edge) additionally removes the line's
direction, a flat face gives 0, and a cylinder's rim circle of radius r subtracts (r/ρ)·P_t (P_t: the
tangential directions of the circle, ρ the distance from the axis). The shapes' axes: a cylinder or capsule
lies along its local last axis (z in 3-D, y in 2-D), R[:, -1] in the world; a cylinder spans ± ``half_length``
along it, a capsule's segment spans ± ``half_length`` and its caps add ``radius``. Where the direction is not
defined (a point at a sphere's centre or on a capsule's segment) the gradient is a fixed unit vector (+z, or
the shape's local x for axial shapes), so such a point is still pushed out.
"""

from __future__ import annotations

import numpy as np

__all__ = ["KINDS", "sphere_sd", "box_sd", "cylinder_sd", "capsule_sd", "convex_sd", "bounding_radius",
           "convex_planes_and_triangles"]

KINDS = ("sphere", "box", "cylinder", "capsule", "convex")
"""The obstacle shapes, by the ``kind`` name the scene classes and ``ObstacleData`` carry."""

_TINY = 1e-12

Result = tuple[np.ndarray, "np.ndarray | None", "np.ndarray | None"]


def _unit(v: np.ndarray, norm: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """v / |v| row-wise, ``fallback`` (P, D) where |v| is ~0."""
    ok = (norm > _TINY)[:, None]
    return np.where(ok, v / np.where(ok, norm[:, None], 1.0), fallback)


def _outer(a: np.ndarray) -> np.ndarray:
    return a[:, :, None] * a[:, None, :]


def _point_hessian(n: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """(I − n nᵀ)/dist (P, D, D), zero where dist is ~0 (the curvature of the distance to a point)."""
    D = n.shape[1]
    scale = np.where(dist > _TINY, 1.0 / np.maximum(dist, _TINY), 0.0)
    return (np.eye(D) - _outer(n)) * scale[:, None, None]


def sphere_sd(points: np.ndarray, center: np.ndarray, radius: np.ndarray, gradient: bool = True,
              hessian: bool = False) -> Result:
    """Signed distance (P,) of each point to its sphere (``radius`` (P,)), gradient (P, D), Hessian (P, D, D)."""
    diff = points - center
    norm = np.sqrt(np.einsum("pd,pd->p", diff, diff))
    sd = norm - radius
    if not gradient:
        return sd, None, None
    fallback = np.zeros_like(diff)
    fallback[:, -1] = 1.0
    n = _unit(diff, norm, fallback)
    return sd, n, _point_hessian(n, norm) if hessian else None


def box_sd(points: np.ndarray, center: np.ndarray, R: np.ndarray, half_extents: np.ndarray, gradient: bool = True,
           hessian: bool = False) -> Result:
    """Signed distance (P,) of each point to its oriented box (``half_extents`` (P, D)), gradient, Hessian.

    Outside, the Hessian in box coordinates is (diag(axes beyond their face) − n nᵀ)/d: zero on a face, an
    edge's line curvature, a corner's point curvature; inside it is zero (the nearest face is flat)."""
    u = np.einsum("pd,pde->pe", points - center, R)  # box coordinates Rᵀ (p − c)
    e = np.abs(u) - half_extents
    outside = np.maximum(e, 0.0)
    out_norm = np.sqrt(np.einsum("pd,pd->p", outside, outside))
    sd = out_norm + np.minimum(e.max(axis=1), 0.0)
    if not gradient:
        return sd, None, None
    sign = np.where(u >= 0, 1.0, -1.0)
    is_out = out_norm > _TINY
    inside_normal = np.zeros_like(u)
    np.put_along_axis(inside_normal, np.argmax(e, axis=1)[:, None], 1.0, axis=1)
    n_local = np.where(is_out[:, None], outside / np.where(is_out, out_norm, 1.0)[:, None], inside_normal) * sign
    grad = np.einsum("pde,pe->pd", R, n_local)
    if not hessian:
        return sd, grad, None
    beyond = (e > 0).astype(float)
    H_local = (beyond[:, :, None] * np.eye(u.shape[1]) - _outer(n_local)) \
        * np.where(is_out, 1.0 / np.where(is_out, out_norm, 1.0), 0.0)[:, None, None]
    return sd, grad, R @ H_local @ np.swapaxes(R, 1, 2)


def _axial(points: np.ndarray, center: np.ndarray, R: np.ndarray):
    """The axis a (P, D), the axial coordinate z (P,), the radial vector w (P, D) ⊥ a and its length ρ (P,)."""
    a = R[:, :, -1]
    diff = points - center
    z = np.einsum("pd,pd->p", diff, a)
    w = diff - z[:, None] * a
    rho = np.sqrt(np.einsum("pd,pd->p", w, w))
    return a, z, w, rho


def capsule_sd(points: np.ndarray, center: np.ndarray, R: np.ndarray, radius: np.ndarray, half_length: np.ndarray,
               gradient: bool = True, hessian: bool = False) -> Result:
    """Signed distance (P,) of each point to its capsule (segment ± ``half_length`` along the axis, ``radius``),
    gradient, Hessian (I − n nᵀ − [beside the segment] a aᵀ)/|p − π| (π the closest point of the segment)."""
    a, z, _, _ = _axial(points, center, R)
    t = np.clip(z, -half_length, half_length)
    diff = points - (center + t[:, None] * a)
    norm = np.sqrt(np.einsum("pd,pd->p", diff, diff))
    sd = norm - radius
    if not gradient:
        return sd, None, None
    n = _unit(diff, norm, R[:, :, 0])
    if not hessian:
        return sd, n, None
    beside = (np.abs(z) < half_length).astype(float)
    H = _point_hessian(n, norm) - _outer(a) * (beside * np.where(norm > _TINY, 1.0 / np.maximum(norm, _TINY), 0.0)
                                               )[:, None, None]
    return sd, n, H


def cylinder_sd(points: np.ndarray, center: np.ndarray, R: np.ndarray, radius: np.ndarray, half_length: np.ndarray,
                gradient: bool = True, hessian: bool = False) -> Result:
    """Signed distance (P,) of each point to its solid cylinder (``radius``, ± ``half_length`` along the axis),
    gradient, Hessian: P_t/ρ beside the mantle (inside or out; P_t = I − a aᵀ − ŵ ŵᵀ), 0 above or below a cap,
    (I − n nᵀ − (r/ρ) P_t)/d beyond the rim (the distance to a circle)."""
    a, z, w, rho = _axial(points, center, R)
    er = rho - radius  # radial excess
    ez = np.abs(z) - half_length  # axial excess
    out_r, out_z = np.maximum(er, 0.0), np.maximum(ez, 0.0)
    out_norm = np.hypot(out_r, out_z)
    sd = out_norm + np.minimum(np.maximum(er, ez), 0.0)
    if not gradient:
        return sd, None, None
    w_hat = _unit(w, rho, R[:, :, 0])
    zsign = np.where(z >= 0, 1.0, -1.0)
    is_out = out_norm > _TINY
    inv_out = np.where(is_out, 1.0 / np.where(is_out, out_norm, 1.0), 0.0)
    radial_in = er >= ez  # inside: the mantle is the nearest surface
    c_r = np.where(is_out, out_r * inv_out, np.where(radial_in, 1.0, 0.0))
    c_z = np.where(is_out, out_z * inv_out, np.where(radial_in, 0.0, 1.0)) * zsign
    n = c_r[:, None] * w_hat + c_z[:, None] * a
    if not hessian:
        return sd, n, None
    D = points.shape[1]
    P_t = np.eye(D) - _outer(a) - _outer(w_hat)
    inv_rho = np.where(rho > _TINY, 1.0 / np.maximum(rho, _TINY), 0.0)
    rim = is_out & (out_r > 0) & (out_z > 0)
    mantle = np.where(is_out, (out_r > 0) & (out_z <= 0), radial_in)
    H = np.zeros((len(sd), D, D))
    H += P_t * (np.where(mantle, inv_rho, 0.0))[:, None, None]
    rim_H = (np.eye(D) - _outer(n) - P_t * (radius * inv_rho)[:, None, None]) * inv_out[:, None, None]
    H = np.where(rim[:, None, None], rim_H, H)
    return sd, n, H


def bounding_radius(kind: str, radius: float, half_extents: np.ndarray | None, half_length: float) -> float:
    """Radius of the smallest sphere about the shape's centre that holds the shape (the broad phase's bound)."""
    if kind == "sphere":
        return float(radius)
    if kind == "box":
        return float(np.linalg.norm(half_extents))
    if kind == "cylinder":
        return float(np.hypot(radius, half_length))
    if kind == "capsule":
        return float(radius + half_length)
    raise ValueError(f"bounding_radius: kind {kind!r} (a convex shape's bound comes from its vertices)")


def convex_planes_and_triangles(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The outward facet planes (F, 4) [n, d] with n·p + d = 0 on the facet (unit n) and the boundary triangles
    (T, 3, 3) of the convex hull of ``vertices`` (V, 3) (``scipy.spatial.ConvexHull``; ValueError when they span
    no volume)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(np.asarray(vertices, dtype=float))
    except (QhullError, ValueError) as exc:
        raise ValueError(f"the vertices span no volume ({str(exc).splitlines()[0]})") from None
    planes = hull.equations.copy()
    scale = np.linalg.norm(planes[:, :3], axis=1, keepdims=True)
    planes /= scale
    return planes, hull.points[hull.simplices]


def _segment_closest(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest points (..., 3) on segments a–b to p and their parameter t ∈ [0, 1] (...,)."""
    ab = b - a
    t = np.clip(np.einsum("...d,...d->...", p - a, ab) / np.maximum(np.einsum("...d,...d->...", ab, ab), _TINY), 0, 1)
    return a + t[..., None] * ab, t


def convex_sd(points: np.ndarray, planes: np.ndarray, triangles: np.ndarray, gradient: bool = True,
              hessian: bool = False) -> Result:
    """Signed distance (P,) of each point to its convex polytope (``planes`` (P, F, 4), ``triangles`` (P, T, 3, 3),
    padded by repeating an entry), gradient, Hessian. Inside: the largest plane value (exact for a convex shape) and
    that facet's normal, Hessian 0. Outside: the distance to the closest point over the boundary triangles (on a
    face, Hessian 0; on an edge of direction e, (I − e eᵀ − n nᵀ)/d; at a vertex (I − n nᵀ)/d)."""
    P = len(points)
    values = np.einsum("pfd,pd->pf", planes[:, :, :3], points) + planes[:, :, 3]
    face = np.argmax(values, axis=1)
    depth = values[np.arange(P), face]
    inside = depth <= 0
    # outside: every triangle's closest point — its face (projection inside the triangle) or one of its 3 edges
    a, b, c = triangles[:, :, 0], triangles[:, :, 1], triangles[:, :, 2]
    x = points[:, None, :]
    normal = np.cross(b - a, c - a)
    normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), _TINY)
    height = np.einsum("ptd,ptd->pt", x - a, normal)
    q = x - height[..., None] * normal
    inner = np.ones(height.shape, dtype=bool)
    for u, v in ((a, b), (b, c), (c, a)):  # the projection is on the inner side of every edge
        inner &= np.einsum("ptd,ptd->pt", np.cross(v - u, q - u), normal) >= 0
    best = np.where(inner, np.abs(height), np.inf)
    closest = q.copy()
    feature = np.zeros(height.shape, dtype=np.intp)  # 0 face, 1 edge, 2 vertex
    direction = np.zeros_like(q)
    for u, v in ((a, b), (b, c), (c, a)):
        point, t = _segment_closest(x, u, v)
        dist = np.linalg.norm(x - point, axis=-1)
        better = dist < best
        best = np.where(better, dist, best)
        closest = np.where(better[..., None], point, closest)
        feature = np.where(better, np.where((t > 0) & (t < 1), 1, 2), feature)
        edge = (v - u) / np.maximum(np.linalg.norm(v - u, axis=-1, keepdims=True), _TINY)
        direction = np.where(better[..., None], edge, direction)
    tri = np.argmin(best, axis=1)
    rows = np.arange(P)
    out_d = best[rows, tri]
    sd = np.where(inside, depth, out_d)
    if not gradient:
        return sd, None, None
    foot = closest[rows, tri]
    diff = points - foot
    n_out = diff / np.maximum(out_d, _TINY)[:, None]
    n_in = planes[rows, face, :3]
    n = np.where(inside[:, None], n_in, n_out)
    if not hessian:
        return sd, n, None
    kind = feature[rows, tri]
    e = direction[rows, tri]
    inv = np.where(inside | (out_d <= _TINY), 0.0, 1.0 / np.maximum(out_d, _TINY))
    H = (np.eye(3) - _outer(n)) - np.where((kind == 1)[:, None, None], _outer(e), 0.0)
    H = np.where(((kind == 0) | inside)[:, None, None], 0.0, H) * inv[:, None, None]
    return sd, n, H
