"""``dbnimit.reproduce`` (defined here, in dbnimit.reproduction): a learned skill in a new scene → a Plan, by one of five inference methods.

* ``batch`` — whole-horizon MAP (thesis eq. 5.11) by the vectorised LM under the hard constraints (:mod:`.inference.constraints`);
* ``incremental`` — the batch plan executed slice by slice with iSAM2 updating the rest (:mod:`.inference.replanning`);
* ``greedy`` / ``astar`` — the thesis baselines (§5.4.1 / §5.4.3) in :mod:`dbnimit.baselines`;
* ``fusion`` — point mode only: the product of the relation Gaussians (:func:`dbnimit.fusion.fuse`).

Every Plan is scored with the one NLL of :mod:`dbnimit.inference.nll`, so methods compare directly.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import ConfigError, DataError
from .inference.adapter import from_skill
from .inference.nll import nll, nll_terms, residuals
from .inference.problem import Problem
from .inference.settings import InferenceSettings

__all__ = ["Plan", "reproduce", "plan_from_trajectory", "verdict", "verdict_line", "VERDICT_FLAGS", "METHODS"]

METHODS = ("batch", "incremental", "greedy", "astar", "fusion")


@dataclass
class Plan:
    """A reproduction (docs/contracts.md): trajectories, per-constraint residuals, shared NLL, success flags.

    ``q`` is None in point mode (the effector is the variable). ``residuals`` are whitened residual
    norms per slice; ``time_scale`` ≥ 1 is how much ``t`` was stretched to respect the robot's
    velocity and acceleration limits; ``marginals`` (L, n, n) only when settings.marginals.
    """

    method: str
    t: np.ndarray
    q: np.ndarray | None
    effector: np.ndarray
    effector_orientation: np.ndarray | None
    residuals: dict[str, np.ndarray]
    nll: float
    nll_terms: dict[str, float]
    seconds: float
    success: dict[str, bool]
    min_clearance: float
    time_scale: float = 1.0
    marginals: np.ndarray | None = None
    extras: dict[str, Any] = field(default_factory=dict)


def _marginals(problem: Problem, Q: np.ndarray, marginals: np.ndarray | None) -> np.ndarray | None:
    """Plan.marginals when settings.marginals: given (iSAM2's own), else from the engine of settings.solver."""
    if not problem.settings.marginals:
        return None
    if marginals is not None:
        return marginals
    if problem.settings.solver == "gtsam" or problem.graph_terms:
        from .inference.gtsam_engine import gtsam_marginals

        return gtsam_marginals(problem, Q)
    from .inference.batch import banded_marginals

    return banded_marginals(problem, Q)


def plan_from_trajectory(problem: Problem, Q: np.ndarray, method: str, seconds: float,
                         extras: dict[str, Any] | None = None, marginals: np.ndarray | None = None,
                         context=None, converged: bool = True) -> Plan:
    """Wrap a trajectory (L, n) of any method into a Plan scored by the shared NLL and judged (docs/inference.md,
    "Judging a plan"): ``marginals`` a method's own marginal covariances (used when settings.marginals);
    ``context`` the simulator context of the scene (:func:`dbnimit.execution.predicted.context_for`), for the task's
    predicted outcome; ``converged`` whether the method's solve reached its stop test (not its cap)."""
    from .factors.motion import time_scale
    from .inference.judge import constraint_conflicts, constraint_violations, counted, counted_conflicts, sweep, \
        within_limits

    Q = np.asarray(Q, dtype=float)
    kin = problem.kin
    state = kin.evaluate(Q)
    orientation = None
    if state.R is not None:
        from scipy.spatial.transform import Rotation

        orientation = Rotation.from_matrix(state.R).as_quat()
    checked = sweep(problem, Q) if problem.obstacles else None
    clearance = checked.min_clearance if checked is not None else float("inf")
    violations = constraint_violations(problem, Q)  # which constraint gave way at which slice and why, worst first
    # what counts: the rows no obstacle forces, and the request rows (the sweep above says whether Q collides)
    unmet = counted(problem, Q, violations, clear=bool(clearance >= 0.0))
    conflicts = constraint_conflicts(problem, Q)
    blocking = counted_conflicts(problem, Q, conflicts)
    prediction = _prediction(problem, Q, state, checked, context)
    scale = time_scale(problem.t, Q, kin.velocity_limits, kin.acceleration_limits)
    success = {"constraints_met": not unmet and not blocking, "collision_free": bool(clearance >= 0.0),
               "within_limits": within_limits(problem, Q), "converged": bool(converged)}
    if prediction.success is not None:
        success["outcome_predicted"] = bool(prediction.success)
    worst = unmet[0] if unmet else None
    plan = Plan(
        method=method,
        t=problem.t * scale,
        q=None if kin.point else Q,
        effector=state.p.copy(),
        effector_orientation=orientation,
        residuals=residuals(problem, Q),
        nll=nll(problem, Q),
        nll_terms=nll_terms(problem, Q),
        seconds=float(seconds),
        success=success,
        min_clearance=clearance,
        time_scale=scale,
        marginals=_marginals(problem, Q, marginals),
        extras={"violations": len(unmet),  # counted ones; all of them, with causes: judge.constraint_violations
                "yielded_to_obstacles": sum(v.cause == "obstacle" for v in violations),
                "worst_violation": str(worst) if worst is not None else "",
                "worst_violation_sigmas": worst.sigmas if worst is not None else 0.0,
                # relations the scene makes incompatible (a property of the skill in this scene, not of the plan);
                # those beyond settings.conflict_sigmas count against constraints_met
                "conflicts": [str(c) for c in conflicts],
                "conflicts_counted": len(blocking),
                # the grasped body in the collision model while held (:mod:`dbnimit.inference.carried`)
                "carried_object": problem.carried[0] if problem.carried else None,
                "predicted": {"success": prediction.success, "failed": prediction.failed,
                              "metrics": prediction.metrics, "releases": [list(r) for r in prediction.releases]},
                **_limit_extras(problem, Q), **(extras or {})},
    )
    plan.extras["verdict"] = verdict_line(plan)   # the one line reproduce / simulate / demo print (kept in the plan file)
    return plan


#: The flags of ``plan.success`` that say whether the plan will do the task (``converged`` says whether the solver
#: reached its optimum, which is stated beside them: a capped plan may still do the task).
VERDICT_FLAGS = ("constraints_met", "collision_free", "within_limits", "outcome_predicted")


def verdict(plan: Plan) -> bool:
    """The plan's verdict on itself: constraints met, collision free, within limits and, where the task declares
    success predicates, the outcome predicted from its kinematics (:data:`VERDICT_FLAGS`). The benches measure it as
    a classifier of the simulator's outcome (docs/benchmarks.md)."""
    return all(bool(plan.success[k]) for k in VERDICT_FLAGS if k in plan.success)


def verdict_line(plan: Plan) -> str:
    """One line a user reads: the verdict, what failed, the worst counted violation and the conflicts."""
    flags = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in plan.success.items())
    parts = [f"verdict {'success' if verdict(plan) else 'FAIL'} ({flags})"]
    predicted = plan.extras.get("predicted") or {}
    if predicted.get("success") is False:
        parts.append("predicted: " + "; ".join(predicted.get("failed", [])))
    if plan.extras.get("worst_violation"):
        parts.append(f"worst violation: {plan.extras['worst_violation']}")
    if plan.extras.get("conflicts"):
        parts.append(f"conflicts: {'; '.join(plan.extras['conflicts'][:3])}")
    if not plan.success.get("converged", True):
        parts.append(f"solver stopped at its cap ({plan.extras.get('iterations')} iterations)")
    return " | ".join(parts)


#: The predicted execution samples each interval of the plan this finely (m of tool travel) at most, so that a
#: wipe or a carry between two slices is followed as the executor runs it (joint-space linear), not by a chord.
PREDICTION_STEP = 0.01


def _prediction(problem: Problem, Q: np.ndarray, state, checked, context):
    """The task's outcome predicted from the plan's kinematics (:mod:`dbnimit.execution.predicted`), the intervals
    subdivided (joint-space linear, as the executor interpolates) to :data:`PREDICTION_STEP` of tool travel."""
    from .execution.predicted import Prediction, predict
    from .factors.obstacle import clearance

    if context is None or problem.kin.point:
        return Prediction(None)
    L = len(Q)
    travel = np.linalg.norm(np.diff(state.p, axis=0), axis=1).max() if L > 1 else 0.0
    m = int(np.clip(np.ceil(travel / PREDICTION_STEP), 1, 16))
    k = np.arange((L - 1) * m + 1)
    lo, tau = np.minimum(k // m, L - 1), (k % m) / m
    hi = np.minimum(lo + 1, L - 1)
    Qd = (1.0 - tau)[:, None] * Q[lo] + tau[:, None] * Q[hi]
    td = (1.0 - tau) * problem.t[lo] + tau * problem.t[hi]
    dense = problem.kin.evaluate(Qd)
    tip = np.tile(np.eye(4), (len(Qd), 1, 1))
    tip[:, :3, :3], tip[:, :3, 3] = dense.R, dense.p
    centers = problem.kin.centers(Qd)
    clear = clearance(problem, centers, idx=lo, between=True).min(axis=(1, 2)) if problem.obstacles else \
        np.full(len(Qd), np.inf)
    if checked is not None:   # the slices keep the sweep check's clearance to their neighbours
        per_slice = checked.slice_clearance.copy()
        if L > 1:
            per_slice[:-1] = np.minimum(per_slice[:-1], checked.interval_clearance)
            per_slice[1:] = np.minimum(per_slice[1:], checked.interval_clearance)
        clear[::m] = np.minimum(clear[::m], per_slice)
    grasp = None if problem.grasp is None else np.asarray(problem.grasp, float)[lo]
    robot = getattr(problem.kin, "robot_spheres", centers.shape[1])   # the prediction carries the object itself
    out = predict(context, td, Qd, tip, grasp, clear, centers[:, :robot], problem.kin.sphere_radii[:robot])
    return Prediction(out.success, out.failed, out.metrics, [(name, int(i) // m) for name, i in out.releases])


def _limit_extras(problem: Problem, Q: np.ndarray) -> dict[str, float]:
    """``limit_excess`` (rad past the joint range, ≤ 0 inside) when the robot has finite limits, else nothing."""
    from .inference.judge import limit_excess

    excess = limit_excess(problem, Q)
    return {"limit_excess": excess} if np.isfinite(excess) else {}


def _baseline(method: str, skill, scene, problem: Problem) -> tuple[np.ndarray, dict[str, Any]]:
    chain = None if problem.kin.point else problem.kin.chain
    if method == "greedy":
        from .baselines import greedy

        res = greedy.plan(skill, scene, chain, inference=problem.settings)
        return res.q, {"stuck": res.stuck}
    from .baselines import astar

    res = astar.plan(skill, scene, chain, inference=problem.settings)
    return res.q, {"found": res.found, "expanded_nodes": res.expanded_nodes}


def _check_length(problem: Problem, Q: np.ndarray, method: str) -> np.ndarray:
    Q = np.asarray(Q, dtype=float)
    if Q.shape != (problem.L, problem.n):
        raise DataError(f"reproduce(method={method!r}): the method returned q of shape {Q.shape}; "
                        f"expected ({problem.L}, {problem.n})")
    return Q


def _batch_plan(problem: Problem):
    """The batch plan by the settings' constraint strategy (the augmented Lagrangian, or the old ladder baseline), on
    the settings' engine (numpy or gtsam)."""
    from .inference.engines import solver_for

    if problem.settings.strategy == "ladder":
        from .baselines.ladder import multi_start

        return multi_start(problem, solver_for(problem.settings))
    from .inference.constraints import plan_batch

    return plan_batch(problem, solver_for(problem.settings))


def _strategy_extras(res) -> dict[str, Any]:
    """What the batch solve did: LM iterations, whether it converged, multiplier rounds / seeds (or the ladder's
    sweep rounds and repair weight)."""
    out = {"iterations": res.iterations, "converged": res.converged, "constraint_rounds": getattr(res, "rounds", 0)}
    if hasattr(res, "seeds"):
        out["seeds"] = res.seeds
    if hasattr(res, "repair_weight"):
        out["repair_weight"] = res.repair_weight
    return out


def reproduce(skill, scene, method: str = "batch", robot=None,
              settings: InferenceSettings | dict | None = None, context=None) -> Plan:
    """Reproduce ``skill`` in ``scene`` with ``method``; ``robot`` overrides the task's robot (a name,
    a Chain or "point"); ``settings`` an InferenceSettings or a task-style ``reproduction`` mapping; ``context`` the
    simulator context the scene came from (default: built from the skill's task and the scene), for the outcome the
    plan predicts."""
    if method not in METHODS:
        raise ConfigError(f"reproduce: method = {method!r}; expected one of {', '.join(METHODS)}")
    problem = from_skill(skill, scene, robot=robot, settings=settings)
    started = time.perf_counter()
    extras: dict[str, Any] = {}
    own_marginals = None
    if method == "batch":
        res = _batch_plan(problem)
        Q, extras = res.q, {**_strategy_extras(res), "solver": problem.settings.solver}
    elif method == "incremental":
        from .inference.replanning import Replanner

        # the thesis's setting: iSAM2 plans the horizon itself, then the plan is executed slice by slice, iSAM2
        # updating the rest at every observation; the time reported is iSAM2's own
        replanner = Replanner(problem)
        Q = replanner.run()
        own_marginals = replanner.solver.marginals() if problem.settings.marginals else None
        steps = np.asarray(replanner.solver.update_seconds[replanner.plan_updates:]) * 1e3
        extras = {**_strategy_extras(replanner.result), "solver": "isam2",
                  "isam2_plan_seconds": float(replanner.plan_seconds), "nll_planned": float(replanner.result.nll),
                  "isam2_update_ms_median": float(np.median(steps)) if len(steps) else 0.0,
                  "isam2_update_ms_max": float(steps.max()) if len(steps) else 0.0}
    elif method in ("greedy", "astar"):
        Q, extras = _baseline(method, skill, scene, problem)
    else:
        if not problem.kin.point:
            raise ConfigError("reproduce(method='fusion'): fusion reproduces point-mode skills only "
                              f"(robot: point); this reproduction uses robot {problem.kin.name!r}")
        from .fusion import fuse

        Q = fuse(skill, scene).mean
    Q = _check_length(problem, Q, method)
    seconds = time.perf_counter() - started
    if context is None:
        from .execution.predicted import context_for

        context = context_for(getattr(skill, "task", None), scene)
    converged = bool(extras.get("converged", extras.get("found", True)))
    return plan_from_trajectory(problem, Q, method, seconds, extras, own_marginals, context=context,
                                converged=converged)
