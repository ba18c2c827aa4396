"""Obstacle factor: hinge on the signed distance of the robot's collision spheres (thesis §5.4.2, GPMP2 cost).

For every (robot sphere s, obstacle o) pair, d = sd_o(c_s(q)) − ρ_s with sd_o the signed distance
of the sphere centre to a sphere or (oriented) box obstacle; cost c(d) = ε − d for d < ε, else 0,
whitened by σ_obs. The Jacobian is −∇sd_oᵀ · ∂c_s/∂q, formed only for spheres within ε of an obstacle (broad phase);
an inactive hinge has a zero row. This replaces the thesis' exp(α‖x_E − x_O‖²) variance heuristic with a
cost that is exactly zero away from obstacles.
"""

from __future__ import annotations

import numpy as np

from ..geometry import ObstacleArrays, distances, signed_distance  # noqa: F401  (the shared geometry; re-exported)
from ._terms import SliceContext, SliceTerm, SparseRows

NAME = "obstacle"
DESCRIPTION = "hinge max(0, eps - d)/sigma_obs on the signed distance of robot spheres to obstacles"
JUDGED = False  # a hinge: the collision check judges clearance


def clearance(problem, centers: np.ndarray) -> np.ndarray:
    """Distances d (K, S, O) between robot spheres (centres (K, S, D)) and every obstacle of the problem."""
    return distances(problem.obstacles, centers)[0] - problem.kin.sphere_radii[:, None]


def hinge_rows(ctx: SliceContext, obstacles, radii: np.ndarray, eps, sigma: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Hinge rows (K, S·O) (row s·O + o) and Jacobian (K, S·O, n) at the context's configurations
    (``obstacles``: a list or :class:`ObstacleArrays`; ``eps`` a margin, or one per row (K, S, O): the
    augmented-Lagrangian rows of :mod:`dbnimit.inference.constraints` shift each row by its multiplier).

    Broad phase: sphere centres of every configuration come from one batched FK; distance gradients
    and sphere Jacobians are formed only for (configuration, sphere) pairs within ε of some obstacle.
    With sphere obstacles only, the hinge is decided on squared distances (:func:`_sphere_hinge`).
    """
    arrays = obstacles if isinstance(obstacles, ObstacleArrays) else ObstacleArrays(obstacles)
    if arrays.only_spheres and len(arrays):
        return _sphere_hinge(ctx, arrays, radii, eps, sigma)
    centers = ctx.centers
    K, S = centers.shape[:2]
    O = len(arrays)
    n = ctx.Q.shape[1]
    sd, gradient = distances(arrays, centers)
    d = sd - radii[:, None]
    active = d < eps
    r = np.where(active, (eps - d) * (1.0 / sigma), 0.0)
    if not ctx.jacobians:
        return r.reshape(K, S * O), None
    near = active[..., 0].copy()
    for j in range(1, O):  # any() over a short last axis is a slow reduction; O is small
        near |= active[..., j]
    rows, spheres = np.nonzero(near)
    Jd = np.zeros((0, O, n))
    if len(rows):
        Jc = ctx.sphere_jacobians(rows, spheres)  # (P, D, n)
        Jd = gradient(near) @ Jc * (-1.0 / sigma)  # (P, O, n)
    if ctx.sparse:
        pair, obs = np.nonzero(active[rows, spheres])
        return r.reshape(K, S * O), SparseRows(rows[pair], spheres[pair] * O + obs, Jd[pair, obs], (K, S * O, n))
    J = np.zeros((K, S, O, n))
    if len(rows):
        J[rows, spheres] = np.where(active[rows, spheres][..., None], Jd, 0.0)
    return r.reshape(K, S * O), J.reshape(K, S * O, n)


def distance_curvature(Jc: np.ndarray, normal: np.ndarray, norm: np.ndarray, r: np.ndarray, sigma: float
                       ) -> np.ndarray:
    """r · ∇²r (P, n, n) of hinge rows r = (ε − d)/σ on the distance d of a sphere centre to a sphere obstacle's centre:
    ∇²d = Jcᵀ (I − n nᵀ) Jc / |c − c_o| (the sphere-centre Jacobian's own curvature left out), so
    r · ∇²r = −(r/σ) · Jcᵀ (I − n nᵀ) Jc / |c − c_o|. Negative semi-definite: it tells LM that sliding around the
    obstacle gains clearance, which the Gauss–Newton part JᵀJ cannot see."""
    JtJ = np.swapaxes(Jc, 1, 2) @ Jc
    Jn = np.einsum("pd,pdn->pn", normal, Jc)
    scale = -(np.asarray(r, dtype=float) / sigma) / np.maximum(norm, 1e-9)
    return scale[:, None, None] * (JtJ - Jn[:, :, None] * Jn[:, None, :])


def _sphere_hinge(ctx: SliceContext, arrays: ObstacleArrays, radii: np.ndarray, eps, sigma: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`hinge_rows` for sphere obstacles: a pair (s, o) is active iff |c_s − c_o|² < (ρ_s + R_o + ε)²,
    decided from |c|² − 2 c·c_o (one matrix product, no square root); distances, gradients and sphere
    Jacobians are then formed for the active pairs only (a handful of the S·O·K near an optimum)."""
    centers = ctx.centers
    K, S, D = centers.shape
    O = len(arrays)
    n = ctx.Q.shape[1]
    flat = centers.reshape(-1, D)
    # |c − c_o|² − |c_o|² = |c|² − 2 c·c_o, compared with the threshold minus |c_o|² (slightly widened: the
    # exact test on the candidates below decides)
    per_row = np.ndim(eps) > 0
    reach = (radii[:, None] + arrays.radii[None, :] + (float(np.max(eps)) if per_row else eps)) ** 2
    limit = reach * (1.0 + 1e-9) + 1e-12 - arrays.center_sq
    partial = flat @ arrays.centers_T2
    partial += np.einsum("ij,ij->i", flat, flat)[:, None]
    cand = np.flatnonzero((partial.reshape(K, S, O) < limit).reshape(-1))
    k, rest = np.divmod(cand, S * O)
    sph, o = np.divmod(rest, O)
    diff = centers[k, sph] - arrays.centers[o]  # (P, D)
    norm = np.sqrt(np.einsum("pd,pd->p", diff, diff))
    d = norm - arrays.radii[o] - radii[sph]
    e = eps[k, sph, o] if per_row else eps
    keep = d < e
    k, sph, o, diff, norm, d = k[keep], sph[keep], o[keep], diff[keep], norm[keep], d[keep]
    e = e[keep] if per_row else e
    r = np.zeros((K, S * O))
    cols = sph * O + o
    r[k, cols] = (e - d) * (1.0 / sigma)
    if not ctx.jacobians:
        return r, None
    ok = norm > 1e-12
    fallback = np.zeros(D)
    fallback[-1] = 1.0  # at the exact centre any unit vector is a subgradient: +z (dbnimit.geometry)
    grad = np.where(ok[:, None], diff / np.where(ok, norm, 1.0)[:, None], fallback)
    Jc = ctx.sphere_jacobians(k, sph) if len(k) else np.zeros((0, D, n))
    Jd = np.einsum("pd,pdn->pn", grad, Jc) * (-1.0 / sigma)
    if ctx.sparse:
        return r, SparseRows(k, cols, Jd, (K, S * O, n), curvature=distance_curvature(Jc, grad, norm, (e - d) / sigma,
                                                                                         sigma))
    J = np.zeros((K, S * O, n))
    J[k, cols] = Jd
    return r, J


def hinge_term(problem, eps, sigma: float, name: str = NAME, group: str = "obstacle") -> SliceTerm:
    """The slice term of S × O hinge rows max(0, ε − d)/σ; ``eps`` a margin or one per slice and row (L, S, O)."""
    obstacles = list(problem.obstacles)
    radii = problem.kin.sphere_radii
    S, O = len(radii), len(obstacles)
    arrays = ObstacleArrays(obstacles)
    per_row = np.ndim(eps) > 0

    def evaluate(ctx: SliceContext):
        return hinge_rows(ctx, arrays, radii, eps[ctx.idx] if per_row else eps, sigma)

    groups = {f"{group}:{o.label}": slice(j, S * O, O) for j, o in enumerate(obstacles)}
    return SliceTerm(name, S * O, evaluate, groups, needs_spheres=True)


def build(problem) -> list:
    """One slice term of S × O hinge rows, or nothing without obstacles."""
    if not problem.obstacles:
        return []
    return [hinge_term(problem, problem.settings.obstacle_margin, problem.settings.obstacle_sigma)]
