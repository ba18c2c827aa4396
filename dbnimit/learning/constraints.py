"""Parts of a Skill (thesis §5.2) that :mod:`.update` builds anew: the joint-angle constraint and where objects
typically were (their own module, so that updating a skill needs nothing of :mod:`.skill`: no import cycle)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["JointConstraint", "ObjectStatistics"]


@dataclass(eq=False)
class JointConstraint:
    """Learned absolute joint angles (thesis §5.2.2): circular mean (L, n) and variance (L, n)."""

    mean: np.ndarray
    var: np.ndarray
    demos: np.ndarray | None = None


@dataclass(eq=False)
class ObjectStatistics:
    """Where an object typically was: mean and standard deviation of its initial and final positions."""

    initial_mean: np.ndarray
    initial_std: np.ndarray
    final_mean: np.ndarray
    final_std: np.ndarray
