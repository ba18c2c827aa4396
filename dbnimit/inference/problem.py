"""The reproduction problem: everything the factors need, as plain arrays over L time slices.

A :class:`Problem` is built either from plain arrays (:func:`make_problem`) or from a Skill, a
Scene and a robot (:func:`from_skill`, the one adapter between the learning and the inference).
Its terms come from the factor types named in ``settings.factors`` (:mod:`dbnimit.factors`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from .. import factors as factor_registry
from ..errors import ConfigError, SceneError
from ..factors import (DifferenceTerm, GraphTerm, PairContext, PairTerm, PriorTerm, SliceContext, SliceTerm,
                       SparseResidual, SparseRows)
from ..factors._so3 import log_map
from .kinematics import ChainKinematics, PointKinematics
from .obstacles import ObstacleData, make_obstacle
from .pairwise_sum import sparse_sum
from .settings import InferenceSettings
from .start_model import blended_mean, ramped_variance, start_weights

__all__ = ["RelationData", "ObstacleData", "Problem", "ResidualBlocks", "StackedJacobian", "StackedResidual",
           "make_problem", "make_obstacle"]


@dataclass
class RelationData:
    """One task constraint with the object pose it refers to at every slice (conditioned on z)."""

    label: str
    object: str
    frame: str  # "world" | "object"
    dims: str  # "position" | "pose"
    mean: np.ndarray  # (L, d)
    var: np.ndarray  # (L, d)
    obj_p: np.ndarray  # (L, D)
    obj_R: np.ndarray  # (L, D, D)
    rot_mean_R: np.ndarray | None = None  # (L, 3, 3) mean relative rotation (pose relations)
    static: bool = True  # the referenced object pose is the same at every slice
    obs_sigma: float = 0.005


class StackedJacobian:
    """The Jacobian (K, rows, n) of several stacked terms, each part dense or :class:`SparseRows`;
    the products the solvers need without forming the mostly-zero obstacle rows."""

    def __init__(self, K: int, n: int, parts: list[tuple[int, np.ndarray | SparseRows]]) -> None:
        self.K, self.n, self.parts = K, n, parts
        self.rows = sum(p.shape[1] for _, p in parts)

    def dense(self) -> np.ndarray:
        """The full (K, rows, n) array."""
        return np.concatenate([p.dense() if isinstance(p, SparseRows) else p for _, p in self.parts], axis=1) \
            if self.parts else np.zeros((self.K, 0, self.n))

    def gram(self, r: "np.ndarray | StackedResidual", curvature: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """JᵀJ (K, n, n) (plus the rows' second-order part where they carry one and ``curvature``) and Jᵀr (K, n)
        for the stacked residual r (K, rows), dense or a :class:`StackedResidual` of the same terms."""
        G, g = np.zeros((self.K, self.n, self.n)), np.zeros((self.K, self.n))
        stacked = isinstance(r, StackedResidual)
        for off, p in self.parts:
            if isinstance(p, SparseRows):
                values = r.at(off, p.shape[1], p.slots, p.rows) if stacked else r[p.slots, off + p.rows]
                Gp, gp = p.gram_values(values, curvature)
                G += Gp
                g += gp
            elif p.shape[1]:
                pT = np.swapaxes(p, 1, 2)
                G += pT @ p
                block = r.block(off, p.shape[1]) if stacked else r[:, off:off + p.shape[1]]
                g += (pT @ block[..., None])[..., 0]
        return G, g

    def matvec(self, V: np.ndarray) -> np.ndarray:
        """J V (K, rows) for V (K, n)."""
        out = np.zeros((self.K, self.rows))
        for off, p in self.parts:
            if isinstance(p, SparseRows):
                out[p.slots, off + p.rows] = np.einsum("pn,pn->p", p.values, V[p.slots])
            elif p.shape[1]:
                out[:, off:off + p.shape[1]] = (p @ V[:, :, None])[..., 0]
        return out

    def rmatvec(self, y: np.ndarray) -> np.ndarray:
        """Jᵀ y (K, n) for y (K, rows)."""
        out = np.zeros((self.K, self.n))
        for off, p in self.parts:
            if isinstance(p, SparseRows):
                out += p.rmatvec(y[:, off:off + p.shape[1]])
            elif p.shape[1]:
                out += (np.swapaxes(p, 1, 2) @ y[:, off:off + p.shape[1], None])[..., 0]
        return out

    def cross_gram(self, other: "StackedJacobian", curvature: bool = True) -> np.ndarray:
        """Σ_rows J_rowᵀ other_row (K, n, n) for a Jacobian of the same rows and sparsity (pair terms' Ja, Jb), plus
        the mixed second-order part where the rows carry one and ``curvature``."""
        G = np.zeros((self.K, self.n, other.n))
        for (_, a), (_, b) in zip(self.parts, other.parts):
            if isinstance(a, SparseRows):
                G += a.cross_gram(b, curvature)
            elif a.shape[1]:
                G += np.swapaxes(a, 1, 2) @ b
        return G


def _stack_jacobians(parts: list, K: int, n: int, sparse: bool):
    """Concatenate term Jacobians: a StackedJacobian when ``sparse``, else one dense array."""
    if sparse:
        offsets = np.cumsum([0] + [p.shape[1] for p in parts[:-1]]) if parts else []
        return StackedJacobian(K, n, list(zip((int(o) for o in offsets), parts)))
    if not parts:
        return np.zeros((K, 0, n))
    return np.concatenate([p.dense() if isinstance(p, SparseRows) else p for p in parts], axis=1)


DENSE_SUM = 262_144
"""Entries of a stacked residual up to which its sum of squares forms the dense array (cheaper there than the sparse sum:
 on the column scene's 99 × 998 pair rows about half the time; with 50 obstacles, 99 × 12 400 rows, about 4 ms against 0.3)."""


class StackedResidual:
    """The residual (K, rows) of several stacked terms, each part dense (K, w) or :class:`SparseResidual`: the sums of
    squares and the per-group norms the cost, the NLL and the normal equations need without forming the
    mostly-zero obstacle rows (:meth:`dense` forms them on request)."""

    def __init__(self, K: int, parts: list[tuple[int, np.ndarray | SparseResidual]]) -> None:
        self.K, self.parts = K, parts
        self.rows = sum(p.shape[1] for _, p in parts)

    @classmethod
    def of(cls, parts: list, K: int) -> "StackedResidual":
        """The stack of term residuals ``parts`` in order (each at the next offset)."""
        offsets = np.cumsum([0] + [p.shape[1] for p in parts[:-1]]) if parts else []
        return cls(K, list(zip((int(o) for o in offsets), parts)))

    @property
    def shape(self) -> tuple[int, int]:
        """(K, rows), as the dense array's."""
        return (self.K, self.rows)

    def dense(self) -> np.ndarray:
        """The full (K, rows) array."""
        if not self.parts:
            return np.zeros((self.K, 0))
        return np.concatenate([p.dense() if isinstance(p, SparseResidual) else p for _, p in self.parts], axis=1)

    def sumsq(self) -> float:
        """Σ r² over every row, bit for bit ``np.sum(self.dense() ** 2)`` (the optimisers decide on cost differences
        near the last bits: a sum in another order moved plans): below :data:`DENSE_SUM` entries that sum itself,
        above it :func:`.pairwise_sum.sparse_sum` over the nonzero entries."""
        W = self.rows
        if self.K * W <= DENSE_SUM or not any(isinstance(p, SparseResidual) for _, p in self.parts):
            return float(np.sum(self.dense() ** 2))
        positions, values = [], []
        for off, p in self.parts:
            if isinstance(p, SparseResidual):
                positions.append(p.slots.astype(np.int64) * W + (off + p.rows))
                values.append(p.values)
            elif p.shape[1]:
                positions.append((np.arange(self.K, dtype=np.int64)[:, None] * W + (off + np.arange(p.shape[1])))
                                 .ravel())
                values.append(p.ravel())
        v = np.concatenate(values)
        return sparse_sum(self.K * W, np.concatenate(positions), v * v)

    def slot_sumsq(self) -> np.ndarray:
        """Σ r² per evaluated configuration (K,)."""
        out = np.zeros(self.K)
        for _, p in self.parts:
            if isinstance(p, SparseResidual):
                out += np.bincount(p.slots, weights=p.values * p.values, minlength=self.K)
            elif p.shape[1]:
                out += np.einsum("km,km->k", p, p)
        return out

    def group_sumsq(self, rows: slice) -> np.ndarray:
        """Σ r² per configuration (K,) over the stacked rows ``rows`` (a constraint's group, :meth:`Problem.groups`)."""
        start, stop, step = rows.indices(self.rows)
        out = np.zeros(self.K)
        for off, p in self.parts:
            width = p.shape[1]
            lo, hi = max(start, off), min(stop, off + width)
            if lo >= hi:
                continue
            first = lo + (start - lo) % step  # the group's first row in this part
            if first >= hi:
                continue
            if isinstance(p, SparseResidual):
                row = p.rows + off
                on = (row >= first) & (row < hi) & ((row - first) % step == 0)
                out += np.bincount(p.slots[on], weights=p.values[on] ** 2, minlength=self.K)
            else:
                block = p[:, first - off:hi - off:step]
                out += np.einsum("km,km->k", block, block)
        return out

    def _part(self, off: int, width: int):
        for o, p in self.parts:
            if o == off and p.shape[1] == width:
                return p
        return None

    def at(self, off: int, width: int, slots: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Values at entries (slots[i], off + rows[i]) of the term whose rows start at ``off`` (``width`` rows)."""
        p = self._part(off, width)
        if p is None:
            return self.dense()[slots, off + rows]
        return p.at(slots, rows) if isinstance(p, SparseResidual) else p[slots, rows]

    def block(self, off: int, width: int) -> np.ndarray:
        """The dense rows [off, off + width) (K, width)."""
        p = self._part(off, width)
        if p is None:
            return self.dense()[:, off:off + width]
        return p.dense() if isinstance(p, SparseResidual) else p

    def with_values(self, off: int, width: int, slots: np.ndarray, rows: np.ndarray, values: np.ndarray
                    ) -> "StackedResidual":
        """The same stack with the term at ``off`` (``width`` rows) set to ``values`` at entries (slots[i], rows[i]) (a
        new part; the others shared): sparse when the term's part is sparse at exactly those entries."""
        out = []
        for o, p in self.parts:
            if o == off and p.shape[1] == width:
                if isinstance(p, SparseResidual) and len(p.slots) == len(slots) and np.array_equal(p.slots, slots) \
                        and np.array_equal(p.rows, rows):
                    p = SparseResidual(p.slots, p.rows, np.asarray(values, dtype=float), p.shape)
                else:
                    p = p.dense() if isinstance(p, SparseResidual) else p.copy()
                    p[slots, rows] = values
            out.append((o, p))
        return StackedResidual(self.K, out)


class ResidualBlocks:
    """Every nonlinear row of a set of slices and pairs from one batched FK (J* None when not asked for): the rows as
    :class:`StackedResidual` (``rows``, ``pair_rows``; obstacle rows sparse), dense on request (``r``, ``rp``)."""

    def __init__(self, rows: StackedResidual, J, pair_rows: StackedResidual, Ja, Jb) -> None:
        self.rows, self.J, self.pair_rows, self.Ja, self.Jb = rows, J, pair_rows, Ja, Jb
        self._dense: dict[str, np.ndarray] = {}

    @property
    def r(self) -> np.ndarray:
        """(K, rows) slice rows, dense (formed once)."""
        if "r" not in self._dense:
            self._dense["r"] = self.rows.dense()
        return self._dense["r"]

    @property
    def rp(self) -> np.ndarray:
        """(P, pair_rows) pair rows, dense (formed once)."""
        if "rp" not in self._dense:
            self._dense["rp"] = self.pair_rows.dense()
        return self._dense["rp"]


@dataclass
class Problem:
    """Per-slice data of a reproduction and the factor terms built from it."""

    kin: ChainKinematics | PointKinematics
    t: np.ndarray  # (L,) seconds
    relations: list[RelationData]
    joint_mean: np.ndarray | None
    joint_var: np.ndarray | None
    obstacles: list[ObstacleData]
    start_q: np.ndarray | None
    default_start: np.ndarray
    settings: InferenceSettings
    grasp: np.ndarray | None = None  # (L,) probability that the gripper is closed (the skill's learned grasp)
    #: (L, S) bool: which collision spheres act at each slice (the gripper's state, a carried object while held:
    #: :mod:`.carried`); None: every sphere at every slice
    sphere_active: np.ndarray | None = None
    carried: tuple | None = None  # (object name, first held slice, number of its spheres) when the tool carries one
    #: half extents (D,) of the task's bodies by name (the task file's sizes), for factors that need an object's size
    body_halves: dict = field(default_factory=dict)
    slice_terms: list[SliceTerm] = field(default_factory=list)
    pair_terms: list[PairTerm] = field(default_factory=list)
    prior_terms: list[PriorTerm] = field(default_factory=list)
    difference_terms: list[DifferenceTerm] = field(default_factory=list)
    graph_terms: list[GraphTerm] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.build_terms()

    @property
    def L(self) -> int:
        """Number of time slices."""
        return len(self.t)

    @property
    def n(self) -> int:
        """Dimension of q_t."""
        return self.kin.n

    @property
    def rows(self) -> int:
        """Rows of the stacked per-slice (FK-dependent) residual."""
        return sum(term.rows for term in self.slice_terms)

    @property
    def pair_rows(self) -> int:
        """Rows of the stacked per-pair (q_t, q_{t+1}) residual."""
        return sum(term.rows for term in self.pair_terms)

    def build_terms(self) -> None:
        """(Re)build the terms of every factor type in settings.factors."""
        self.slice_terms, self.pair_terms, self.prior_terms, self.difference_terms = [], [], [], []
        self.graph_terms = []
        #: ids of the terms whose rows are requests the verdict judges (factor module ``JUDGED``, default True:
        #: :mod:`.requests`)
        self.request_ids: set[int] = set()
        for name in self.settings.factors:
            module = factor_registry.get(name)
            for term in module.build(self):
                if getattr(module, "JUDGED", True):
                    self.request_ids.add(id(term))
                if isinstance(term, SliceTerm):
                    self.slice_terms.append(term)
                elif isinstance(term, PairTerm):
                    self.pair_terms.append(term)
                elif isinstance(term, PriorTerm):
                    self.prior_terms.append(term)
                elif isinstance(term, DifferenceTerm):
                    self.difference_terms.append(term)
                elif isinstance(term, GraphTerm):
                    self.graph_terms.append(term)
                else:
                    raise ConfigError(f"factor type {name!r}: build() returned {type(term).__name__}; expected a term")
        self.needs_spheres = any(term.needs_spheres for term in self.slice_terms)

    def active_spheres(self, idx) -> np.ndarray | None:
        """(K, S) bool: the spheres that act at slices ``idx`` (None: all of them, everywhere)."""
        if self.sphere_active is None:
            return None
        return self.sphere_active[np.asarray(idx, dtype=int)]

    def active_between(self, idx) -> np.ndarray | None:
        """(K, S) bool: the spheres that act between slices ``idx`` and ``idx + 1`` (at either end)."""
        if self.sphere_active is None:
            return None
        idx = np.asarray(idx, dtype=int)
        return self.sphere_active[idx] | self.sphere_active[np.minimum(idx + 1, self.L - 1)]

    def groups(self) -> dict[str, slice]:
        """Constraint label → rows of the stacked per-slice residual (e.g. 'task:mug', 'obstacle:box0')."""
        return _stacked_groups(self.slice_terms)

    def pair_groups(self) -> dict[str, slice]:
        """Constraint label → rows of the stacked per-pair residual (e.g. 'obstacle_between:box0')."""
        return _stacked_groups(self.pair_terms)

    def context(self, Q: np.ndarray, idx: np.ndarray | None = None, spheres: bool | None = None) -> SliceContext:
        """FK (and sphere centres when needed) of configurations ``Q`` (K, n) at slices ``idx``."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        idx = np.arange(len(Q)) if idx is None else np.asarray(idx)
        return SliceContext(Q=Q, idx=idx, kin=self.kin.evaluate(Q, spheres=self.needs_spheres if spheres is None
                                                                 else spheres))

    def pair_residuals(self, Qa: np.ndarray, Qb: np.ndarray, idx: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stacked whitened pair residual (K, pair_rows) and Jacobians wrt q_t and q_{t+1} (K, pair_rows, n)
        of the pairs (Qa[k], Qb[k]) at pair indices ``idx`` (default 0 … K−1)."""
        Qa = np.atleast_2d(np.asarray(Qa, dtype=float))
        Qb = np.atleast_2d(np.asarray(Qb, dtype=float))
        idx = np.arange(len(Qa)) if idx is None else np.asarray(idx)
        K = len(idx)
        if not self.pair_terms:
            return np.zeros((K, 0)), np.zeros((K, 0, self.n)), np.zeros((K, 0, self.n))
        pctx = PairContext(Qa, Qb, idx, lambda Q: self.context(Q, idx, spheres=True))
        parts = [term.evaluate(pctx) for term in self.pair_terms]
        return tuple(np.concatenate([p[i] for p in parts], axis=1) for i in range(3))

    def residual_blocks(self, Q: np.ndarray, idx: np.ndarray | None = None, Qa: np.ndarray | None = None,
                        Qb: np.ndarray | None = None, pair_idx: np.ndarray | None = None,
                        jacobians: bool = True, sparse: bool = False) -> ResidualBlocks:
        """Slice rows of ``Q`` (K, n) at slices ``idx`` and pair rows of (Qa, Qb) (P, n) at pairs ``pair_idx``,
        with ONE kinematics evaluation for the slices and every interpolated configuration the pair
        terms ask for. ``Qa`` None: the consecutive pairs of ``Q`` (a whole trajectory). The rows are
        :class:`StackedResidual` (``rows``, ``pair_rows``: obstacle rows kept sparse; ``r``, ``rp`` dense on request);
        with ``sparse`` the Jacobians are :class:`StackedJacobian` (obstacle rows kept sparse), else dense arrays."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        K = len(Q)
        idx = np.arange(K) if idx is None else np.asarray(idx)
        trajectory = Qa is None
        if trajectory:
            Qa, Qb, pair_idx = Q[:-1], Q[1:], idx[:-1]
        Qa, Qb = np.atleast_2d(np.asarray(Qa, dtype=float)), np.atleast_2d(np.asarray(Qb, dtype=float))
        P = len(Qa) if self.pair_terms else 0
        pair_idx = np.arange(P) if pair_idx is None else np.asarray(pair_idx)
        taus = sorted({tau for term in self.pair_terms for tau in term.fractions}) if P else []
        # on a whole trajectory τ = 0 and 1 are the slices themselves: served from the slices' kinematics
        ends = [tau for tau in taus if trajectory and tau in (0.0, 1.0)]
        interior = [tau for tau in taus if tau not in ends]
        configs = [Q] + [(1.0 - tau) * Qa + tau * Qb for tau in interior]
        evaluated = np.concatenate(configs) if len(configs) > 1 else Q
        kin = self.kin.evaluate(evaluated, spheres=self.needs_spheres or bool(taus))
        n = self.n
        # residuals sparse wherever a term keeps them so (the obstacle hinges): StackedResidual, dense on request
        flags = dict(jacobians=jacobians, sparse=sparse, sparse_residual=True)
        ctx = SliceContext(Q=Q, idx=idx, kin=kin.take(0, K) if interior else kin, **flags)
        parts = [term.evaluate(ctx) for term in self.slice_terms]
        r = StackedResidual.of([p[0] for p in parts], K)
        J = _stack_jacobians([p[1] for p in parts], K, n, sparse) if jacobians else None
        if P:
            cache = {tau: SliceContext(Q=configs[1 + k], idx=pair_idx, kin=kin.take(K + k * P, K + (k + 1) * P),
                                       **flags) for k, tau in enumerate(interior)}
            for tau in ends:
                lo = 0 if tau == 0.0 else 1
                cache[tau] = SliceContext(Q=Q[lo:lo + P], idx=pair_idx, kin=kin.take(lo, lo + P), **flags)
            pctx = PairContext(Qa, Qb, pair_idx, lambda Qi: self.context(Qi, pair_idx, spheres=True), cache, **flags)
            # the interior configurations as one τ-major block (a term may evaluate all its τ in one call)
            pctx.batched = (tuple(float(t) for t in interior),
                            SliceContext(Q=evaluated[K:], idx=np.tile(pair_idx, len(interior)),
                                         kin=kin.take(K, K + len(interior) * P), **flags))
            parts = [term.evaluate(pctx) for term in self.pair_terms]
            rp = StackedResidual.of([p[0] for p in parts], P)
            Ja = _stack_jacobians([p[1] for p in parts], P, n, sparse) if jacobians else None
            Jb = _stack_jacobians([p[2] for p in parts], P, n, sparse) if jacobians else None
        else:
            P = len(Qa) if Qa.size else 0
            rp = StackedResidual(P, [])
            Ja = Jb = _stack_jacobians([], P, n, sparse) if jacobians else None
        return ResidualBlocks(r, J, rp, Ja, Jb)

    def trajectory_pair_residuals(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`pair_residuals` of every consecutive pair of a trajectory ``Q`` (L, n): (L−1, pair_rows) …"""
        Q = np.asarray(Q, dtype=float)
        return self.pair_residuals(Q[:-1], Q[1:], np.arange(len(Q) - 1))

    def slice_residuals(self, Q: np.ndarray, idx: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Stacked whitened per-slice residual (K, rows) and Jacobian (K, rows, n), all slices at once."""
        ctx = self.context(Q, idx)
        K = len(ctx.idx)
        if not self.slice_terms:
            return np.zeros((K, 0)), np.zeros((K, 0, self.n))
        parts = [term.evaluate(ctx) for term in self.slice_terms]
        r = np.concatenate([p[0] for p in parts], axis=1)
        J = np.concatenate([p[1] for p in parts], axis=1)
        assert r.shape == (K, self.rows) and J.shape == (K, self.rows, self.n), (r.shape, J.shape)
        return r, J

    def with_obstacles(self, obstacles: list[ObstacleData]) -> "Problem":
        """The same problem with another obstacle list (terms rebuilt)."""
        return replace(self, obstacles=list(obstacles))

    def with_object_position(self, name: str, position: np.ndarray, from_slice: int = 0) -> "Problem":
        """The same problem with object ``name`` observed at ``position`` from slice ``from_slice`` on."""
        if not any(rel.object == name for rel in self.relations):
            raise SceneError(f"scene: objects: no relation refers to {name!r}")
        rels = []
        for rel in self.relations:
            if rel.object == name:
                obj_p = rel.obj_p.copy()
                obj_p[from_slice:] = np.asarray(position, dtype=float)
                rel = replace(rel, obj_p=obj_p, static=bool(np.all(obj_p == obj_p[0])))
            rels.append(rel)
        return replace(self, relations=rels)

    def tail(self, start: int, q_start: np.ndarray) -> "Problem":
        """The remaining horizon [start, L) with ``q_start`` observed at its first slice: what replanning solves
        (the slices before ``start`` are executed and never move; no start ramp — the robot is already on the
        learned motion). Per-slice data (relations, joint constraints, the grasp signal) are cut to the tail."""
        start = int(start)
        if not 0 <= start < self.L:
            raise ConfigError(f"Problem.tail: start = {start}; expected 0 … {self.L - 1}")
        cut = slice(start, None)
        rels = [replace(rel, mean=rel.mean[cut], var=rel.var[cut], obj_p=rel.obj_p[cut], obj_R=rel.obj_R[cut],
                        rot_mean_R=None if rel.rot_mean_R is None else rel.rot_mean_R[cut]) for rel in self.relations]
        return Problem(self.kin, self.t[cut], rels, None if self.joint_mean is None else self.joint_mean[cut],
                       None if self.joint_var is None else self.joint_var[cut], list(self.obstacles),
                       np.asarray(q_start, dtype=float), self.default_start, self.settings,
                       None if self.grasp is None else self.grasp[cut],
                       None if self.sphere_active is None else self.sphere_active[cut], self.carried,
                       body_halves=self.body_halves)

    def with_obstacle(self, obstacle) -> "Problem":
        """The problem with one more obstacle (an ObstacleData, Sphere/Box or dict)."""
        label = f"obstacle{len(self.obstacles)}"
        obs = obstacle if isinstance(obstacle, ObstacleData) else make_obstacle(obstacle, self.kin.dim, label)
        return self.with_obstacles([*self.obstacles, obs])


def _stacked_groups(terms) -> dict[str, slice]:
    out, start = {}, 0
    for term in terms:
        for label, s in term.groups.items():
            out[label] = slice(start + s.start, start + s.stop, s.step)
        start += term.rows
    return out


def _as_track(value, L: int, width: int, field_name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape == (width,):
        arr = np.broadcast_to(arr, (L, width)).copy()
    if arr.shape != (L, width):
        raise ConfigError(f"{field_name}: expected shape ({L}, {width}) or ({width},), got {arr.shape}")
    return arr


def make_problem(kin, t, relations=(), joint_mean=None, joint_var=None, obstacles=(), start_q=None,
                 settings: InferenceSettings | None = None, grasp=None, body_halves=None) -> Problem:
    """A Problem from plain arrays (``grasp`` (L,): probability that the gripper is closed, for the factors that act
    while it holds the object; ``body_halves``: the task's bodies' half extents by name).

    ``relations`` are dicts with keys object, mean (L, d), var (L, d), obj_p (D,) or (L, D) and
    optionally frame ("world"), dims ("position"), obj_R (D, D) or (L, D, D), rot_mean (L, 4) xyzw,
    label, obs_sigma. Obstacles are ObstacleData or Sphere/Box-likes.
    """
    settings = settings or InferenceSettings()
    t = np.asarray(t, dtype=float).reshape(-1)
    L, D, n = len(t), kin.dim, kin.n
    rels = []
    for i, spec in enumerate(relations):
        if isinstance(spec, RelationData):
            rels.append(spec)
            continue
        where = f"relations[{i}]"
        frame, dims = spec.get("frame", "world"), spec.get("dims", "position")
        if frame not in ("world", "object"):
            raise ConfigError(f"{where}.frame = {frame!r}; expected 'world' or 'object'")
        if dims not in ("position", "pose"):
            raise ConfigError(f"{where}.dims = {dims!r}; expected 'position' or 'pose'")
        if dims == "pose" and (kin.point or D != 3):
            raise ConfigError(f"{where}.dims = 'pose': orientation constraints need a 3-D robot, not point mode")
        d = D + (3 if dims == "pose" else 0)
        mean = _as_track(spec["mean"], L, d, f"{where}.mean")
        var = _as_track(spec["var"], L, d, f"{where}.var")
        obj_p = _as_track(spec["obj_p"], L, D, f"{where} object position")
        obj_R = np.asarray(spec.get("obj_R", np.eye(D)), dtype=float)
        if obj_R.shape == (D, D):
            obj_R = np.broadcast_to(obj_R, (L, D, D)).copy()
        if obj_R.shape != (L, D, D):
            raise ConfigError(f"{where} object rotation: expected ({D}, {D}) or ({L}, {D}, {D}), got {obj_R.shape}")
        rot_R = None
        if dims == "pose":
            rm = spec.get("rot_mean")
            rot_R = np.broadcast_to(np.eye(3), (L, 3, 3)).copy() if rm is None else \
                Rotation.from_quat(_as_track(rm, L, 4, f"{where}.rot_mean")).as_matrix()
        static = bool(np.allclose(obj_p, obj_p[0]) and np.allclose(obj_R, obj_R[0]))
        rels.append(RelationData(
            label=spec.get("label", spec["object"]), object=spec["object"], frame=frame, dims=dims,
            mean=mean, var=var, obj_p=obj_p, obj_R=obj_R, rot_mean_R=rot_R, static=static,
            obs_sigma=float(spec.get("obs_sigma", settings.observation_sigma)),
        ))
    if joint_mean is not None:
        joint_mean = np.asarray(joint_mean, dtype=float)
        joint_var = np.asarray(joint_var, dtype=float)
        if joint_mean.ndim != 2 or joint_mean.shape[1] != n:
            raise ConfigError(
                f"skill.joints.mean: expected {n} joints per slice for robot {kin.name!r}, got shape {joint_mean.shape}"
            )
        if joint_mean.shape != (L, n) or joint_var.shape != (L, n):
            raise ConfigError(f"skill.joints: expected mean and var of shape ({L}, {n}), got "
                              f"{joint_mean.shape} and {joint_var.shape}")
    obs = [o if isinstance(o, ObstacleData) else make_obstacle(o, D, f"obstacle{j}") for j, o in enumerate(obstacles)]
    if start_q is not None:
        start_q = np.asarray(start_q, dtype=float).reshape(-1)
        if start_q.shape != (n,):
            raise SceneError(f"scene.start_q: expected {n} values for robot {kin.name!r}, got {start_q.shape[0]}")
    if start_q is not None and settings.start_ramp > 0:
        rels, joint_mean, joint_var = _join_from_start(kin, t, rels, joint_mean, joint_var, start_q, settings.start_ramp,
                                                       settings.success_sigmas)
    lower, upper = kin.lower, kin.upper
    finite = np.isfinite(lower) & np.isfinite(upper)
    default_start = np.where(finite, 0.5 * (np.where(finite, lower, 0.0) + np.where(finite, upper, 0.0)), 0.0)
    if grasp is not None:
        grasp = np.asarray(grasp, dtype=float).reshape(-1)
        if grasp.shape != (L,):
            raise ConfigError(f"skill.grasp: expected one grasp probability per slice ({L}), got {grasp.shape[0]}")
    problem = Problem(kin, t, rels, joint_mean, joint_var, obs, start_q, default_start, settings, grasp,
                      body_halves={k: np.asarray(v, dtype=float) for k, v in (body_halves or {}).items()})
    check_start(problem)
    return problem


def _join_from_start(kin, t, rels, joint_mean, joint_var, start_q, ramp, sigmas: float):
    """The learned constraints blended in from the robot's start over ``ramp`` seconds (:mod:`.start_model`); a
    constraint whose start Gaussian already holds the robot's start within ``sigmas`` is left as learned (a start
    among the demonstrations' starts needs no approach)."""
    w = start_weights(t, ramp)
    state = kin.evaluate(start_q[None, :])
    out = []
    for rel in rels:
        diff = state.p[0] - rel.obj_p[0]
        value = rel.obj_R[0].T @ diff if rel.frame == "object" else diff
        if rel.dims == "pose" and state.R is not None:
            E = rel.rot_mean_R[0].T @ rel.obj_R[0].T @ state.R[0]
            value = np.concatenate([value, log_map(E[None])[0]])
        if _within(value, rel.mean[0], rel.var[0], sigmas):
            out.append(rel)
            continue
        out.append(replace(rel, mean=blended_mean(rel.mean, value, w), var=ramped_variance(rel.var, w)))
    if joint_mean is not None:
        wrap = np.asarray(kin.wrap, dtype=bool)
        offset = np.where(wrap, (start_q - joint_mean[0] + np.pi) % (2 * np.pi) - np.pi, start_q - joint_mean[0])
        if not _within(joint_mean[0] + offset, joint_mean[0], joint_var[0], sigmas):
            joint_mean = blended_mean(joint_mean, start_q, w, wrap=wrap)
            joint_var = ramped_variance(joint_var, w)
    return out, joint_mean, joint_var


def _within(value: np.ndarray, mean: np.ndarray, var: np.ndarray, sigmas: float) -> bool:
    """Every finite-variance component of ``value`` within ``sigmas`` standard deviations of ``mean``."""
    finite = np.isfinite(var) & (var > 0)
    z = np.abs(np.asarray(value, float) - mean)[finite] / np.sqrt(var[finite])
    return bool(np.all(z <= sigmas))


def check_start(problem: Problem) -> None:
    """A SceneError when the start configuration is in collision with an obstacle (sphere model)."""
    if problem.start_q is None or not problem.obstacles:
        return
    from ..factors.obstacle import clearance

    centers = problem.kin.centers(problem.start_q[None, :])
    d = clearance(problem, centers, idx=[0])[0]  # (S, O)
    if np.any(d < 0):
        s, o = np.unravel_index(np.argmin(d), d.shape)
        raise SceneError(
            f"scene.obstacles[{o}] ({problem.obstacles[o].label}) encloses the start configuration: collision "
            f"sphere {s} penetrates it by {-d[s, o] * 1000:.1f} mm; expected a collision-free start_q"
        )
