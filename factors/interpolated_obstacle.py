"""Obstacle hinge between slices: the hinge of :mod:`dbnimit.factors.obstacle` at interpolated
configurations q(τ) = (1 − τ) q_t + τ q_{t+1} (GPMP2's interpolated obstacle factors).

Collision checked at the slices only lets a path tunnel through a thin obstacle between two
slices; these rows see the configurations in between. With m = ``settings.obstacle_interpolation``
points per interval, τ = k/(m+1), k = 1 … m. By the chain rule ∂r/∂q_t = (1 − τ) ∂r/∂q(τ) and
∂r/∂q_{t+1} = τ ∂r/∂q(τ); the factor couples only consecutive slices, so the batch Hessian stays
block-tridiagonal and in gtsam the rows join slice t+1's CustomFactor (keys q_t, q_{t+1}).
"""

from __future__ import annotations

import numpy as np

from ..geometry import ObstacleArrays
from ._terms import PairContext, PairTerm, SparseResidual, SparseRows
from .obstacle import carried_exempt, curvature_band, hinge_rows, sphere_activity, support_free, support_offsets

NAME = "interpolated_obstacle"
DESCRIPTION = "obstacle hinge at configurations interpolated between consecutive slices (no tunnelling)"
JUDGED = False  # a hinge: the collision check judges clearance


def fractions(count: int) -> np.ndarray:
    """The interpolation fractions τ_k = k/(count+1), k = 1 … count."""
    return np.arange(1, count + 1) / (count + 1.0)


def _evaluate_combined(ctx, arrays: ObstacleArrays, radii: np.ndarray, eps: float, sigma: float, taus: np.ndarray,
                       block: int, active: np.ndarray | None = None, free: np.ndarray | None = None,
                       offset: np.ndarray | None = None, exempt: np.ndarray | None = None, band: float = 0.0):
    """The pair term's rows from ONE hinge evaluation over every τ's configurations (τ-major context): row
    k·block + j of pair t is row j of configuration k·K + t; Ja / Jb scale configuration k's rows by 1 − τ_k / τ_k."""
    m = len(taus)
    on = None if active is None else np.tile(active, (m, 1))  # the τ-major configurations' spheres
    off = free if free is None or len(free) == 1 else np.tile(free, (m, 1))
    r, J = hinge_rows(ctx, arrays, radii, eps, sigma, blocks=m, active=on, free=off,
                      offset=offset, exempt=exempt, band=band)  # rows already pair-major (K, m·block)
    K = r.shape[0]
    if J is None:
        return r, None, None
    if isinstance(J, SparseRows):
        which, slots = np.divmod(J.slots, K)
        rows = J.rows + which * block
        shape = (K, m * block, J.shape[2])
        tau = np.asarray(taus, dtype=float)[which][:, None]
        C = J.curvature
        t3 = tau[:, :, None]
        return (r, SparseRows(slots, rows, (1.0 - tau) * J.values, shape,
                              None if C is None else (1.0 - t3) ** 2 * C, None if C is None else t3 * (1.0 - t3) * C),
                SparseRows(slots, rows, tau * J.values, shape, None if C is None else t3 ** 2 * C))
    J = J.reshape(m, K, block, -1)
    tau = np.asarray(taus, dtype=float)[:, None, None, None]
    stacked = lambda a: a.transpose(1, 0, 2, 3).reshape(K, m * block, -1)  # noqa: E731
    return r, stacked((1.0 - tau) * J), stacked(tau * J)


def interpolated_hinge_rows(pctx: PairContext, arrays: ObstacleArrays, radii: np.ndarray, eps: float, sigma: float,
                            taus: np.ndarray, block: int, active: np.ndarray | None = None,
                            free: np.ndarray | None = None, offset: np.ndarray | None = None,
                            exempt: np.ndarray | None = None, band: float = 0.0):
    """(r, Ja, Jb) of the obstacle hinge at each τ's interpolated configuration of every pair, τ-major (row
    k·block + j is row j of the hinge at τ_k; ``block`` = spheres × obstacles): one hinge call over every τ when the
    context has them all (``PairContext.at_all``), else one per τ. ``active`` (P, S): the spheres acting per pair;
    ``free`` (P, S): spheres without rows for the supports (:func:`.obstacle.support_free`); ``offset`` (O,) added to
    the distances (:func:`.obstacle.support_offsets`); ``exempt`` (S, O): pairs without rows
    (:func:`.obstacle.carried_exempt`); ``band``: rows within it of their margin carry no curvature
    (:func:`.obstacle.hinge_rows`)."""
    combined = pctx.at_all(taus)
    if combined is not None:
        return _evaluate_combined(combined, arrays, radii, eps, sigma, taus, block, active, free, offset, exempt, band)
    rs, Jas, Jbs = [], [], []
    for tau in taus:
        r, J = hinge_rows(pctx.at(tau), arrays, radii, eps, sigma, active=active, free=free, offset=offset,
                          exempt=exempt, band=band)
        rs.append(r)
        if J is not None:
            Jas.append(J.scaled(1.0 - tau, cross=tau * (1.0 - tau)) if isinstance(J, SparseRows) else (1.0 - tau) * J)
            Jbs.append(J.scaled(tau) if isinstance(J, SparseRows) else tau * J)
    r = _side_by_side(rs, block)
    if not Jas:
        return r, None, None
    if isinstance(Jas[0], SparseRows):  # stack the τ blocks: block k holds rows k·block …
        K = r.shape[0]

        def joined(parts, name):
            values = [getattr(p, name) for p in parts]
            return None if any(v is None for v in values) else np.concatenate(values)

        def stack(parts):
            return SparseRows(np.concatenate([p.slots for p in parts]),
                              np.concatenate([p.rows + k * block for k, p in enumerate(parts)]),
                              np.concatenate([p.values for p in parts]), (K, len(parts) * block, parts[0].shape[2]),
                              joined(parts, "curvature"), joined(parts, "cross"))
        return r, stack(Jas), stack(Jbs)
    return r, np.concatenate(Jas, axis=1), np.concatenate(Jbs, axis=1)


def _side_by_side(rs: list, block: int):
    """The τ blocks of rows (K, block) each, dense or :class:`SparseResidual`, as one (K, len(rs)·block) block."""
    if not rs or not isinstance(rs[0], SparseResidual):
        return np.concatenate(rs, axis=1)
    width = len(rs) * block
    return SparseResidual(np.concatenate([p.slots for p in rs]),
                          np.concatenate([p.rows + k * block for k, p in enumerate(rs)]),
                          np.concatenate([p.values for p in rs]), (rs[0].shape[0], width))


def build(problem) -> list:
    """One pair term of m × S × O hinge rows, or nothing without obstacles, interpolation or a second slice."""
    obstacles = list(problem.obstacles)
    m = int(problem.settings.obstacle_interpolation)
    if not obstacles or m == 0 or problem.L < 2:
        return []
    eps, sigma = problem.settings.obstacle_margin, problem.settings.obstacle_sigma
    radii = problem.kin.sphere_radii
    S, O = len(radii), len(obstacles)
    taus = fractions(m)
    arrays = ObstacleArrays(obstacles)
    offset, exempt, band = support_offsets(problem), carried_exempt(problem), curvature_band(problem)

    def evaluate(pctx: PairContext):
        return interpolated_hinge_rows(pctx, arrays, radii, eps, sigma, taus, S * O,
                                       sphere_activity(problem, pctx.idx, between=True),
                                       support_free(problem, pctx.idx, between=True), offset, exempt, band)

    groups = {f"obstacle_between:{o.label}": slice(j, m * S * O, O) for j, o in enumerate(obstacles)}
    return [PairTerm(NAME, m * S * O, evaluate, groups, fractions=tuple(float(x) for x in taus))]
