"""When the gripper counts as closed: the one reading of a grasp signal (the skill's learned probability per slice,
a demonstration's grasp channel) that the planner's sphere masks, the carried object, the grasp-approach and
upright-carry factors, the executor's switches and the outcome prediction share."""

from __future__ import annotations

import numpy as np

__all__ = ["CLOSED", "closed_slices", "grasp_switches"]

CLOSED = 0.5
"""A grasp probability at or above this: the gripper is closed (holds what it grasped)."""


def closed_slices(grasp, threshold: float = CLOSED) -> np.ndarray:
    """(L,) bool: the slices at which the gripper is closed (``grasp`` (L,) probabilities at or above ``threshold``)."""
    return np.asarray(grasp, dtype=float).reshape(-1) >= threshold


def grasp_switches(grasp, threshold: float = CLOSED) -> list[tuple[int, bool]]:
    """Slices where the grasp probability crosses ``threshold``: (index, closes) pairs, in order (none without a
    grasp signal)."""
    if grasp is None:
        return []
    closed = closed_slices(grasp, threshold)
    out = [(0, True)] if closed[0] else []
    for k in np.flatnonzero(closed[1:] != closed[:-1]) + 1:
        out.append((int(k), bool(closed[k])))
    return out
