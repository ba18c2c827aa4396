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

__all__ = ["Plan", "reproduce", "plan_from_trajectory", "METHODS"]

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
                         extras: dict[str, Any] | None = None, marginals: np.ndarray | None = None) -> Plan:
    """Wrap a trajectory (L, n) of any method into a Plan scored by the shared NLL (``marginals``: a method's own
    marginal covariances, used when settings.marginals)."""
    from .factors.motion import time_scale
    from .inference.judge import constraint_conflicts, constraint_violations, min_clearance, unexcused, within_limits

    Q = np.asarray(Q, dtype=float)
    kin = problem.kin
    state = kin.evaluate(Q)
    orientation = None
    if state.R is not None:
        from scipy.spatial.transform import Rotation

        orientation = Rotation.from_matrix(state.R).as_quat()
    clearance = min_clearance(problem, Q)
    violations = constraint_violations(problem, Q)  # which constraint gave way at which slice and why, worst first
    unmet = unexcused(problem, Q, violations)  # rows that gave way to an obstacle the plan keeps clear of: as asked
    scale = time_scale(problem.t, Q, kin.velocity_limits, kin.acceleration_limits)
    return Plan(
        method=method,
        t=problem.t * scale,
        q=None if kin.point else Q,
        effector=state.p.copy(),
        effector_orientation=orientation,
        residuals=residuals(problem, Q),
        nll=nll(problem, Q),
        nll_terms=nll_terms(problem, Q),
        seconds=float(seconds),
        success={"constraints_met": not unmet, "collision_free": bool(clearance >= 0.0),
                 "within_limits": within_limits(problem, Q)},
        min_clearance=clearance,
        time_scale=scale,
        marginals=_marginals(problem, Q, marginals),
        extras={"violations": len(unmet),  # all of them, with causes: judge.constraint_violations(problem, q)
                "yielded_to_obstacles": len(violations) - len(unmet),
                "worst_violation": (f"{violations[0].constraint}, slice {violations[0].slice}, row {violations[0].row} "
                                    f"({violations[0].cause})" if violations else ""),
                # relations the scene makes incompatible (a property of the skill in this scene, not of the plan)
                "conflicts": [str(c) for c in constraint_conflicts(problem, Q)],
                "worst_violation_sigmas": violations[0].sigmas if violations else 0.0,
                **_limit_extras(problem, Q), **(extras or {})},
    )


def _limit_extras(problem: Problem, Q: np.ndarray) -> dict[str, float]:
    """``limit_excess`` (rad past the joint range, ≤ 0 inside) when the robot has finite limits, else nothing."""
    from .inference.judge import limit_excess

    excess = limit_excess(problem, Q)
    return {"limit_excess": excess} if np.isfinite(excess) else {}


def _baseline(method: str, skill, scene, problem: Problem) -> tuple[np.ndarray, dict[str, Any]]:
    chain = None if problem.kin.point else problem.kin.chain
    if method == "greedy":
        from .baselines import greedy

        res = greedy.plan(skill, scene, chain)
        return res.q, {"stuck": res.stuck}
    from .baselines import astar

    res = astar.plan(skill, scene, chain)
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
              settings: InferenceSettings | dict | None = None) -> Plan:
    """Reproduce ``skill`` in ``scene`` with ``method``; ``robot`` overrides the task's robot (a name,
    a Chain or "point"); ``settings`` an InferenceSettings or a task-style ``reproduction`` mapping."""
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
    return plan_from_trajectory(problem, Q, method, time.perf_counter() - started, extras, own_marginals)
