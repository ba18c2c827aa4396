"""Judging a plan: collision along the sweep, joint range, and the task constraints as the skill asks them.

The collision check follows the robot between slices by adaptive subdivision: every interval q_t → q_{t+1}
is cut into segments until no collision sphere moves more than ``sweep_step(problem)`` between two checked
configurations, so a fast sweep (a wrist turn within one slice) cannot jump over an obstacle.

"Constraints met" (docs/inference.md, "Judging a plan") compares the effector with what the learned relations
ask *together*: at every slice the tight rows (σ ≤ ``success_max_sigma``, rotation ≤ ``success_max_sigma_rotation``)
of all relations are fused (their product, linearised at the plan: exact for the position rows), and the plan
is within ``success_sigmas`` of that fused target along each of its principal axes. With one relation this is
the per-row 3σ test. Where the relations themselves disagree in a new scene (e.g. an object of another size
than the demonstrator's: "carry at 13.5 cm above the object" against "at 18.5 cm above the target", 1 cm apart
at σ 1 mm), no plan meets both; that is a property of the skill in the scene, reported as a
:class:`Conflict`, not a failure of the plan. A violation names its cause: obstacle, joint limit, reach, or
trade-off (the MAP gave the row up for the other terms).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..factors._so3 import log_map, right_jacobian_inverse
from ..factors.obstacle import clearance
from ..factors.task_constraint import weights
from .problem import Problem

__all__ = ["min_clearance", "collision_free", "sweep_step", "Sweep", "sweep", "limit_excess", "within_limits",
           "Violation", "Conflict", "constraint_violations", "constraint_conflicts", "worst_violation",
           "constraints_met", "unexcused"]

#: Rounds of refinement of the subdivision (each one batched FK call over the refined intervals).
_MAX_ROUNDS = 8


def sweep_step(problem: Problem) -> float:
    """Largest sphere displacement (m) allowed between two checked configurations: ``sweep_fraction`` of the
    smallest collision-sphere radius (of the obstacle margin when the spheres have no radius, e.g. a point)."""
    radii = np.asarray(problem.kin.sphere_radii, dtype=float)
    positive = radii[radii > 0]
    reference = float(positive.min()) if len(positive) else float(problem.settings.obstacle_margin)
    return problem.settings.sweep_fraction * reference


@dataclass
class Sweep:
    """The adaptive subdivision of a trajectory: ``segments`` (L−1,) per interval (τ = k/segments), the
    clearance (m) at every checked configuration folded into ``interval_clearance`` (L−1,) (endpoints included)
    and ``slice_clearance`` (L,); ``displacement`` (L−1,) is the largest sphere move between checked neighbours."""

    segments: np.ndarray
    slice_clearance: np.ndarray
    interval_clearance: np.ndarray
    displacement: np.ndarray
    step: float

    @property
    def min_clearance(self) -> float:
        """Smallest clearance over the slices and every checked configuration between them."""
        values = np.concatenate([self.slice_clearance, self.interval_clearance])
        return float(values.min()) if len(values) else float("inf")


def _subdivided(Q: np.ndarray, intervals: np.ndarray, segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Configurations (1 − τ) q_t + τ q_{t+1}, τ = k/m_t, k = 0 … m_t, of the given intervals, and their owners."""
    counts = segments + 1
    owner = np.repeat(intervals, counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    k = np.arange(int(counts.sum())) - first
    tau = (k / np.repeat(segments, counts))[:, None]
    return (1.0 - tau) * Q[owner] + tau * Q[owner + 1], owner


def sweep(problem: Problem, Q: np.ndarray, max_segments: int = 4096) -> Sweep:
    """Subdivide every interval until no sphere moves more than :func:`sweep_step` between checked configurations.

    Start from the chord (the largest sphere displacement between the two slices, at least two segments: the
    midpoint is always checked); each round evaluates the sphere centres of all sub-configurations of the
    intervals still too coarse in ONE batched FK call and refines those by the measured ratio.
    """
    Q = np.asarray(Q, dtype=float)
    L = len(Q)
    step = sweep_step(problem)
    centers = problem.kin.centers(Q)
    has_obstacles = bool(problem.obstacles)
    slice_clear = clearance(problem, centers).min(axis=(1, 2)) if has_obstacles else np.full(L, np.inf)
    n_int = max(L - 1, 0)
    chord = np.linalg.norm(centers[1:] - centers[:-1], axis=-1).max(axis=-1) if n_int else np.zeros(0)
    segments = np.clip(np.ceil(chord / step), 2, max_segments).astype(int)
    interval_clear = np.minimum(slice_clear[:-1], slice_clear[1:]) if n_int else np.zeros(0)
    displacement = np.zeros(n_int)
    todo = np.arange(n_int)
    for _ in range(_MAX_ROUNDS):
        if not len(todo):
            break
        X, owner = _subdivided(Q, todo, segments[todo])
        C = problem.kin.centers(X)  # ONE FK call over every sub-configuration of this round
        if has_obstacles:
            np.minimum.at(interval_clear, owner, clearance(problem, C).min(axis=(1, 2)))
        moves = np.linalg.norm(C[1:] - C[:-1], axis=-1).max(axis=-1)
        starts = np.cumsum(segments[todo] + 1) - (segments[todo] + 1)
        same = owner[1:] == owner[:-1]
        worst = np.maximum.reduceat(np.where(same, moves, 0.0), starts) if len(moves) else np.zeros(len(todo))
        displacement[todo] = worst
        coarse = (worst > step) & (segments[todo] < max_segments)
        if not np.any(coarse):
            break
        todo = todo[coarse]
        ratio = np.ceil(worst[coarse] / step * 1.25)
        segments[todo] = np.minimum(segments[todo] * np.maximum(ratio, 2), max_segments).astype(int)
    return Sweep(segments, slice_clear, interval_clear, displacement, step)


#: The last few (problem, trajectory) → min_clearance results: the batch path checks the same optimum several times
#: (ranking, continuation, success, the Plan's flags); each check is one adaptive sweep (~2.5 ms at T = 100).
_CLEARANCE_MEMO: dict[tuple, tuple[Problem, float]] = {}
_CLEARANCE_MEMO_SIZE = 8


def min_clearance(problem: Problem, Q: np.ndarray) -> float:
    """Smallest sphere-to-obstacle distance over the trajectory (m): the slices and the configurations of the
    adaptive subdivision between them (:func:`sweep`); +inf without obstacles. Repeated checks of the same
    trajectory in the same problem are answered from a small memo (keyed by the problem object, its obstacle
    list and settings, and the trajectory's bytes; the problem is held, so its id cannot be reused)."""
    if not problem.obstacles:
        return float("inf")
    Q = np.ascontiguousarray(Q, dtype=float)
    key = (id(problem), id(problem.obstacles), len(problem.obstacles), id(problem.settings), Q.shape, Q.tobytes())
    hit = _CLEARANCE_MEMO.get(key)
    if hit is not None and hit[0] is problem:
        return hit[1]
    value = sweep(problem, Q).min_clearance
    if len(_CLEARANCE_MEMO) >= _CLEARANCE_MEMO_SIZE:
        _CLEARANCE_MEMO.pop(next(iter(_CLEARANCE_MEMO)))
    _CLEARANCE_MEMO[key] = (problem, value)
    return value


def collision_free(problem: Problem, Q: np.ndarray) -> bool:
    """True when no collision sphere penetrates an obstacle at any slice or anywhere the sweep between
    consecutive slices was checked (no margin)."""
    return min_clearance(problem, Q) >= 0.0


@dataclass(frozen=True)
class Violation:
    """The plan is ``sigmas`` σ (> ``success_sigmas``) from the fused target of the tight task rows at ``slice``,
    along principal axis ``row`` (0 … D−1 position, D … rotation); ``constraint`` is the relation contributing
    most along that axis, ``cause`` one of "obstacle", "joint limit", "reach", "trade-off"."""

    constraint: str
    slice: int
    row: int
    sigmas: float
    cause: str = "trade-off"


@dataclass(frozen=True)
class Conflict:
    """Relations that no effector pose satisfies together at ``slices`` (first, last): at their best compromise
    some row of each is still ``sigmas`` σ off (> ``success_sigmas``)."""

    constraints: tuple[str, ...]
    slices: tuple[int, int]
    sigmas: float

    def __str__(self) -> str:
        return f"{' / '.join(self.constraints)}, slices {self.slices[0]}–{self.slices[1]}, {self.sigmas:.1f}σ"


@dataclass
class _Fused:
    """Per slice and block (position, rotation): the tight rows of every relation fused at the plan."""

    labels: list[str]
    blocks: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]]
    # each block: (first axis index, eigenvalues (L, b), eigenvectors (L, b, b), step to the compromise (L, b),
    #              per relation the rows at the compromise (L, d_i) with untight rows 0)
    contributions: list[np.ndarray]  # per block (R, L, b): |v_kᵀ G_iᵀ r_i| of relation i along axis k


def _fused(problem: Problem, Q: np.ndarray) -> _Fused:
    """Fuse the tight task rows of every relation at every slice of ``Q`` (position and rotation blocks apart)."""
    s = problem.settings
    Q = np.asarray(Q, dtype=float)
    state = problem.kin.evaluate(Q)
    L, D = Q.shape[0], problem.kin.dim
    labels, pos_rows, rot_rows = [], [], []
    for rel in problem.relations:
        w = weights(rel.var, s.min_variance)
        sigma = np.sqrt(rel.var)
        limit = np.full(rel.var.shape[1], s.success_max_sigma)
        limit[D:] = s.success_max_sigma_rotation
        tight = np.isfinite(rel.var) & (sigma <= limit) & (w > 0)
        wt = np.where(tight, w, 0.0)
        diff = state.p - rel.obj_p
        if rel.frame == "object":
            A = np.swapaxes(rel.obj_R, -1, -2)
            e = np.einsum("lij,lj->li", A, diff)
        else:
            A, e = np.broadcast_to(np.eye(D), (L, D, D)), diff
        pos_rows.append(((e - rel.mean[:, :D]) * wt[:, :D], A * wt[:, :D, None]))
        if rel.dims == "pose" and state.R is not None:
            E = np.swapaxes(rel.rot_mean_R, -1, -2) @ np.swapaxes(rel.obj_R, -1, -2) @ state.R
            phi = log_map(E)
            G = right_jacobian_inverse(phi) @ np.swapaxes(state.R, -1, -2)
            rot_rows.append((len(labels), (phi - rel.mean[:, D:]) * wt[:, D:], G * wt[:, D:, None]))
        labels.append(rel.label)
    blocks, contributions = [], []
    for first, rows in ((0, [(i, r, G) for i, (r, G) in enumerate(pos_rows)]), (D, rot_rows)):
        if not rows:
            continue
        b = rows[0][2].shape[2]
        P = np.zeros((L, b, b))
        g = np.zeros((L, b))
        for _, r, G in rows:
            P += np.swapaxes(G, 1, 2) @ G
            g += np.einsum("ldb,ld->lb", G, r)
        lam, V = np.linalg.eigh(P)
        lam = np.maximum(lam, 0.0)
        inv = np.where(lam > 1e-12, 1.0 / np.where(lam > 1e-12, lam, 1.0), 0.0)
        step = -np.einsum("lak,lk,lbk,lb->la", V, inv, V, g)  # −P⁺ g: to the compromise
        at = [np.zeros((L, len(problem.relations[i].mean[0]))) for i in range(len(labels))]
        contrib = np.zeros((len(labels), L, b))
        for i, r, G in rows:
            at[i] = r + np.einsum("ldb,lb->ld", G, step)
            contrib[i] = np.abs(np.einsum("lbk,ldb,ld->lk", V, G, r))
        blocks.append((first, lam, V, step, at))
        contributions.append(contrib)
    return _Fused(labels, blocks, contributions)


def _without_obstacles(problem: Problem, Q: np.ndarray) -> set[tuple[int, bool]]:
    """(slice, position block?) of the violations of the obstacle-free MAP, LM warm from ``Q``: the counterfactual
    that says which violations the obstacles caused (memoised per problem and trajectory)."""
    from dataclasses import replace

    from .engines import solver_for

    Q = np.ascontiguousarray(Q, dtype=float)
    key = (id(problem), id(problem.obstacles), Q.shape, Q.tobytes())
    hit = _FREE_MEMO.get(key)
    if hit is not None and hit[0] is problem:
        return hit[1]
    free = replace(problem, obstacles=[])
    Qf = solver_for(free.settings.with_(solver="gtsam" if free.graph_terms else "numpy")).solve(free, Q).q
    D = problem.kin.dim
    value = {(v.slice, v.row < D) for v in constraint_violations(free, Qf, causes=False)}
    if len(_FREE_MEMO) >= 4:
        _FREE_MEMO.pop(next(iter(_FREE_MEMO)))
    _FREE_MEMO[key] = (problem, value)
    return value


_FREE_MEMO: dict[tuple, tuple[Problem, set]] = {}

#: A row gives way to an obstacle only where one is within the hinge margin this many slices around it (the
#: smoothness prior carries a detour a few slices on either side).
NEAR_SLICES = 3


def _cause(problem: Problem, Q: np.ndarray, t: int, axis_first: int, step: np.ndarray,
           free_violations: set[tuple[int, bool]] | None) -> str:
    """Why slice ``t`` misses its fused target: an obstacle (the obstacle-free MAP meets it and an obstacle is within
    the margin nearby), a joint at its range's margin, a position target the arm cannot reach (IK of the compromise
    falls short by > 1 cm), else a trade-off."""
    s = problem.settings
    kin = problem.kin
    if free_violations is not None and (t, axis_first == 0) not in free_violations:
        lo, hi = max(t - NEAR_SLICES, 0), min(t + NEAR_SLICES + 1, len(Q))
        if float(clearance(problem, kin.centers(Q[lo:hi])).min()) < s.obstacle_margin:
            return "obstacle"
    if not getattr(kin, "point", False):
        lower, upper = np.asarray(kin.lower, float), np.asarray(kin.upper, float)
        margin = s.params("joint_limits").margin
        finite = np.isfinite(lower) & np.isfinite(upper)
        q = Q[t]
        if np.any(finite & ((q >= upper - margin) | (q <= lower + margin))):
            return "joint limit"
        if axis_first == 0:
            from .seeds import ik_batch

            target = kin.evaluate(Q[t:t + 1]).p + step[None, :]
            reached = kin.evaluate(ik_batch(problem, target, Q[t:t + 1])).p
            if float(np.linalg.norm(reached - target)) > 0.01:
                return "reach"
    return "trade-off"


def constraint_violations(problem: Problem, Q: np.ndarray, causes: bool = True) -> list[Violation]:
    """Every principal axis of the fused tight task rows where the plan is beyond ``success_sigmas``·σ, worst
    first, each with its cause (``causes`` False: "" — cheaper, for callers that only count). With obstacles the
    cause needs the obstacle-free MAP (one warm LM solve, memoised)."""
    s = problem.settings
    Q = np.asarray(Q, dtype=float)
    fused = _fused(problem, Q)
    found = []
    for (first, lam, V, step, _), contrib in zip(fused.blocks, fused.contributions):
        limit = s.success_max_sigma if first == 0 else s.success_max_sigma_rotation
        with np.errstate(divide="ignore"):
            sigma_axis = np.where(lam > 1e-12, 1.0 / np.sqrt(np.where(lam > 1e-12, lam, 1.0)), np.inf)
        deviation = np.abs(np.einsum("lbk,lb->lk", V, step)) * np.sqrt(lam)
        bad = (sigma_axis <= limit) & (deviation > s.success_sigmas)
        for t, k in zip(*np.nonzero(bad)):
            label = fused.labels[int(np.argmax(contrib[:, t, k]))]
            found.append((label, int(t), int(first + k), float(deviation[t, k]), first, step[t]))
    free = _without_obstacles(problem, Q) if causes and found and problem.obstacles else None
    out = [Violation(label, t, row, sigmas, _cause(problem, Q, t, first, step, free) if causes else "")
           for label, t, row, sigmas, first, step in found]
    return sorted(out, key=lambda v: -v.sigmas)


def constraint_conflicts(problem: Problem, Q: np.ndarray) -> list[Conflict]:
    """Runs of slices where the tight rows of two or more relations cannot be met together (linearised at ``Q``):
    at their best compromise some row of each is beyond ``success_sigmas``·σ."""
    limit = problem.settings.success_sigmas
    fused = _fused(problem, np.asarray(Q, dtype=float))
    L = len(Q)
    worst = np.zeros(L)
    names: list[set[str]] = [set() for _ in range(L)]
    for _, _, _, _, at in fused.blocks:
        for label, rows in zip(fused.labels, at):
            off = np.abs(rows).max(axis=1) if rows.size else np.zeros(L)
            for t in np.flatnonzero(off > limit):
                names[t].add(label)
            worst = np.maximum(worst, np.where(off > limit, off, 0.0))
    out, t = [], 0
    while t < L:
        if len(names[t]) < 2:
            t += 1
            continue
        start, group, peak = t, set(names[t]), worst[t]
        while t + 1 < L and len(names[t + 1]) >= 2:
            t += 1
            group |= names[t]
            peak = max(peak, worst[t])
        out.append(Conflict(tuple(sorted(group)), (start, t), float(peak)))
        t += 1
    return out


def worst_violation(problem: Problem, Q: np.ndarray) -> float:
    """Largest deviation (in σ) of the plan from the fused tight task rows over the checked axes (0 without any)."""
    violations = constraint_violations(problem, Q, causes=False)
    return violations[0].sigmas if violations else 0.0


def constraints_met(problem: Problem, Q: np.ndarray) -> bool:
    """The plan is within ``success_sigmas``·σ of the fused tight task rows at every slice, except where a row gave
    way to an obstacle the plan keeps clear of (:func:`excused`): obstacles override the learned constraints (§5.4.2)."""
    if not problem.obstacles:
        return not constraint_violations(problem, Q, causes=False)
    return not unexcused(problem, Q, constraint_violations(problem, Q))


def unexcused(problem: Problem, Q: np.ndarray, violations: list[Violation]) -> list[Violation]:
    """The violations that count against "constraints met": all of them for a plan that collides (it did not keep
    to the obstacle it gave way to), else those not caused by an obstacle."""
    if not collision_free(problem, Q):
        return list(violations)
    return [v for v in violations if v.cause != "obstacle"]


def limit_excess(problem: Problem, Q: np.ndarray) -> float:
    """Largest distance (rad) any slice of ``Q`` lies outside the robot's joint range (≤ 0 inside; −inf for the point
    robot or a robot without finite limits): the executor clips such a command, so the robot would not follow the plan."""
    kin = problem.kin
    if getattr(kin, "point", False):
        return float("-inf")
    Q = np.asarray(Q, dtype=float)
    lower, upper = np.asarray(kin.lower, float), np.asarray(kin.upper, float)
    finite = np.isfinite(lower) & np.isfinite(upper)
    if not finite.any():
        return float("-inf")
    return float(np.max(np.maximum(Q[:, finite] - upper[finite], lower[finite] - Q[:, finite])))


def within_limits(problem: Problem, Q: np.ndarray) -> bool:
    """True when no slice of ``Q`` lies beyond a joint limit by more than 3σ of the joint-range hinge
    (factors/joint_limits.py, its ``Params.sigma``): a plan past the range is not a success."""
    sigma = problem.settings.params("joint_limits").sigma
    return bool(limit_excess(problem, Q) <= 3.0 * sigma)
