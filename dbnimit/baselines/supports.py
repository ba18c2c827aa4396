"""What the baselines keep the arm from, beside the scene's obstacles: the table the objects stand on.

The batch and incremental inference hold a scene's supports (:class:`dbnimit.Scene` ``supports``, the task's table) as
obstacles of the robot's spheres, except the hand's near a grasp and a release: from ``support_window`` of the task
before each grasp to as long after its release, and while the gripper holds, the hand reaches down to what stands on
the table (:func:`dbnimit.factors.obstacle.support_free`). The baselines take the same rule from the same function,
so that a greedy or A* plan judged clear does not press on the table either: :func:`baseline_obstacles` is the
set they check against and :func:`support_free_steps` the spheres free of the supports at every step. The carried
object is not part of the baselines' sphere model (they plan the robot's own spheres), and a scene's
``arm_obstacles`` (the glass poured into) are obstacles of those spheres like any other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import DataError
from .geometry import ObstacleSet
from .kinematics import PointEffector

__all__ = ["baseline_obstacles", "support_free_steps", "support_settings"]


def support_settings(skill: Any, inference: Any | None = None) -> Any:
    """The inference settings the supports are read with (``supports``, ``support_window``, ``support_margin``):
    ``inference`` when given (the settings ``reproduce(settings=...)`` planned with), else the skill's task's
    reproduction settings, the defaults for a skill without a task (:func:`dbnimit.inference.adapter.settings_for`)."""
    if inference is not None:
        return inference
    from ..inference.adapter import settings_for

    return settings_for(skill, None)


def baseline_obstacles(scene: Any, chain: Any, supports: bool = True) -> ObstacleSet:
    """The obstacles a baseline keeps ``chain``'s spheres from: the scene's ``obstacles`` and ``arm_obstacles``, and
    its ``supports`` when ``supports`` (robots only: a free point has no hand to reach down with, as in the
    inference)."""
    obstacles = list(getattr(scene, "obstacles", None) or ()) + list(getattr(scene, "arm_obstacles", None) or ())
    tables = list(getattr(scene, "supports", None) or ()) if supports and not isinstance(chain, PointEffector) else []
    return ObstacleSet(obstacles, tables)


@dataclass
class _Slices:
    """The part of an inference Problem that :func:`dbnimit.factors.obstacle.support_free` reads."""

    obstacles: list
    kin: Any
    grasp: np.ndarray | None
    settings: Any
    L: int
    carried: tuple | None = None


def support_free_steps(chain: Any, grasp: Any, L: int, obstacles: ObstacleSet, settings: Any,
                       between: bool = False) -> np.ndarray | None:
    """(L, S) bool: the spheres of ``chain`` the supports do not count for at each of the L steps (``between``:
    between step k and k + 1, either end), by the inference's rule (module docstring); ``grasp`` (L,) the skill's
    learned grasp probability (None: no grasp, every sphere counts). None: the set has no supports."""
    if not len(obstacles.supports):
        return None
    from ..factors.obstacle import support_free

    g = None if grasp is None else np.asarray(grasp, dtype=float).reshape(-1)
    if g is not None and g.shape != (L,):
        raise DataError(f"skill.grasp: expected one grasp probability per step ({L}), got {g.shape[0]}")
    view = _Slices(obstacles.arrays.obstacles, chain, g, settings, int(L))
    return np.asarray(support_free(view, np.arange(L), between=between), dtype=bool)
