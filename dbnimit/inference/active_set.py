"""Levenberg–Marquardt whose model sees the obstacle hinges about to switch on (the default batch optimiser).

Why: near an obstacle the plain LM of :mod:`.batch` models every hinge row max(0, ε − d)/σ by its value and
Jacobian at the current plan, so a row that is zero there (a sphere just outside the margin) is zero in the model.
A step that carries such spheres into the margin costs what the model never saw: on the whiteboard with one sphere,
every rejected step of the 584-iteration plain run lost 5–1700 nats to rows that were inactive before the step
(the rows already active were predicted to within 3 %); LM then doubled its damping, crept, and overshot again.

What: the model keeps each hinge row within a band beyond its margin as a convex piece ½ max(0, a + bᵀδ)² (a ≤ 0 the
row's value at the plan, b its Jacobian), as TrajOpt convexifies its clearance penalties (Schulman et al. 2014). The
damped step minimises this piecewise-quadratic model by a few active-set passes (rows whose linear prediction is
positive are in; a handful of banded solves of the same size as LM's); the gain ratio compares the cost with this
model. Rows are read from the problem's own hinge factors built with the margin widened by the band (the rows differ
only by the constant band/σ), so no factor module changes; the NLL is the problem's own. Diagonal blocks made
indefinite by the hinges' distance curvature are shifted to positive definite (:func:`_convexify`; the stop test's
decrement is taken on these blocks too), and a run of accepted steps that together gain less than a tolerance stops
the solve (:func:`_stalled`). Measured against the plain LM: docs/benchmarks.md, "An optimiser for obstacle scenes".
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.linalg import solveh_banded

from ..factors import SparseRows
from .batch import (BatchResult, BatchSolver, Linearization, _banded, _second_derivative_gradient, accepted_damping,
                    assemble, decrement, small_step)
from .problem import Problem, StackedJacobian

__all__ = ["WIDENED_TERMS", "ActiveSetSolver", "Widened", "widened", "HingeModel", "hinge_model", "solve_active_set"]

#: Factor terms whose rows are hinges max(0, ε − d)/σ_obs with ε the settings' ``obstacle_margin`` and σ_obs its
#: ``obstacle_sigma``: rebuilt with a wider margin, their rows shift by band/σ_obs.
WIDENED_TERMS = frozenset({"obstacle", "interpolated_obstacle", "swept_obstacle", "grasp_approach",
                           "grasp_approach_between"})

#: Active-set passes per damped step at most (the last pass's step is taken as it is). On the whiteboard with one
#: sphere 3 passes took 181–188 iterations, 5 took 115–136, 12 took 85–108, 25 no fewer (a pass is one banded solve).
PASSES = 12


class ActiveSetSolver(BatchSolver):
    """The numpy engine (:func:`.engines.solver_for`): with obstacles and ``settings.optimizer`` "active_set" (the
    default) the steps of :func:`solve_active_set`; otherwise, and for ``optimizer: lm``, :class:`.batch.BatchSolver`'s
    plain LM (the same signature and result)."""

    def solve(self, problem: Problem, init: np.ndarray | None = None, damping: float | None = None,
              max_iterations: int | None = None) -> BatchResult:
        s = self.settings or problem.settings
        if s.optimizer != "active_set" or not problem.obstacles or problem.graph_terms:
            return super().solve(problem, init, damping, max_iterations)
        t0 = time.perf_counter()
        if init is None:
            from .seeds import initial_trajectory

            init = initial_trajectory(problem)
        res = solve_active_set(problem, init, s, damping, max_iterations)
        res.seconds = time.perf_counter() - t0
        return res


@dataclass
class Widened:
    """``problem`` with its hinge terms built at a margin ``band`` wider, and per slice / pair term the shift
    band/σ its rows carry (0 for terms taken over unchanged)."""

    problem: Problem
    slice_shift: list[float]
    pair_shift: list[float]


def widened(problem: Problem, band: float) -> Widened:
    """The hinge rows of ``problem`` within ``band`` (m) beyond their margins. A problem that carries a
    ``widen_hinges(band)`` callable (the augmented Lagrangian's, :func:`.constraints.augmented`) builds its own; else
    the factor terms of :data:`WIDENED_TERMS` are rebuilt at ``obstacle_margin + band`` (and ``support_margin + band``)
    and every other term is kept
    as it is (also when the rebuilt problem's terms do not line up with the given ones)."""
    own: Callable[[float], Widened] | None = getattr(problem, "widen_hinges", None)
    if own is not None:
        return own(band)
    s = problem.settings
    if band <= 0 or not problem.obstacles:
        return Widened(problem, [0.0] * len(problem.slice_terms), [0.0] * len(problem.pair_terms))
    wide = copy.copy(problem)
    # a support's rows act from its own margin (the lift obstacle_margin − support_margin, factors/obstacle.py): both
    # widened, every hinge row shifts by the same band
    wider = {"obstacle_margin": float(s.obstacle_margin) + band}
    if hasattr(s, "support_margin"):
        wider["support_margin"] = float(s.support_margin) + band
    wide.settings = s.with_(**wider)
    wide.hinge_band = band   # the rows in the band need no curvature (factors/obstacle.py, curvature_band)
    wide.build_terms()
    shift = band / float(s.obstacle_sigma)
    out = copy.copy(problem)

    def merge(tight, loose):
        if [t.name for t in tight] != [t.name for t in loose]:
            return list(tight), [0.0] * len(tight)
        terms = [b if a.name in WIDENED_TERMS else a for a, b in zip(tight, loose)]
        return terms, [shift if a.name in WIDENED_TERMS else 0.0 for a in tight]

    out.slice_terms, slice_shift = merge(problem.slice_terms, wide.slice_terms)
    out.pair_terms, pair_shift = merge(problem.pair_terms, wide.pair_terms)
    return Widened(out, slice_shift, pair_shift)


@dataclass
class HingeModel:
    """The local model at a plan: :class:`.batch.Linearization` of the true cost (hinge rows active now included,
    ``lin``) and the hinge rows within the band as flat arrays — slice rows (slot ``sk``, value ``sa``, Jacobian ``sb``) and pair
    rows (interval ``pk``, value ``pa``, Jacobians ``pba``, ``pbb`` wrt q_t, q_{t+1})."""

    lin: Linearization
    sk: np.ndarray
    sa: np.ndarray
    sb: np.ndarray
    pk: np.ndarray
    pa: np.ndarray
    pba: np.ndarray
    pbb: np.ndarray

    @property
    def cost(self) -> float:
        return self.lin.cost


def _split(part: SparseRows, values: np.ndarray, shift: float):
    """True values max(0, v − shift) of a widened hinge part's nonzero rows, the rows active now (a SparseRows with
    its curvature rescaled to the true value, which it is linear in), and every row's true linear value a."""
    a = values - shift
    on = a > 0
    ratio = np.where(on, a / np.where(values > 0, values, 1.0), 0.0)[on]
    curv = None if part.curvature is None else part.curvature[on] * ratio[:, None, None]
    cross = None if part.cross is None else part.cross[on] * ratio[:, None, None]
    active = SparseRows(part.slots[on], part.rows[on], part.values[on], part.shape, curv, cross)
    return a, on, active


def hinge_model(wide: Widened, Q: np.ndarray, convexify: bool = True) -> HingeModel:
    """The model at ``Q`` (L, n) from one evaluation of the widened problem (:func:`.batch.linearize`'s terms); with
    ``convexify`` its diagonal blocks are made positive definite (:func:`_convexify`)."""
    problem = wide.problem
    L, n = Q.shape
    blocks = problem.residual_blocks(Q, sparse=True)
    # the widened rows are shifted to their true values at their sparse entries only (a hinge part's nonzero rows are
    # its SparseRows' rows, :func:`dbnimit.factors.obstacle.hinge_rows`; every other entry is 0 and stays 0), in the
    # stacked residual's sparse parts (:class:`.problem.StackedResidual`): no dense hinge rows are formed
    r, J, rp, Ja, Jb = blocks.rows, blocks.J, blocks.pair_rows, blocks.Ja, blocks.Jb
    # slice terms: offsets of each term in the stacked rows (the StackedJacobian's parts are one per term)
    s_parts, s_k, s_a, s_b = [], [], [], []
    for (off, part), shift in zip(J.parts, wide.slice_shift):
        if shift > 0 and isinstance(part, SparseRows):
            width = part.shape[1]
            a, on, active = _split(part, r.at(off, width, part.slots, part.rows), shift)
            r = r.with_values(off, width, part.slots, part.rows, np.maximum(a, 0.0))
            s_parts.append((off, active))
            s_k.append(part.slots)
            s_a.append(a)
            s_b.append(part.values)
        else:
            s_parts.append((off, part))
    p_a_parts, p_b_parts, p_k, p_a, p_ba, p_bb = [], [], [], [], [], []
    if Ja is not None:
        for (off, pa_), (_, pb_), shift in zip(Ja.parts, Jb.parts, wide.pair_shift):
            if shift > 0 and isinstance(pa_, SparseRows):
                width = pa_.shape[1]
                a, on, act_a = _split(pa_, rp.at(off, width, pa_.slots, pa_.rows), shift)
                _, _, act_b = _split(pb_, rp.at(off, width, pb_.slots, pb_.rows), shift)
                rp = rp.with_values(off, width, pa_.slots, pa_.rows, np.maximum(a, 0.0))
                p_a_parts.append((off, act_a))
                p_b_parts.append((off, act_b))
                p_k.append(pa_.slots)
                p_a.append(a)
                p_ba.append(pa_.values)
                p_bb.append(pb_.values)
            else:
                p_a_parts.append((off, pa_))
                p_b_parts.append((off, pb_))
    Js = StackedJacobian(J.K, n, s_parts)
    Jas = StackedJacobian(Ja.K, n, p_a_parts) if Ja is not None else Ja
    Jbs = StackedJacobian(Jb.K, n, p_b_parts) if Jb is not None else Jb
    lin = assemble(problem, Q, r, Js, rp, Jas, Jbs)
    if convexify:
        _convexify(lin.D)

    def cat(parts, shape):
        return np.concatenate(parts) if parts else np.zeros(shape)

    return HingeModel(lin, cat(s_k, (0,)).astype(int), cat(s_a, (0,)), cat(s_b, (0, n)),
                      cat(p_k, (0,)).astype(int), cat(p_a, (0,)), cat(p_ba, (0, n)), cat(p_bb, (0, n)))


def _convexify(D: np.ndarray) -> None:
    """Shift every diagonal block whose least eigenvalue is negative (the hinges' distance curvature outweighing the
    block's Gauss–Newton part) to a least eigenvalue of 1e-9 of the largest diagonal, in place: the damped system
    stays factorisable without raising the damping of every slice (which made LM creep where one slice's hinges
    curved the model)."""
    low = np.linalg.eigvalsh(D)[:, 0]
    scale = 1e-9 * max(1.0, float(np.max(np.einsum("lii->li", D))))
    bad = low < scale
    if np.any(bad):
        D[bad] += (scale - low[bad])[:, None, None] * np.eye(D.shape[1])


def _sum_by(k: np.ndarray, values: np.ndarray, out: np.ndarray, sign: float) -> None:
    """out[k_i] += sign · values_i, summed per slot by one sort and ``np.add.reduceat`` (np.add.at over the rows' n×n
    outer products cost a fifth of the solve)."""
    order = np.argsort(k, kind="stable")
    ks = k[order]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    out[ks[starts]] += sign * np.add.reduceat(values[order], starts, axis=0)


def _add_rows(m: HingeModel, s_on: np.ndarray, p_on: np.ndarray, sign: float, D, B, g) -> None:
    """Add ``sign`` × the Gauss–Newton part (bbᵀ, b·a) of the selected hinge rows to D, B, g in place."""
    ks, bs, avals = [m.sk[s_on]], [m.sb[s_on]], [m.sa[s_on]]
    if np.any(p_on):
        k, a = m.pk[p_on], m.pa[p_on]
        ba, bb = m.pba[p_on], m.pbb[p_on]
        ks += [k, k + 1]
        bs += [ba, bb]
        avals += [a, a]
        _sum_by(k, ba[:, :, None] * bb[:, None, :], B, sign)
    k, b, a = np.concatenate(ks), np.concatenate(bs), np.concatenate(avals)
    if len(k):
        _sum_by(k, b[:, :, None] * b[:, None, :], D, sign)
        _sum_by(k, b * a[:, None], g, sign)


def _predictions(m: HingeModel, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear values a + bᵀδ of every banded hinge row for the step V (L, n)."""
    s = m.sa + np.einsum("pn,pn->p", m.sb, V[m.sk]) if len(m.sk) else m.sa
    p = m.pa + np.einsum("pn,pn->p", m.pba, V[m.pk]) + np.einsum("pn,pn->p", m.pbb, V[m.pk + 1]) \
        if len(m.pk) else m.pa
    return s, p


def _model_decrease(m: HingeModel, V: np.ndarray) -> float:
    """Cost now − the piecewise model at the step V: the quadratic model of ``lin`` (whose hinge rows active now are
    quadratic) with those rows' ½(a + bᵀδ)² replaced by ½ max(0, a + bᵀδ)² and every other banded row's added."""
    lin = m.lin
    quad = float(np.sum(lin.g * V)) + 0.5 * float(np.einsum("li,lij,lj->", V, lin.D, V))
    if len(V) > 1:
        quad += float(np.einsum("li,lij,lj->", V[:-1], lin.B, V[1:]))
    s, p = _predictions(m, V)
    piecewise = float(np.sum(np.maximum(s, 0.0) ** 2)) + float(np.sum(np.maximum(p, 0.0) ** 2))
    quadratic = float(np.sum(s[m.sa > 0] ** 2)) + float(np.sum(p[m.pa > 0] ** 2))
    return -(quad + 0.5 * (piecewise - quadratic))


def damped_step(m: HingeModel, mu: float, fallback: bool = True) -> tuple[np.ndarray, int]:
    """The minimiser of the damped piecewise model by active-set passes from the rows active now (each pass adds the
    rows its step turns on and removes those it turns off, relative to ``lin``), and the passes taken; raises
    LinAlgError when the first pass's damped system is not positive definite. A later pass's system can be indefinite
    where it removes rows whose distance curvature stays in the blocks: with ``fallback`` the step ends there with the
    previous pass's step (the gain ratio judges it on the same piecewise model), otherwise it raises too (the damping
    then grows ×4 and floors the next decreases: on the whiteboard with the patch 53 of 96 such failures were of later
    passes, and they held μ near the largest diagonal for the first 30 steps)."""
    lin = m.lin
    s0, p0 = m.sa > 0, m.pa > 0
    s_on, p_on = s0, p0
    D, B, g = lin.D, lin.B, lin.g
    V = None
    for passes in range(1, PASSES + 1):
        try:
            v = solveh_banded(_banded(D, B, mu), -g.reshape(-1), check_finite=False)
        except np.linalg.LinAlgError:
            if V is None or not fallback:
                raise
            return V, passes - 1
        V = v.reshape(g.shape)
        s, p = _predictions(m, V)
        s_new, p_new = s > 0, p > 0
        if passes == PASSES or (np.array_equal(s_new, s_on) and np.array_equal(p_new, p_on)):
            break
        s_on, p_on = s_new, p_new
        D, B, g = lin.D.copy(), lin.B.copy(), lin.g.copy()
        _add_rows(m, s_on & ~s0, p_on & ~p0, 1.0, D, B, g)
        _add_rows(m, s0 & ~s_on, p0 & ~p_on, -1.0, D, B, g)
    return V, passes


def solve_active_set(problem: Problem, init: np.ndarray, settings, damping: float | None = None,
                     max_iterations: int | None = None) -> BatchResult:
    """LM on the piecewise model (module docstring) from ``init``: the same damping update (Nielsen), stopping rule
    (:func:`.batch.decrement`) and result as :meth:`.batch.BatchSolver.solve`."""
    s = settings
    t0 = time.perf_counter()
    wide = widened(problem, float(s.active_set_band))
    Q = np.array(init, dtype=float)
    m = hinge_model(wide, Q)
    lin = m.lin
    mu = damping if damping is not None and np.isfinite(damping) else \
        s.lambda_initial * max(1.0, float(np.max(np.einsum("lii->li", lin.D))))
    nu, converged, it = 2.0, False, 0
    cap = s.max_iterations if max_iterations is None else int(max_iterations)
    floor, failures = 0.0, 0
    fallback = bool(getattr(s, "active_set_fallback", True))
    history = [m.cost]
    while it < cap:
        try:
            V, _ = damped_step(m, mu, fallback)
        except np.linalg.LinAlgError:
            floor, mu = max(floor, mu), mu * 4.0
            failures += 1
            if failures > 4 * cap or mu > 1e16:
                break
            continue
        it += 1
        predicted = _model_decrease(m, V)
        Q_new = Q + V
        if s.geodesic_acceleration:
            gvv = _second_derivative_gradient(problem, m.lin, Q, V, s.geodesic_step)
            try:
                A = solveh_banded(_banded(m.lin.D, m.lin.B, mu), -gvv.reshape(-1), check_finite=False).reshape(V.shape)
                if np.linalg.norm(A) <= s.geodesic_ratio * np.linalg.norm(V):
                    Q_new = Q + V + 0.5 * A
            except np.linalg.LinAlgError:
                pass
        new = hinge_model(wide, Q_new)
        rho = (m.cost - new.cost) / predicted if predicted > 0 else -1.0
        if rho > 0:
            gain, cost = m.cost - new.cost, m.cost
            Q, m = Q_new, new
            floor *= 0.5
            mu = accepted_damping(mu, rho, floor)
            nu = 2.0
            if small_step(s, gain, cost, V):
                if decrement(m.lin, floor) <= s.decrement_tolerance * max(m.cost, 1.0):
                    converged = True
                    break
            history.append(m.cost)
            if _stalled(history, int(s.stall_window), min(float(s.stall_tolerance), 100.0 * float(s.tolerance))):
                converged = True
                break
        else:
            mu, nu = mu * nu, nu * 2.0
            if mu > 1e16:
                converged = True
                break
    return BatchResult(Q, m.cost, it, converged, time.perf_counter() - t0, mu)


def _stalled(history: list[float], window: int, tolerance: float) -> bool:
    """The NLL fell by less than ``tolerance`` (relative) over the last ``window`` accepted steps: a creep along a
    valley the local model cannot straighten, worth less than the tolerance over as many more steps (0 = off)."""
    if window <= 0 or len(history) <= window:
        return False
    return history[-window - 1] - history[-1] <= tolerance * max(abs(history[-1]), 1.0)

