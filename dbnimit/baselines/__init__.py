"""The thesis's reproduction baselines: greedy per-step optimisation (§5.4.1) with potential-field
obstacles (§5.4.2), and A* global search on a lazily generated time-expanded lattice (§5.4.3).

``greedy.plan(skill, scene, chain)`` and ``astar.plan(skill, scene, chain)`` return joint
trajectories (L, n) on the skill's time steps; :func:`dbnimit.reproduce` wraps them into a Plan
with the shared NLL. Both keep the arm off the scene's obstacles and its supports (the table), the hand exempt near
a grasp and a release as in the inference (:mod:`.supports`). See docs/baselines.md for the choices made where the
thesis is silent.
"""

from __future__ import annotations

from . import astar, greedy
from .astar import AStarResult, AStarSettings
from .greedy import GreedyResult, GreedySettings

__all__ = ["greedy", "astar", "GreedySettings", "GreedyResult", "AStarSettings", "AStarResult"]
