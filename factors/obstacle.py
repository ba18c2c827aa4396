"""Obstacle factor: hinge on the signed distance of the robot's collision spheres (thesis §5.4.2, GPMP2 cost).

For every (robot sphere s, obstacle o) pair, d = sd_o(c_s(q)) − ρ_s with sd_o the signed distance
of the sphere centre to a sphere or (oriented) box obstacle; cost c(d) = ε − d for d < ε, else 0,
whitened by σ_obs. The Jacobian is −∇sd_oᵀ · ∂c_s/∂q, formed only for spheres within ε of an obstacle (broad phase);
an inactive hinge has a zero row. This replaces the thesis' exp(α‖x_E − x_O‖²) variance heuristic with a
cost that is exactly zero away from obstacles.
"""

from __future__ import annotations

import numpy as np

from ._terms import SliceContext, SliceTerm, SparseRows

NAME = "obstacle"
DESCRIPTION = "hinge max(0, eps - d)/sigma_obs on the signed distance of robot spheres to obstacles"


def signed_distance(obstacle, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (...,) of ``points`` (..., D) to ``obstacle`` and its gradient (..., D)."""
    if obstacle.kind == "sphere":
        diff = points - obstacle.center
        norm = np.linalg.norm(diff, axis=-1)
        safe = np.where(norm > 1e-12, norm, 1.0)
        grad = np.where((norm > 1e-12)[..., None], diff / safe[..., None], 0.0)
        return norm - obstacle.radius, grad
    # oriented box: local coordinates u = Rᵀ (p − c), per-axis excess e = |u| − h
    R = obstacle.R
    u = (points - obstacle.center) @ R
    sign = np.where(u >= 0, 1.0, -1.0)
    e = np.abs(u) - obstacle.half_extents
    outside = np.maximum(e, 0.0)
    out_norm = np.linalg.norm(outside, axis=-1)
    inside = np.minimum(e.max(axis=-1), 0.0)
    sd = out_norm + inside
    safe = np.where(out_norm > 1e-12, out_norm, 1.0)
    grad_out = outside / safe[..., None]
    axis = np.argmax(e, axis=-1)
    grad_in = np.zeros_like(u)
    np.put_along_axis(grad_in, axis[..., None], 1.0, axis=-1)
    grad_local = np.where((out_norm > 1e-12)[..., None], grad_out, grad_in) * sign
    return sd, grad_local @ R.T


class ObstacleArrays:
    """The obstacles of a problem as arrays, prepared once per factor build (sphere centres, radii, |c|²)."""

    def __init__(self, obstacles: list) -> None:
        self.obstacles = list(obstacles)
        self.spheres = [j for j, o in enumerate(self.obstacles) if o.kind == "sphere"]
        self.boxes = [j for j, o in enumerate(self.obstacles) if o.kind != "sphere"]
        self.only_spheres = not self.boxes
        if self.spheres:
            self.centers = np.stack([self.obstacles[j].center for j in self.spheres])
            self.centers_T2 = -2.0 * self.centers.T
            self.radii = np.array([self.obstacles[j].radius for j in self.spheres])
            self.center_sq = np.sum(self.centers**2, axis=1)


def distances(obstacles, points: np.ndarray) -> tuple[np.ndarray, callable]:
    """Signed distances (..., O) of ``points`` (..., D) to every obstacle (a list or :class:`ObstacleArrays`),
    and ``gradient(mask) -> (P, O, D)`` giving ∇sd at the points selected by a boolean ``mask`` (...,)
    only. Sphere obstacles are handled in one vectorised pass (the common case), boxes one by one."""
    arr = obstacles if isinstance(obstacles, ObstacleArrays) else ObstacleArrays(obstacles)
    O = len(arr.obstacles)
    box_grads = {}
    if arr.spheres:
        # |p − c|² = |p|² − 2 p·c + |c|² as one matrix product (no (..., Os, D) temporary)
        flat = points.reshape(-1, points.shape[-1])  # one 2-D product (a batched one is ~10× slower here)
        sq = np.einsum("ij,ij->i", flat, flat)[:, None] + flat @ arr.centers_T2 + arr.center_sq
        sphere_sd = (np.sqrt(np.maximum(sq, 0.0)) - arr.radii).reshape(points.shape[:-1] + (len(arr.spheres),))
    if arr.only_spheres:
        sd = sphere_sd
    else:
        sd = np.empty(points.shape[:-1] + (O,))
        if arr.spheres:
            sd[..., arr.spheres] = sphere_sd
        for j in arr.boxes:
            sd[..., j], box_grads[j] = signed_distance(arr.obstacles[j], points)

    def gradient(mask: np.ndarray) -> np.ndarray:
        out = np.empty((int(np.count_nonzero(mask)), O, points.shape[-1]))
        if arr.spheres:
            dm = points[mask][:, None, :] - arr.centers  # (P, Os, D)
            nm = np.sqrt(np.einsum("pod,pod->po", dm, dm))[..., None]
            g = np.where(nm > 1e-12, dm / np.where(nm > 1e-12, nm, 1.0), 0.0)
            if arr.only_spheres:
                return g
            out[:, arr.spheres] = g
        for j in arr.boxes:
            out[:, j] = box_grads[j][mask]
        return out

    return sd, gradient


def clearance(problem, centers: np.ndarray) -> np.ndarray:
    """Distances d (K, S, O) between robot spheres (centres (K, S, D)) and every obstacle of the problem."""
    return distances(problem.obstacles, centers)[0] - problem.kin.sphere_radii[:, None]


def hinge_rows(ctx: SliceContext, obstacles, radii: np.ndarray, eps: float, sigma: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Hinge rows (K, S·O) (row s·O + o) and Jacobian (K, S·O, n) at the context's configurations
    (``obstacles``: a list or :class:`ObstacleArrays`).

    Broad phase: sphere centres of every configuration come from one batched FK; distance gradients
    and sphere Jacobians are formed only for (configuration, sphere) pairs within ε of some obstacle.
    """
    centers = ctx.centers
    K, S = centers.shape[:2]
    O = len(obstacles.obstacles) if isinstance(obstacles, ObstacleArrays) else len(obstacles)
    n = ctx.Q.shape[1]
    sd, gradient = distances(obstacles, centers)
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


def build(problem) -> list:
    """One slice term of S × O hinge rows, or nothing without obstacles."""
    obstacles = list(problem.obstacles)
    if not obstacles:
        return []
    eps, sigma = problem.settings.obstacle_margin, problem.settings.obstacle_sigma
    radii = problem.kin.sphere_radii
    S, O = len(radii), len(obstacles)

    arrays = ObstacleArrays(obstacles)

    def evaluate(ctx: SliceContext):
        return hinge_rows(ctx, arrays, radii, eps, sigma)

    groups = {f"obstacle:{o.label}": slice(j, S * O, O) for j, o in enumerate(obstacles)}
    return [SliceTerm(NAME, S * O, evaluate, groups, needs_spheres=True)]
