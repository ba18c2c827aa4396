"""The thesis's incremental (greedy) reproduction with potential-field obstacles (§5.4.1, §5.4.2).

Every time step, each constraint proposes a joint-space Gaussian for the next configuration:
a task relation maps its task-space displacement Δx_i (from the effector to the relation's world
target) through the damped least-squares matrix A = Jᵀ(JJᵀ + λ²I)⁻¹ to Δq_i = A Δx_i with
covariance Σ_i^q = A Σ_i Aᵀ; the joint constraint proposes Δq = μ̃(t+1) − q(t) with Σ̃(t+1); an
obstacle near a collision sphere of the arm proposes to move that sphere away from it,
Δ_O = s·(c − x_O)/‖c − x_O‖ with Σ_O = σ_O² exp(α d|d|)·I (d: clearance beyond the margin).
The next configuration is the mean of the product of these Gaussians,
q(t+1) = q(t) + (Σ_i W_i)⁻¹ Σ_i W_i Δq_i. Σ_i^q has rank 3 for a 3-D relation on a 6-DoF arm, so
W_i is its pseudo-inverse (the precision of the degenerate Gaussian on its support, computed
as A⁺ᵀ Σ_i⁻¹ A⁺) and a weak "stay" prior N(0, ε I) makes the sum invertible (docs/baselines.md).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..errors import ConfigError
from .geometry import ObstacleSet
from .kinematics import PointEffector, effector_position, limits, position_jacobian
from .supports import baseline_obstacles, support_free_steps, support_settings
from .targets import EffectorTargets, effector_targets, wrap_angles

__all__ = ["GreedySettings", "GreedyResult", "plan", "task_to_joint", "fuse_joint_gaussians",
           "obstacle_displacements", "start_configuration", "sphere_clearance"]


@dataclass(frozen=True)
class GreedySettings:
    """Settings of the greedy reproduction (defaults used for the showcase scenes).

    damping: λ of A = Jᵀ(JJᵀ + λ²I)⁻¹ (m). stay_variance: ε of the N(0, εI) prior on Δq (rad²).
    obstacle_alpha: α of §5.4.2 (1/m²); obstacle_sigma: σ_O at the margin (m); obstacle_step: the
    length s of Δ_O (m); obstacle_margin: clearance the field keeps (m); obstacle_influence:
    clearance beyond which an obstacle is ignored (m). iterations_per_step: updates per time step
    (1 = the thesis). max_joint_step: cap on |Δq| per step (rad; None: velocity limits × dt).
    goal_tolerance: final effector distance to the final target above which the run is "stuck" (m).
    supports: the scene's supports (the table) are obstacles too, the hand exempt near a grasp and a release
    (:mod:`.supports`); support_margin: the clearance the field keeps from a support (m; None: the task's inference
    ``support_margin``, 1 cm by default: the hand reaches down to what stands on the table); support_influence:
    clearance from a support beyond which its field is ignored (m); support_stop: a step that would take a sphere the
    supports count for deeper into one than it was (or into it) is shortened (:func:`stop_at_supports`).
    """

    damping: float = 0.05
    stay_variance: float = 1.0
    use_joint_constraints: bool = True
    avoid_obstacles: bool = True
    obstacle_alpha: float = 300.0
    obstacle_sigma: float = 0.005
    obstacle_step: float = 0.02
    obstacle_margin: float = 0.02
    obstacle_influence: float = 0.25
    iterations_per_step: int = 1
    max_joint_step: float | None = None
    goal_tolerance: float = 0.03
    supports: bool = True
    support_margin: float | None = None
    support_influence: float = 0.05
    support_stop: bool = True

    def __post_init__(self) -> None:
        if self.support_margin is not None and not self.support_margin >= 0:
            raise ConfigError(f"GreedySettings.support_margin: expected ≥ 0, got {self.support_margin}")
        for name in ("damping", "stay_variance", "obstacle_sigma", "obstacle_step", "goal_tolerance"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"GreedySettings.{name}: expected a positive number, got {getattr(self, name)}")
        if self.iterations_per_step < 1:
            raise ConfigError(f"GreedySettings.iterations_per_step: expected ≥ 1, got {self.iterations_per_step}")


@dataclass
class GreedyResult:
    """A greedy reproduction: joint trajectory and how it went.

    stuck: the final effector misses the final combined target by more than the tolerance;
    collision: some collision sphere penetrated an obstacle (sphere model, no margin).
    """

    q: np.ndarray  # (L, n)
    t: np.ndarray  # (L,) s
    effector: np.ndarray  # (L, 3)
    target: np.ndarray  # (L, 3) mean of the product of the task Gaussians per step
    stuck: bool
    collision: bool
    final_error: float  # m
    min_clearance: float  # m, over the trajectory (sphere model)
    seconds: float
    extras: dict[str, Any] = field(default_factory=dict)


def task_to_joint(J: np.ndarray, dx: np.ndarray, precision: np.ndarray, damping: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Joint-space Gaussian of task-space displacement(s) (§5.4.1), in information form.

    ``J`` (K, 3, n), ``dx`` (K, 3), ``precision`` (K, 3, 3) = Σ_i⁻¹ → ``dq`` (K, n) = A Δx and
    ``W`` (K, n, n) = pinv(A Σ Aᵀ) = A⁺ᵀ Σ⁻¹ A⁺ with A = Jᵀ(JJᵀ + λ²I)⁻¹.
    """
    JJt = J @ np.swapaxes(J, -1, -2) + damping**2 * np.eye(J.shape[-2])
    A = np.swapaxes(np.linalg.solve(JJt, J), -1, -2)  # (K, n, 3): Jᵀ (JJᵀ + λ²I)⁻¹
    dq = np.einsum("kij,kj->ki", A, dx)
    A_pinv = np.linalg.pinv(A, rcond=1e-9)  # (K, 3, n)
    W = np.swapaxes(A_pinv, -1, -2) @ precision @ A_pinv
    return dq, W


def fuse_joint_gaussians(dq: np.ndarray, W: np.ndarray, stay_variance: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean (n,) and covariance (n, n) of the product of N(Δq_i, W_i⁻¹) and the prior N(0, εI)."""
    n = dq.shape[-1]
    total = W.sum(axis=0) + np.eye(n) / stay_variance
    info = np.einsum("kij,kj->i", W, dq)
    cov = np.linalg.inv(total)
    return cov @ info, cov


def sphere_clearance(chain: Any, q: np.ndarray, obstacles: ObstacleSet, free: np.ndarray | None = None
                     ) -> np.ndarray:
    """Signed clearance (..., S) of every collision sphere from the nearest obstacle (m); ``free`` (..., S) bool:
    those spheres do not count the supports (:func:`.supports.support_free_steps`)."""
    centers = np.asarray(chain.sphere_centers(q))
    return obstacles.distance(centers, free) - np.asarray(chain.sphere_radii)


def obstacle_displacements(centers: np.ndarray, radii: np.ndarray, obstacles: ObstacleSet,
                           settings: GreedySettings, free: np.ndarray | None = None
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Potential-field displacement (§5.4.2) of each collision sphere near an obstacle.

    Returns the indices of the affected spheres (K,), their displacements Δ_O (K, 3) pointing
    away from the obstacle and their precisions (K, 3, 3) = I / (σ_O² exp(α d|d|)), where d is the
    clearance beyond the margin (``support_margin`` when the nearest obstacle is a support); spheres farther than
    ``obstacle_influence`` are left out, and ``free`` (S,) bool ones do not count the supports.
    """
    # with a table the broad phase pays (its top face: one product per sphere); reach no farther than a field acts
    others = len(obstacles) > len(obstacles.supports)
    reach = radii + max(settings.obstacle_influence if others else 0.0, settings.support_influence)
    near = obstacles.closest(centers, free, within=reach if len(obstacles.supports) else None)
    clearance = near.distance - radii
    on_support = np.isin(near.index, obstacles.supports)
    active = np.flatnonzero(clearance < np.where(on_support, settings.support_influence, settings.obstacle_influence))
    support = settings.obstacle_margin if settings.support_margin is None else settings.support_margin
    margin = np.where(on_support[active], support, settings.obstacle_margin)
    d = clearance[active] - margin
    var = settings.obstacle_sigma**2 * np.exp(settings.obstacle_alpha * d * np.abs(d))
    dx = settings.obstacle_step * near.direction[active]
    precision = np.eye(3)[None] / var[:, None, None]
    return active, dx, precision


def start_configuration(chain: Any, scene: Any) -> np.ndarray:
    """The scene's start configuration; else IK of its start effector position; else the zero
    configuration (thesis §6.1.2) — always within the joint limits."""
    lower, upper = limits(chain)
    start = getattr(scene, "start_q", None)
    effector = getattr(scene, "start_effector", None)
    if start is None and effector is not None and not isinstance(chain, PointEffector):
        from .. import ik

        start = ik.solve(chain, np.asarray(effector, dtype=float)[:3]).q
    elif start is None and effector is not None:
        start = np.asarray(effector, dtype=float)
    q0 = np.zeros(chain.n) if start is None else np.asarray(start, dtype=float)
    if q0.shape != (chain.n,):
        raise ConfigError(f"scene.start_q: expected {chain.n} joint values for {chain.name}, got {q0.shape}")
    return np.clip(q0, lower, upper)


def _joint_step_cap(chain: Any, dt: float, settings: GreedySettings) -> np.ndarray:
    if settings.max_joint_step is not None:
        return np.full(chain.n, float(settings.max_joint_step))
    vel = np.asarray(getattr(chain, "velocity_limits", np.full(chain.n, np.inf)), dtype=float)
    return np.where(np.isfinite(vel) & (vel > 0), vel * dt, np.inf)


def greedy_step(chain: Any, q: np.ndarray, targets: EffectorTargets, k: int, obstacles: ObstacleSet,
                settings: GreedySettings, free: np.ndarray | None = None, centers: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Joint update Δq (n,) and its covariance towards the constraints of step ``k`` (§5.4.1); ``free`` (S,) the
    spheres the supports do not count for at step ``k``; ``centers`` (S, 3) the sphere centres at ``q`` when known."""
    J = position_jacobian(chain, q)
    x = effector_position(chain, q)
    R = targets.mean.shape[1]
    dq_list, W_list = [], []
    if R:
        dq, W = task_to_joint(np.broadcast_to(J, (R,) + J.shape), targets.mean[k] - x, targets.precision[k],
                              settings.damping)
        dq_list.append(dq), W_list.append(W)
    if targets.joint_mean is not None:
        dq_list.append(wrap_angles(targets.joint_mean[k] - q)[None])
        W_list.append(np.diag(targets.joint_precision[k])[None])
    if settings.avoid_obstacles and len(obstacles):
        centers = np.asarray(chain.sphere_centers(q)) if centers is None else centers
        active, dx, P = obstacle_displacements(centers, np.asarray(chain.sphere_radii), obstacles, settings, free)
        if len(active):
            Js = np.asarray(chain.sphere_jacobians(q))[active]
            dq, W = task_to_joint(Js, dx, P, settings.damping)
            dq_list.append(dq), W_list.append(W)
    if not dq_list:
        return np.zeros(chain.n), np.eye(chain.n) * settings.stay_variance
    return fuse_joint_gaussians(np.concatenate(dq_list), np.concatenate(W_list), settings.stay_variance)


#: Fractions of a greedy step :func:`stop_at_supports` tries, longest first (none clear: the step is not taken).
STOP_FRACTIONS = 0.5 ** np.arange(6)


def stop_at_supports(chain: Any, q: np.ndarray, dq: np.ndarray, obstacles: ObstacleSet, free: np.ndarray | None,
                     lower: np.ndarray, upper: np.ndarray, centers: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """``q + f·dq`` (in the joint limits) for the largest f of :data:`STOP_FRACTIONS` at which no sphere the supports
    count for (``free`` (S,): those they do not) ends deeper in a support than it was before the step, nor in one
    when it was clear; ``q`` when none does. Returns it with its sphere centres (S, 3) (``centers``: those at ``q``,
    when known).

    The field of §5.4.2 is soft and looks at the configuration before the step: a step the velocity limits allow
    (up to 0.5 rad on Zora) crosses a support's few-cm influence at once, and the table is under the whole task, so
    a field strong enough to stop a plunge held every motion 10 cm above it (docs/baselines.md). The table is a hard
    obstacle of the step instead, beside its short-range field."""
    radii = np.asarray(chain.sphere_radii)
    within = radii + 1e-3                     # exact where a sphere is within 1 mm of a support, a lower bound beyond

    def depth(C: np.ndarray) -> np.ndarray:
        return obstacles.support_distance(C, free, np.broadcast_to(within, C.shape[:-1])) - radii

    Q = np.clip(q[None] + STOP_FRACTIONS[:, None] * dq[None], lower, upper)
    here = np.asarray(chain.sphere_centers(q)) if centers is None else centers
    step = np.asarray(chain.sphere_centers(Q[0]))   # the whole step first: most steps are far from the table
    floor = np.minimum(depth(here), 0.0)
    if np.all(depth(step) >= floor - 1e-9):
        return Q[0], step
    shorter = np.asarray(chain.sphere_centers(Q[1:]))
    ok = np.flatnonzero(np.all(depth(shorter) >= floor - 1e-9, axis=1))
    return (Q[1 + ok[0]], shorter[ok[0]]) if len(ok) else (q, here)


def plan(skill: Any, scene: Any, chain: Any | None, settings: GreedySettings | None = None,
         inference: Any | None = None) -> GreedyResult:
    """Reproduce ``skill`` in ``scene`` step by step (thesis §5.4.1–5.4.2); ``chain=None`` = free point;
    ``inference``: the InferenceSettings whose ``supports`` / ``support_window`` / ``support_margin`` apply (default:
    the skill's task's)."""
    settings = settings or GreedySettings()
    started = _time.perf_counter()
    chain = chain if chain is not None else PointEffector()
    inference = support_settings(skill, inference)
    obstacles = baseline_obstacles(scene, chain, settings.supports and bool(inference.supports))
    q = start_configuration(chain, scene)
    T0 = np.asarray(chain.fk(q))
    targets = effector_targets(skill, scene, (T0[:3, 3], T0[:3, :3]), settings.use_joint_constraints)
    L = targets.steps
    free = support_free_steps(chain, getattr(skill, "grasp", None), L, obstacles, inference)
    if settings.support_margin is None:
        settings = replace(settings, support_margin=float(inference.support_margin))
    lower, upper = limits(chain)
    dt = float(targets.t[1] - targets.t[0]) if L > 1 else 1.0
    cap = _joint_step_cap(chain, dt, settings)
    qs = np.zeros((L, chain.n))
    qs[0] = q
    centers = None   # the sphere centres at q when the last step computed them
    for k in range(1, L):
        for _ in range(settings.iterations_per_step):
            dq, _cov = greedy_step(chain, q, targets, k, obstacles, settings, None if free is None else free[k],
                                   centers)
            scale = float(np.max(np.abs(dq) / cap))  # cap may be inf: no limit
            if scale > 1.0:
                dq = dq / scale
            if settings.support_stop and free is not None:
                q, centers = stop_at_supports(chain, q, dq, obstacles, free[k], lower, upper, centers)
            else:
                q = np.clip(q + dq, lower, upper)
        qs[k] = q
    effector = effector_position(chain, qs)
    target, _, _ = targets.combined()
    final_error = float(np.linalg.norm(effector[-1] - target[-1]))
    clearance = sphere_clearance(chain, qs, obstacles, free) if len(obstacles) else np.full((L, 1), np.inf)
    min_clearance = float(np.min(clearance))
    return GreedyResult(
        q=qs, t=targets.t, effector=effector, target=target,
        stuck=final_error > settings.goal_tolerance, collision=min_clearance < 0.0,
        final_error=final_error, min_clearance=min_clearance,
        seconds=_time.perf_counter() - started,
        extras={"relations": targets.names},
    )
