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
from .violations import Conflict, Violation

__all__ = ["min_clearance", "collision_free", "sweep_step", "Sweep", "sweep", "limit_excess", "within_limits",
           "Violation", "Conflict", "constraint_violations", "constraint_conflicts", "worst_violation",
           "constraints_met", "counted", "counted_conflicts", "ROTATION_LEVER"]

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
    slice_clear = clearance(problem, centers, idx=np.arange(L)).min(axis=(1, 2)) if has_obstacles else np.full(L, np.inf)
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
            np.minimum.at(interval_clear, owner, clearance(problem, C, idx=owner, between=True).min(axis=(1, 2)))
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


#: How far (m) turning the tool by one radian moves its parts, to compare a rotation row's deviation with the
#: detour an obstacle needs (the hand and its fingers reach about 20 cm beyond the wrist; 0.1 m excused the 90° wrist
#: turns of plans that then dropped the box, measured on the one-sphere scenes: docs/inference.md).
ROTATION_LEVER = 0.2


def _cause(problem: Problem, Q: np.ndarray, t: int, axis_first: int, step: np.ndarray, amount: float,
           sigma_axis: float, reference, tool: np.ndarray | None) -> str:
    """Why slice ``t`` misses its fused target: an obstacle (the obstacle-free ``reference`` lacks the margin within
    :data:`.forced.WINDOW` slices and the deviation ``amount`` (m or rad) is within what that allows plus the 3σ
    tolerance: :mod:`.forced`), a joint at its range's margin, a position target the arm cannot reach (IK of the
    compromise falls short by > 1 cm), else a trade-off."""
    s = problem.settings
    kin = problem.kin
    pushed = 0.0
    if reference is not None:
        from .forced import allowed_deviation

        # a rotation row of σ rad moves the tool's parts by about ROTATION_LEVER·σ m
        lever = 1.0 if axis_first == 0 else ROTATION_LEVER
        pushed = allowed_deviation(problem, reference, t, tool, sigma_axis * lever) / lever
        if pushed > 0.0 and amount <= pushed + s.success_sigmas * sigma_axis:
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
    return "beyond what the obstacle needs" if pushed > 0.0 else "trade-off"


def constraint_violations(problem: Problem, Q: np.ndarray, causes: bool = True,
                          reference_seed: np.ndarray | None = None) -> list[Violation]:
    """Every principal axis of the fused tight task rows where the plan is beyond ``success_sigmas``·σ, worst
    first, each with its cause (``causes`` False: "" — cheaper, for callers that only count). With obstacles the
    cause needs the obstacle-free reference (:func:`.forced.obstacle_free_reference`: one LM solve per problem from
    its own seed, or from ``reference_seed``; memoised)."""
    s = problem.settings
    Q = np.asarray(Q, dtype=float)
    fused = _fused(problem, Q)
    found = []
    for (first, lam, V, step, _), contrib in zip(fused.blocks, fused.contributions):
        limit = s.success_max_sigma if first == 0 else s.success_max_sigma_rotation
        with np.errstate(divide="ignore"):
            sigma_axis = np.where(lam > 1e-12, 1.0 / np.sqrt(np.where(lam > 1e-12, lam, 1.0)), np.inf)
        amount = np.abs(np.einsum("lbk,lb->lk", V, step))
        deviation = amount * np.sqrt(lam)
        bad = (sigma_axis <= limit) & (deviation > s.success_sigmas)
        for t, k in zip(*np.nonzero(bad)):
            label = fused.labels[int(np.argmax(contrib[:, t, k]))]
            found.append((label, int(t), int(first + k), float(deviation[t, k]), first, step[t],
                          float(amount[t, k]), float(sigma_axis[t, k])))
    reference = tools = None
    if causes and found and problem.obstacles:
        from .forced import obstacle_free_reference

        reference = obstacle_free_reference(problem, reference_seed)
        tools = problem.kin.evaluate(Q).p
    out = [Violation(label, t, row, sigmas,
                     _cause(problem, Q, t, first, step, amount, sigma_axis, reference,
                            None if tools is None else tools[t]) if causes else "", amount)
           for label, t, row, sigmas, first, step, amount, sigma_axis in found]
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
    """The plan is within ``success_sigmas``·σ of the fused tight task rows at every slice, except where an obstacle
    forces a row to give way and by no more than it needs (:mod:`.forced`); every request row (priors, judged
    factors: :mod:`.requests`) is met; and no conflict between relations exceeds ``conflict_sigmas``."""
    # without obstacles every violation counts whatever its cause: the causes (an IK per violation) are not needed
    violations = constraint_violations(problem, Q, causes=bool(problem.obstacles))
    return not counted(problem, Q, violations) and not counted_conflicts(problem, Q)


def counted(problem: Problem, Q: np.ndarray, violations: list[Violation], clear: bool | None = None) -> list[Violation]:
    """What counts against "constraints met", worst first: the fused-row ``violations`` not excused by an obstacle
    (all of them for a plan that collides: it did not keep to the obstacle it gave way to) and the request rows
    beyond 3σ (:func:`.requests.request_violations`). ``clear``: whether ``Q`` is collision free, when the caller
    checked it already."""
    from .requests import request_violations

    if clear is None:
        clear = not problem.obstacles or collision_free(problem, Q)
    mine = list(violations) if not clear else \
        [v for v in violations if v.cause != "obstacle"]
    return sorted(mine + request_violations(problem, Q), key=lambda v: -v.sigmas)


def counted_conflicts(problem: Problem, Q: np.ndarray, conflicts: list[Conflict] | None = None) -> list[Conflict]:
    """The conflicts between relations beyond ``conflict_sigmas`` (of ``conflicts``, when the caller found them
    already): no plan can do what the skill asks there."""
    found = constraint_conflicts(problem, Q) if conflicts is None else conflicts
    return [c for c in found if c.sigmas > problem.settings.conflict_sigmas]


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
