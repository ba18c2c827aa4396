"""The solver engine of a reproduction, by ``settings.solver``: "numpy" (:class:`.active_set.ActiveSetSolver`, the
vectorised banded LM, its active-set step near obstacles by ``settings.optimizer``) or "gtsam"
(:class:`.gtsam_engine.GtsamSolver`, gtsam's LM / Dogleg on the factor graph)."""

from __future__ import annotations

from .active_set import ActiveSetSolver
from .settings import SOLVERS, InferenceSettings

__all__ = ["solver_for", "SOLVERS"]


def solver_for(settings: InferenceSettings):
    """A solver with ``solve(problem, init, damping, max_iterations)`` for ``settings.solver``."""
    if settings.solver == "gtsam":
        from .gtsam_engine import GtsamSolver

        return GtsamSolver(settings)
    return ActiveSetSolver(settings)
