"""Obstacle factor: hinge on the signed distance of the robot's collision spheres (thesis §5.4.2, GPMP2 cost).

For every (robot sphere s, obstacle o) pair, d = sd_o(c_s(q)) − ρ_s with sd_o the signed distance
of the sphere centre to a sphere, (oriented) box, cylinder, capsule or convex obstacle (:mod:`dbnimit.shapes`); cost
c(d) = ε − d for d < ε, else 0, whitened by σ_obs. The Jacobian is −∇sd_oᵀ · ∂c_s/∂q, formed only for the
(sphere, obstacle) pairs within ε (a grid and bounding-sphere broad phase, :func:`dbnimit.geometry.near_pairs`);
an inactive hinge has a zero row. This replaces the thesis' exp(α‖x_E − x_O‖²) variance heuristic with a
cost that is exactly zero away from obstacles.
"""

from __future__ import annotations

import numpy as np

from ..geometry import ObstacleArrays, arrays_of, distances, near_pairs, pair_distances, signed_distance  # noqa: F401
from ._terms import SliceContext, SliceTerm, SparseResidual, SparseRows

NAME = "obstacle"
DESCRIPTION = "hinge max(0, eps - d)/sigma_obs on the signed distance of robot spheres to obstacles"
JUDGED = False  # a hinge: the collision check judges clearance

EXACT_CLEARANCE = 0.05
"""Least clearance (m) below which :func:`clearance` is exact (it is exact below 1.5 × the obstacle margin when that is
larger); above it a pair's value is a lower bound."""


def exact_clearance(problem) -> float:
    """The clearance (m) below which :func:`clearance` is exact for ``problem``: :data:`EXACT_CLEARANCE` or 1.5 × the
    obstacle margin (and 2 × the hard clearance), whichever is largest, so every margin decision is exact."""
    s = problem.settings
    return max(EXACT_CLEARANCE, 1.5 * float(s.obstacle_margin), 2.0 * float(s.hard_clearance))


def clearance(problem, centers: np.ndarray, idx=None, between: bool = False, exact_below: float | None = None
              ) -> np.ndarray:
    """Distances d (K, S, O) between robot spheres (centres (K, S, D)) and every obstacle of the problem: exact where
    d < :func:`exact_clearance` (every collision, margin and minimum-clearance decision below it), elsewhere that
    bound itself, a lower bound of the true distance (the broad phase of :mod:`dbnimit.geometry`: far pairs are never
    computed). ``idx`` (K,) the slice of each configuration (``between``: a configuration between slice idx and the
    next): spheres that do not act there (:meth:`Problem.active_spheres`) are +inf; None: every sphere acts.
    ``exact_below`` (m): exact below this clearance instead (a hinge that needs its rows within its margin only:
    fewer pairs get exact distances)."""
    radii = problem.kin.sphere_radii
    arrays = arrays_of(problem.obstacles)
    tops = supports_of(arrays)
    # a support's pairs come from its top face (the broad phase of :func:`dbnimit.geometry.near_pairs`)
    exact = exact_clearance(problem) if exact_below is None else float(exact_below)
    d = distances(arrays, centers, within=radii + exact)[0] - radii[:, None]
    active = sphere_activity(problem, idx, between)
    if active is not None:
        d = np.where(active[..., None], d, np.inf)
    free = support_free(problem, idx, between)
    if free is not None:
        d[..., tops] = np.where(free[..., None], np.inf, d[..., tops])
    exempt = carried_exempt(problem)
    if exempt is not None:
        d = np.where(exempt, np.inf, d)
    return d


def carried_exempt(problem) -> np.ndarray | None:
    """(S, O) bool: the carried object's spheres against the obstacles of the arm only (``arm_obstacles`` of the
    scene, a task body marked ``avoid: arm``: the glass it pours into); None: no such pair."""
    carried, obstacles = getattr(problem, "carried", None), problem.obstacles
    cols = [j for j, o in enumerate(obstacles) if getattr(o, "carried_free", False)]
    if not carried or not cols:
        return None
    S = len(problem.kin.sphere_radii)
    out = np.zeros((S, len(obstacles)), dtype=bool)
    out[np.ix_(np.arange(S - int(carried[2]), S), cols)] = True
    return out


def supports_of(arrays: ObstacleArrays) -> np.ndarray:
    """Indices of the supports (boxes objects stand on, e.g. the table) among ``arrays``' obstacles."""
    return np.array([j for j, o in enumerate(arrays.obstacles) if getattr(o, "support", False)], dtype=np.intp)


def support_offsets(problem) -> np.ndarray | None:
    """(O,) m added to each obstacle's distance in the soft rows: a support's rows act from ``support_margin``
    rather than the obstacle margin (settings); None: no support, or no difference."""
    s = problem.settings
    lift = max(0.0, float(s.obstacle_margin) - float(getattr(s, "support_margin", s.obstacle_margin)))
    flags = np.array([bool(getattr(o, "support", False)) for o in problem.obstacles])
    if not lift or not flags.any():
        return None
    return np.where(flags, lift, 0.0)


def hand_spheres(kin) -> np.ndarray:
    """(S,) bool: the collision spheres moved by every joint (the last link: palm and fingers; a carried object's)."""
    counts = getattr(kin, "sphere_joint_counts", None)
    if counts is None:
        counts = getattr(getattr(kin, "chain", None), "sphere_joint_counts", None)
    if counts is None:
        return np.ones(len(kin.sphere_radii), bool)
    return np.asarray(counts) >= kin.n


def support_free(problem, idx=None, between: bool = False) -> np.ndarray | None:
    """(K, S) bool (or (1, S)): the spheres a support (the table) does not count for at slices ``idx`` (``between``:
    between idx and idx + 1, either end) — the carried object's at every slice (it stands on the table at the grasp
    and the release; its spheres reach 9 mm below it), and the hand's from ``support_window`` of the task before each
    grasp to as long after its release (it reaches down to what stands there: Zora's finger spheres were 16 mm into the
    table at the lay_table grasps where its fingers cleared it). ``idx`` None: the carried object's only. None: no
    support."""
    obstacles = problem.obstacles
    if not any(getattr(o, "support", False) for o in obstacles):
        return None
    S = len(problem.kin.sphere_radii)
    carried = np.zeros(S, dtype=bool)
    if getattr(problem, "carried", None):
        carried[S - int(problem.carried[2]):] = True
    if idx is None:
        return carried[None]
    idx = np.asarray(idx, dtype=int).reshape(-1)
    near = _near_grasp(problem)
    if between:
        near = near | np.r_[near[1:], near[-1:]]
    return carried[None] | (near[idx][:, None] & hand_spheres(problem.kin)[None])


def _near_grasp(problem) -> np.ndarray:
    """(L,) bool: the slices within ``support_window`` of the task before a grasp, while the gripper holds (the hand
    is at its load: a saucer's side grasp keeps the fingers at its height until it is lifted) and after a release."""
    L = problem.L
    grasp, window = getattr(problem, "grasp", None), float(getattr(problem.settings, "support_window", 0.0))
    # asked at every hinge evaluation: kept on the problem while its grasp, horizon and window stay the same
    key = (id(grasp), L, window)
    memo = getattr(problem, "_near_grasp_memo", None)
    if memo is not None and memo[0] == key and memo[1] is grasp:
        return memo[2]
    near = np.zeros(L, dtype=bool)
    if grasp is not None:
        from ..grasping import closed_slices, grasp_switches

        w = int(round(window * (L - 1)))
        for k, _ in grasp_switches(grasp) if window > 0.0 else []:
            near[max(0, k - w):k + w + 1] = True
        near = near | closed_slices(grasp)
    near.setflags(write=False)
    try:
        problem._near_grasp_memo = (key, grasp, near)
    except AttributeError:   # a problem-like object without attributes of its own: recomputed each time
        pass
    return near


def sphere_activity(problem, idx, between: bool = False) -> np.ndarray | None:
    """(K, S) bool: the spheres acting at slices ``idx`` (``between``: between idx and idx + 1), None: all act."""
    if idx is None or getattr(problem, "sphere_active", None) is None:
        return None
    return problem.active_between(idx) if between else problem.active_spheres(idx)


def hinge_rows(ctx: SliceContext, obstacles, radii: np.ndarray, eps, sigma: float, blocks: int = 1,
               active: np.ndarray | None = None, free: np.ndarray | None = None, offset: np.ndarray | None = None,
               exempt: np.ndarray | None = None, band: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Hinge rows (K, S·O) (row s·O + o; a :class:`SparseResidual` of the nonzero rows when the context asks for it)
    and Jacobian (K, S·O, n) at the context's configurations
    (``obstacles``: a list or :class:`ObstacleArrays`; ``eps`` a margin, or one per row (K, S, O): the
    augmented-Lagrangian rows of :mod:`dbnimit.inference.constraints` shift each row by its multiplier).
    With ``blocks`` = m > 1 the K configurations are m blocks of K/m and the rows come as (K/m, m·S·O): row j
    of configuration b·K/m + t at [t, b·S·O + j] (the interpolated factor's layout; the Jacobian is unchanged).
    ``active`` (K, S) bool: only those spheres have rows (the others' rows are zero; :mod:`dbnimit.inference.carried`);
    ``free`` (K, S) bool (or (1, S)): those spheres have no rows for the supports (:func:`support_free`); ``offset``
    (O,) m added to each obstacle's distance (:func:`support_offsets`); ``exempt`` (S, O) bool: pairs without rows
    (:func:`carried_exempt`). ``band`` (m): rows within ``band`` of their margin (d ≥ ε − band) carry no curvature
    (zero), and no distance Hessian is formed for them — the active-set LM's widened rows, whose curvature counts only
    where the row is active at the true margin (:func:`dbnimit.inference.active_set.hinge_model`).

    Broad phase (:func:`dbnimit.geometry.near_pairs`): the (configuration, sphere, obstacle) triples whose obstacle's
    bounding sphere is within ρ_s + ε of the sphere centre, from a grid over the obstacles; exact distances, gradients and
    Hessians for those only (one pass per shape kind), the hinge decided on them, and sphere Jacobians for the
    active (configuration, sphere) pairs — a handful of the K·S·O near an optimum, whatever O is. Sparse Jacobians
    carry the distance curvature r·∇²r (:func:`hessian_curvature`).
    """
    arrays = arrays_of(obstacles)
    centers = ctx.centers
    K, S, D = centers.shape
    O = len(arrays)
    n = ctx.Q.shape[1]
    shape = (K // blocks, blocks * S * O)
    sparse_r = getattr(ctx, "sparse_residual", False)
    if not O:
        r = SparseResidual(np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0), shape) if sparse_r else \
            np.zeros(shape)
        return r, (None if not ctx.jacobians else np.zeros((K, 0, n)))
    per_row = np.ndim(eps) > 0
    reach = float(np.max(eps)) if per_row else float(eps)
    point, o = near_pairs(arrays, centers, radii + reach)
    if active is not None:
        on = np.asarray(active, dtype=bool).reshape(-1)[point]
        point, o = point[on], o[on]
    if free is not None:
        tops = np.zeros(O, dtype=bool)
        tops[supports_of(arrays)] = True
        on = ~(tops[o] & np.broadcast_to(free, (K, S)).reshape(-1)[point])
        point, o = point[on], o[on]
    if exempt is not None:
        on = ~exempt[point % S, o]
        point, o = point[on], o[on]
    flat = centers.reshape(-1, D)
    k, sph = np.divmod(point, S)
    want = ctx.jacobians
    # a box's or cylinder's bounding sphere is loose (a table's holds the whole arm): the hinge is decided on the
    # distances alone, and gradients and Hessians are formed for the pairs within the margin only
    curved = want and ctx.sparse
    staged = want and (not arrays.only_spheres or band > 0)
    sd, grad, hess = pair_distances(arrays, flat[point], o, gradient=want and not staged,
                                    hessian=curved and not staged)
    d = sd - radii[sph] if offset is None else sd - radii[sph] + offset[o]
    e = eps[k, sph, o] if per_row else eps
    keep = d < e
    k, sph, o, d = k[keep], sph[keep], o[keep], d[keep]
    e = e[keep] if per_row else e
    inner = None  # rows that carry curvature (None: every row)
    if staged:
        points = flat[point[keep]]
        if curved and band > 0:
            inner = np.flatnonzero(d < e - band)
            _, grad, _ = pair_distances(arrays, points, o, gradient=True)
            hess = pair_distances(arrays, points[inner], o[inner], gradient=True, hessian=True)[2]
        else:
            _, grad, hess = pair_distances(arrays, points, o, gradient=True, hessian=curved)
        keep = slice(None)
    cols = sph * O + o
    value = (e - d) * (1.0 / sigma)
    slot, row = (k, cols) if blocks == 1 else _block_layout(k, cols, K // blocks, S * O)
    if sparse_r:   # the nonzero rows only (the others are exactly 0), in the order of the Jacobian's rows
        r = SparseResidual(slot, row, value, shape)
    else:
        r = np.zeros(shape)
        r[slot, row] = value
    if not want:
        return r, None
    grad = grad[keep]
    if len(k):
        # one sphere Jacobian per active (configuration, sphere), shared by its obstacles
        pairs, inverse = np.unique(k * S + sph, return_inverse=True)
        Jc = ctx.sphere_jacobians(pairs // S, pairs % S)[inverse]  # (P, D, n)
    else:
        Jc = np.zeros((0, D, n))
    Jd = np.einsum("pd,pdn->pn", grad, Jc) * (-1.0 / sigma)
    if ctx.sparse:
        if inner is None:
            curvature = hessian_curvature(Jc, hess[keep], value, sigma)
        else:
            curvature = np.zeros((len(k), n, n))
            curvature[inner] = hessian_curvature(Jc[inner], hess, value[inner], sigma)
        return r, SparseRows(k, cols, Jd, (K, S * O, n), curvature=curvature)
    J = np.zeros((K, S * O, n))
    J[k, cols] = Jd
    return r, J


def _block_layout(k: np.ndarray, cols: np.ndarray, per_block: int, block: int) -> tuple[np.ndarray, np.ndarray]:
    """(slot, row) of rows ``cols`` of configurations ``k`` when the configurations are blocks of ``per_block``
    laid side by side (:func:`hinge_rows`' ``blocks``): configuration b·per_block + t's row j at [t, b·block + j]."""
    which, slot = np.divmod(k, per_block)
    return slot, which * block + cols


def hessian_curvature(Jc: np.ndarray, H: np.ndarray, r: np.ndarray, sigma: float) -> np.ndarray:
    """r · ∇²r (P, n, n) of hinge rows r = (ε − d)/σ on the signed distance d of a sphere centre c(q) with point
    Hessian H = ∇²sd (P, D, D) (:mod:`dbnimit.shapes`): ∇²r = −Jcᵀ H Jc / σ (the sphere-centre Jacobian's own
    curvature left out). Negative semi-definite for convex shapes: it tells LM that sliding around a curved obstacle
    (a sphere, a cylinder's mantle, a box edge) gains clearance, which the Gauss–Newton part JᵀJ cannot see."""
    HJ = H @ Jc
    return (-(np.asarray(r, dtype=float) / sigma))[:, None, None] * (np.swapaxes(Jc, 1, 2) @ HJ)


def distance_curvature(Jc: np.ndarray, normal: np.ndarray, norm: np.ndarray, r: np.ndarray, sigma: float
                       ) -> np.ndarray:
    """r · ∇²r (P, n, n) of hinge rows r = (ε − d)/σ on the distance d of a sphere centre to a sphere obstacle's centre:
    ∇²d = Jcᵀ (I − n nᵀ) Jc / |c − c_o| (the sphere-centre Jacobian's own curvature left out), so
    r · ∇²r = −(r/σ) · Jcᵀ (I − n nᵀ) Jc / |c − c_o| (:func:`hessian_curvature` with a sphere's Hessian)."""
    JtJ = np.swapaxes(Jc, 1, 2) @ Jc
    Jn = np.einsum("pd,pdn->pn", normal, Jc)
    scale = -(np.asarray(r, dtype=float) / sigma) / np.maximum(norm, 1e-9)
    return scale[:, None, None] * (JtJ - Jn[:, :, None] * Jn[:, None, :])


def hinge_term(problem, eps, sigma: float, name: str = NAME, group: str = "obstacle",
               offset: np.ndarray | None = None, band: float = 0.0) -> SliceTerm:
    """The slice term of S × O hinge rows max(0, ε − d)/σ; ``eps`` a margin or one per slice and row (L, S, O);
    ``offset`` (O,) added to d (a support's soft rows, :func:`support_offsets`); ``band``: rows within it of their
    margin carry no curvature (:func:`hinge_rows`)."""
    obstacles = list(problem.obstacles)
    radii = problem.kin.sphere_radii
    S, O = len(radii), len(obstacles)
    arrays = arrays_of(obstacles)
    per_row = np.ndim(eps) > 0

    exempt = carried_exempt(problem)

    def evaluate(ctx: SliceContext):
        return hinge_rows(ctx, arrays, radii, eps[ctx.idx] if per_row else eps, sigma,
                          active=sphere_activity(problem, ctx.idx), free=support_free(problem, ctx.idx), offset=offset,
                          exempt=exempt, band=band)

    groups = {f"{group}:{o.label}": slice(j, S * O, O) for j, o in enumerate(obstacles)}
    return SliceTerm(name, S * O, evaluate, groups, needs_spheres=True)


def curvature_band(problem) -> float:
    """The band (m) of a problem's hinge rows that need no curvature: ``problem.hinge_band`` (the active-set LM's
    widened problem, :func:`dbnimit.inference.active_set.widened`), else 0."""
    return float(getattr(problem, "hinge_band", 0.0) or 0.0)


def build(problem) -> list:
    """One slice term of S × O hinge rows, or nothing without obstacles."""
    if not problem.obstacles:
        return []
    return [hinge_term(problem, problem.settings.obstacle_margin, problem.settings.obstacle_sigma,
                       offset=support_offsets(problem), band=curvature_band(problem))]
