"""The carried object against the arm that carries it: a hinge on the clearance of each of the held object's spheres
to the nearest robot sphere the hand does not share.

The carried object rides on the tool (:mod:`dbnimit.inference.carried`) and is kept off obstacles and the table, but
nothing kept it off the arm itself: pouring next to a sphere, Zora's plans tilted the bottle into its own forearm
(``link4``), PyBullet pushed back with 44–207 N for 9 s and the executed joints lagged the plan by 0.54 rad (a 93 mm
tool deviation; docs/benchmarks.md "Robots"). Per held slice and carried sphere p, d_p = min_s |c_p − c_s| − ρ_p − ρ_s
over the robot spheres s not moved by every joint (the palm and fingers hold the object and stay rigid with it);
cost max(0, ε − d_p)/σ, its Jacobian −n̂ᵀ(J_p − J_s)/σ at the nearest pair. ``margin`` ε (m, default 0.01) and
``sigma`` (m, default 0.002) are the typed :class:`Params` (``reproduction.factor_params.carried_self``). Its rows
are judged (a request): a plan that leaves the carried object 6 mm or more inside the margin of its own arm does not
meet its constraints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._params import number
from ._terms import SliceContext, SliceTerm, SparseRows
from .obstacle import hand_spheres

NAME = "carried_self"
DESCRIPTION = "hinge on the clearance of the carried object's spheres to the arm's own (not the hand's)"


@dataclass(frozen=True)
class Params:
    """``margin`` (m) the carried object keeps from the arm, ``sigma`` (m) of the hinge."""

    margin: float = 0.01
    sigma: float = 0.002

    def __post_init__(self) -> None:
        object.__setattr__(self, "margin", number(NAME, "margin", self.margin, "m", allow_zero=True))
        object.__setattr__(self, "sigma", number(NAME, "sigma", self.sigma, "m", at_least=1e-6))


def carried_arm_pairs(problem) -> tuple[np.ndarray, np.ndarray] | None:
    """The carried object's sphere indices (P,) and the arm's (A,) it must clear, or None without a carried object."""
    carried = getattr(problem, "carried", None)
    if not carried or getattr(problem.kin, "point", False):
        return None
    S = len(problem.kin.sphere_radii)
    P = int(carried[2])
    hand = hand_spheres(problem.kin)
    arm = np.flatnonzero(~hand[:S - P])
    return np.arange(S - P, S), arm


def build(problem) -> list:
    """One slice term of P rows (one per carried sphere), or nothing without a carried object."""
    pairs = carried_arm_pairs(problem)
    if pairs is None or not len(pairs[1]):
        return []
    own, arm = pairs
    params = problem.settings.params(NAME)
    eps, sigma = float(params.margin), float(params.sigma)
    radii = problem.kin.sphere_radii
    P = len(own)
    held = np.asarray(problem.sphere_active[:, own[0]], dtype=bool) if problem.sphere_active is not None else \
        np.ones(problem.L, dtype=bool)

    def evaluate(ctx: SliceContext):
        K = len(ctx.idx)
        r = np.zeros((K, P))
        on = np.flatnonzero(held[np.asarray(ctx.idx)])
        if not len(on):
            return r, (None if not ctx.jacobians else SparseRows(np.zeros(0, int), np.zeros(0, int),
                                                                  np.zeros((0, problem.n)), (K, P, problem.n))
                       if ctx.sparse else np.zeros((K, P, problem.n)))
        centers = ctx.centers
        cp, ca = centers[on][:, own], centers[on][:, arm]                          # (k, P, D), (k, A, D)
        gap = np.linalg.norm(cp[:, :, None, :] - ca[:, None, :, :], axis=-1) - radii[own][None, :, None] \
            - radii[arm][None, None, :]                                            # (k, P, A)
        nearest = np.argmin(gap, axis=2)                                           # (k, P)
        d = np.take_along_axis(gap, nearest[..., None], axis=2)[..., 0]
        kk, pp = np.nonzero(d < eps)
        r[on[kk], pp] = (eps - d[kk, pp]) / sigma
        if not ctx.jacobians:
            return r, None
        k_rows, s_p, s_a = on[kk], own[pp], arm[nearest[kk, pp]]
        if len(k_rows):
            normal = centers[k_rows, s_p] - centers[k_rows, s_a]
            normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
            Jd = np.einsum("pd,pdn->pn", normal,
                           ctx.sphere_jacobians(k_rows, s_p) - ctx.sphere_jacobians(k_rows, s_a)) * (-1.0 / sigma)
        else:
            Jd = np.zeros((0, problem.n))
        if ctx.sparse:
            return r, SparseRows(k_rows, pp, Jd, (K, P, problem.n))
        J = np.zeros((K, P, problem.n))
        J[k_rows, pp] = Jd
        return r, J

    return [SliceTerm(NAME, P, evaluate, {f"{NAME}:{problem.carried[0]}": slice(0, P)}, needs_spheres=True)]
