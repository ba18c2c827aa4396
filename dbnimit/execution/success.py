"""A task's success, measured in the simulator on an :class:`~dbnimit.execution.Execution`.

The task file's ``success`` section composes predicates (:mod:`dbnimit.predicates`: ``grasped``,
``within``, ``rests_on``, ``tilted_over``, ``covers``, ``no_contact``, ``upright``, ...) with ``all``
and ``any``; :func:`evaluate` measures every one and reports the quantities behind the verdict, with
the clearance and grasp events every execution has. The thesis tasks' definitions are in
tasks/pick_and_place.yaml, tasks/pouring.yaml and tasks/whiteboard.yaml (docs/tasks.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError

__all__ = ["Outcome", "evaluate", "swept_cells"]


@dataclass
class Outcome:
    """``success``, the measured quantities behind it (``metrics``, JSON-serialisable) and ``failed``:
    what did not hold, in the order the task file lists its predicates."""

    success: bool
    metrics: dict[str, Any] = field(default_factory=dict)
    failed: list[str] = field(default_factory=list)
    failed_predicates: list[str] = field(default_factory=list)
    """The task file's predicate name behind each entry of ``failed`` (``inside``, ``rests_on``, ...)."""

    def failures(self) -> list[dict[str, str]]:
        """What failed as ``{"predicate": name, "what": text}``, in the task file's order."""
        return [{"predicate": name, "what": text} for name, text in zip(self.failed_predicates, self.failed)]


def _common(ex) -> dict[str, Any]:
    d = ex.obstacle_distance
    return {"collisions": [list(c) for c in ex.collisions],
            "min_obstacle_distance_m": float(np.min(d)) if d.size and np.isfinite(np.min(d)) else None,
            "grasp_events": ex.events,
            "joint_limit_excess_rad": float(getattr(ex, "limit_excess", 0.0)),
            **_tracking_metrics(ex)}


def _tracking_metrics(ex) -> dict[str, Any]:
    """How closely the executor followed the plan: the tool's deviation (median, largest) and the largest joint lag."""
    dev, lag = getattr(ex, "tool_deviation", None), getattr(ex, "joint_lag", None)
    if dev is None or not np.any(np.isfinite(dev)):
        return {}
    return {"tool_deviation_median_m": float(np.nanmedian(dev)), "tool_deviation_max_m": float(np.nanmax(dev)),
            "joint_lag_max_rad": float(np.nanmax(lag))}


def evaluate(ex) -> Outcome:
    """The success of an execution by its task file's ``success`` predicates."""
    from ..predicates import evaluate_tree

    spec = ex.context.spec
    if spec is None or spec.success is None:
        raise ConfigError(f"evaluate: task {ex.task!r} declares no success predicates (docs/tasks.md, 'success')")
    verdict = evaluate_tree(ex, spec.success.tree)
    return Outcome(bool(verdict.ok), {**verdict.metrics, **_common(ex)}, list(verdict.failed), list(verdict.failed_by))


def swept_cells(points: np.ndarray, touching: np.ndarray, size: tuple[float, float], sponge: np.ndarray,
                cell: float = 0.005) -> np.ndarray:
    """:func:`dbnimit.predicates.covers.swept_cells` (the raster of a wiped surface)."""
    from ..predicates.covers import swept_cells as cells

    return cells(points, touching, size, sponge, cell)
