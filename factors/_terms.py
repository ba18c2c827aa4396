"""The three kinds of term a factor type can contribute, and the evaluation context they share.

A factor type (a module of :mod:`dbnimit.factors`) turns a :class:`~dbnimit.inference.problem.Problem`
into a list of terms, each of one of four kinds:

* :class:`SliceTerm` — nonlinear rows that depend on q_t only (through FK, sphere centres, or
  wrap-around); all slice terms of a problem are stacked into ONE gtsam CustomFactor per slice
  and evaluated for all slices at once by the vectorised solver.
* :class:`PairTerm` — nonlinear rows that depend on a consecutive pair (q_t, q_{t+1}), e.g. the
  obstacle hinge at interpolated configurations between slices (GPMP2); in gtsam they join the
  CustomFactor of slice t+1, which then has the two keys q_t, q_{t+1}.
* :class:`PriorTerm` — a linear Gaussian prior on q_t at some slices (gtsam ``PriorFactorVector``).
* :class:`DifferenceTerm` — a linear Gaussian on q_{t+1} − q_t (gtsam ``BetweenFactorVector``).

Residuals are whitened by the term itself (error / σ), so the NLL of a trajectory is
0.5 · the sum of squares of all rows (dbnimit/inference/nll.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

__all__ = ["SliceContext", "SliceTerm", "PairContext", "PairTerm", "PriorTerm", "DifferenceTerm", "SparseRows",
           "SparseResidual"]


@dataclass
class SparseResidual:
    """A mostly-zero residual block (K, rows) by its nonzero entries: row ``rows[i]`` of evaluated configuration
    ``slots[i]`` is ``values[i]``. Obstacle hinges return this when the context asks for it
    (``SliceContext.sparse_residual``): of their S × O rows per slice only the pairs near an obstacle are nonzero,
    and with 50 obstacles the dense block (15 MB per evaluation) cost more than the distances."""

    slots: np.ndarray  # (P,) int
    rows: np.ndarray  # (P,) int
    values: np.ndarray  # (P,)
    shape: tuple  # (K, rows)

    def dense(self) -> np.ndarray:
        """The full (K, rows) array."""
        out = np.zeros(self.shape)
        out[self.slots, self.rows] = self.values
        return out

    def sumsq(self) -> float:
        """Σ r² over the block."""
        return float(self.values @ self.values)

    def at(self, slots: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The block's values at entries (slots[i], rows[i]) (0 where it has none): the residual of a sparse
        Jacobian's rows (the same entries in the same order when one hinge evaluation made both)."""
        slots, rows = np.asarray(slots), np.asarray(rows)
        if len(slots) == len(self.slots) and np.array_equal(slots, self.slots) and np.array_equal(rows, self.rows):
            return self.values
        width = max(int(self.shape[1]), 1)
        keys = self.slots.astype(np.int64) * width + self.rows
        order = np.argsort(keys, kind="stable")
        sorted_keys = keys[order]
        want = slots.astype(np.int64) * width + rows
        pos = np.minimum(np.searchsorted(sorted_keys, want), max(len(keys) - 1, 0))
        out = np.zeros(len(want))
        if len(keys):
            hit = sorted_keys[pos] == want
            out[hit] = self.values[order[pos[hit]]]
        return out

    def shifted(self, rows: int, width: int) -> "SparseResidual":
        """The same entries ``rows`` further down a block of ``width`` rows (stacking blocks side by side)."""
        return SparseResidual(self.slots, self.rows + rows, self.values, (self.shape[0], width))


@dataclass
class SparseRows:
    """A mostly-zero Jacobian (K, rows, n) by its nonzero rows: row ``rows[i]`` of evaluated
    configuration ``slots[i]`` is ``values[i]`` (n,). Obstacle hinges return this when the context
    asks for it (``SliceContext.sparse``): only rows near an obstacle are nonzero."""

    slots: np.ndarray  # (P,) int
    rows: np.ndarray  # (P,) int
    values: np.ndarray  # (P, n)
    shape: tuple  # (K, rows, n)
    #: optional second-order part of the Gauss–Newton Hessian, r · ∇²r per nonzero row (P, n, n) (the obstacle
    #: hinge's distance curvature: GN alone misses that sliding around a sphere obstacle gains clearance)
    curvature: np.ndarray | None = None
    #: for a pair term's d/dq_t rows: the mixed part r · ∂²r/∂q_t∂q_{t+1} (P, n, n)
    cross: np.ndarray | None = None
    _ranks: tuple | None = field(default=None, init=False, repr=False, compare=False)  # cache of ranks()

    def dense(self) -> np.ndarray:
        """The full (K, rows, n) array."""
        out = np.zeros(self.shape)
        out[self.slots, self.rows] = self.values
        return out

    def scaled(self, factor: float, curvature: float | None = None, cross: float | None = None) -> "SparseRows":
        """factor · J with the same structure; the curvature scaled by ``curvature`` (default factor²) and, when
        ``cross`` is given, also kept as the mixed part scaled by ``cross``."""
        c = self.curvature
        return SparseRows(self.slots, self.rows, factor * self.values, self.shape,
                          None if c is None else (factor**2 if curvature is None else curvature) * c,
                          None if c is None or cross is None else cross * c)

    def ranks(self) -> tuple[np.ndarray, int]:
        """Each nonzero row's position among its slot's rows (in the given order) and the most rows any slot
        has: the layout of :meth:`by_slot` (a function of ``slots`` only, so Jacobians of equal sparsity agree)."""
        if self._ranks is not None:
            return self._ranks
        K, P = self.shape[0], len(self.slots)
        if P == 0:
            self._ranks = (np.zeros(0, dtype=np.intp), 0)
            return self._ranks
        counts = np.bincount(self.slots, minlength=K)
        order = np.argsort(self.slots, kind="stable")
        starts = np.cumsum(counts) - counts
        rank = np.empty(P, dtype=np.intp)
        rank[order] = np.arange(P) - starts[self.slots[order]]
        self._ranks = (rank, int(counts.max()))
        return self._ranks

    def by_slot(self, values: np.ndarray | None = None) -> np.ndarray:
        """The nonzero rows grouped per slot, zero-padded: (K, m, ...) with m the most rows any slot has
        (``values`` default: the Jacobian rows; else any (P, ...) array in the same order, e.g. residuals)."""
        values = self.values if values is None else values
        rank, m = self.ranks()
        out = np.zeros((self.shape[0], m) + values.shape[1:])
        out[self.slots, rank] = values
        return out

    def gram(self, r_block: np.ndarray, curvature: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """JᵀJ (K, n, n) (plus the rows' second-order part when they carry one and ``curvature``) and Jᵀr (K, n) of
        these rows for their residual block r (K, rows): batched products over the per-slot grouping (np.add.at over
        the P outer products was 10–30× slower)."""
        return self.gram_values(r_block[self.slots, self.rows], curvature)

    def gram_values(self, values: np.ndarray, curvature: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`gram` from the residual at these rows only (``values`` (P,), in the rows' order)."""
        D = self.by_slot()
        DT = np.swapaxes(D, 1, 2)
        G = DT @ D
        if curvature and self.curvature is not None and len(self.slots):
            self._add_per_slot(G, self.curvature)
        return G, (DT @ self.by_slot(values)[..., None])[..., 0]

    def _add_per_slot(self, out: np.ndarray, values: np.ndarray) -> None:
        """out[slot] += Σ of the (P, ...) ``values`` of that slot's rows: one sort and ``np.add.reduceat`` (summing the
        zero-padded per-slot layout of :meth:`by_slot` cost a tenth of a linearisation on pouring)."""
        order = np.argsort(self.slots, kind="stable")
        ks = self.slots[order]
        starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
        out[ks[starts]] += np.add.reduceat(values[order], starts, axis=0)

    def cross_gram(self, other: "SparseRows", curvature: bool = True) -> np.ndarray:
        """Σ_rows J_rowᵀ other_row (K, n, n) for a Jacobian of the same nonzero rows (same slots, same order), plus
        the mixed second-order part these rows carry (when ``curvature``)."""
        G = np.swapaxes(self.by_slot(), 1, 2) @ other.by_slot()
        if curvature and self.cross is not None and len(self.slots):
            self._add_per_slot(G, self.cross)
        return G

    def rmatvec(self, y_block: np.ndarray) -> np.ndarray:
        """Jᵀ y (K, n) of these rows for y (K, rows)."""
        return (np.swapaxes(self.by_slot(), 1, 2) @ self.by_slot(y_block[self.slots, self.rows])[..., None])[..., 0]


@dataclass
class SliceContext:
    """Quantities shared by every slice term at K evaluated slices (FK computed once)."""

    Q: np.ndarray  # (K, n)
    idx: np.ndarray  # (K,) slice indices
    kin: object  # dbnimit.inference.kinematics.KinState (with sphere centres when a term needs them)
    jacobians: bool = True  # False: only the residual is used (a term may skip its Jacobian work)
    sparse: bool = False  # True: a term may return its Jacobian as SparseRows
    sparse_residual: bool = False  # True: a term may return its residual as SparseResidual

    @property
    def centers(self) -> np.ndarray | None:
        """Collision-sphere centres (K, S, D), or None when no term asked for spheres."""
        return self.kin.centers

    def sphere_jacobians(self, rows: np.ndarray, spheres: np.ndarray) -> np.ndarray:
        """d centre / d q (P, D, n) of sphere ``spheres[i]`` at evaluated slice ``rows[i]``."""
        return self.kin.sphere_jacobians(rows, spheres)


@dataclass
class PairContext:
    """Consecutive pairs (q_a, q_b) = (q_t, q_{t+1}) at K pair indices t; ``at(tau)`` evaluates (once) the
    kinematics of the interpolated configurations (1 − τ) q_a + τ q_b."""

    Qa: np.ndarray  # (K, n)
    Qb: np.ndarray  # (K, n)
    idx: np.ndarray  # (K,) pair index t (the pair t, t+1)
    evaluate: Callable[[np.ndarray], object]  # Q (K, n) -> SliceContext-like with spheres
    _cache: dict = field(default_factory=dict)  # tau -> SliceContext (prefilled by the problem)
    jacobians: bool = True  # as SliceContext.jacobians: False when only the residual is used
    sparse: bool = False  # as SliceContext.sparse: a term may return its Jacobians as SparseRows
    sparse_residual: bool = False  # as SliceContext.sparse_residual: a term may return its residual as SparseResidual

    #: Every interpolated configuration the problem evaluated in one batch, τ-major: (sorted τ, their SliceContext)
    batched: tuple[tuple[float, ...], SliceContext] | None = None

    def at(self, tau: float) -> SliceContext:
        """The context of the configurations a fraction ``tau`` of the way from q_a to q_b."""
        key = float(tau)
        if key not in self._cache:
            self._cache[key] = self.evaluate((1.0 - key) * self.Qa + key * self.Qb)
        return self._cache[key]

    def at_all(self, taus) -> SliceContext | None:
        """One context over the configurations of every τ in ``taus`` (τ-major: τ_1's K pairs, then τ_2's …),
        so a term evaluates them in one call; None when they were not evaluated as one consecutive block."""
        if self.batched is None:
            return None
        evaluated, ctx = self.batched
        taus = tuple(float(t) for t in taus)
        if not taus or taus[0] not in evaluated:
            return None
        first = evaluated.index(taus[0])
        if evaluated[first:first + len(taus)] != taus:
            return None
        if len(taus) == len(evaluated):
            return ctx
        K = len(self.Qa)
        lo, hi = first * K, (first + len(taus)) * K
        return SliceContext(Q=ctx.Q[lo:hi], idx=ctx.idx[lo:hi], kin=ctx.kin.take(lo, hi), jacobians=ctx.jacobians,
                            sparse=ctx.sparse, sparse_residual=ctx.sparse_residual)


@dataclass
class SliceTerm:
    """Nonlinear whitened rows of one slice: ``evaluate(ctx) -> (r (K, rows), J (K, rows, n))`` (r a
    :class:`SparseResidual` and J :class:`SparseRows` where the context allows it and the term keeps them sparse).

    ``groups`` maps a constraint label (e.g. ``"task:mug"``) to its rows, for per-constraint
    residuals in the Plan; ``needs_spheres`` asks the context for collision-sphere centres.
    """

    name: str
    rows: int
    evaluate: Callable[[SliceContext], tuple[np.ndarray, np.ndarray]]
    groups: dict[str, slice] = field(default_factory=dict)
    needs_spheres: bool = False


@dataclass
class PairTerm:
    """Nonlinear whitened rows of consecutive pairs: ``evaluate(pctx) -> (r (K, rows), Ja, Jb (K, rows, n))``,
    Ja = ∂r/∂q_t and Jb = ∂r/∂q_{t+1}; ``groups`` as for :class:`SliceTerm` (rows per pair)."""

    name: str
    rows: int
    evaluate: Callable[[PairContext], tuple[np.ndarray, np.ndarray, np.ndarray]]
    groups: dict[str, slice] = field(default_factory=dict)
    fractions: tuple[float, ...] = ()  # the τ the term will ask ``at`` for (evaluated with the slices' FK)


@dataclass
class PriorTerm:
    """Linear prior q_t ~ N(mean, diag(sigma²)) at slices ``idx``."""

    name: str
    idx: np.ndarray  # (K,)
    mean: np.ndarray  # (K, n)
    sigma: np.ndarray  # (K, n)

    def residual(self, Q: np.ndarray) -> np.ndarray:
        """Whitened rows (K, n)."""
        return (Q[self.idx] - self.mean) / self.sigma


@dataclass
class GraphTerm:
    """Factors written in gtsam's own terms (native or CustomFactor), for the gtsam engines only (``solver: gtsam``
    and the incremental method): ``make(key)`` returns gtsam factors over the keys ``key(t)`` of q_t. Their error is
    part of the shared NLL (gtsam evaluates it); the numpy engine refuses a problem holding one (docs/new_factor.md)."""

    name: str
    make: Callable[[Callable[[int], int]], list]

    def factors(self) -> list:
        """The gtsam factors of the term, over the inference's keys of q_t."""
        from dbnimit.inference.keys import q_key

        return list(self.make(q_key))


@dataclass
class DifferenceTerm:
    """Linear smoothness q_{t+1} − q_t ~ N(0, diag(sigma_t²)), t = 0 … L−2."""

    name: str
    sigma: np.ndarray  # (L-1, n)

    def residual(self, Q: np.ndarray) -> np.ndarray:
        """Whitened rows (L-1, n)."""
        return (Q[1:] - Q[:-1]) / self.sigma
