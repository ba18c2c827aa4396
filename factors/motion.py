"""Motion factor: smoothness between consecutive slices, and the robot's velocity/acceleration limits.

Smoothness is a first-difference (random-walk / white-noise-velocity) prior
q_{t+1} − q_t ~ N(0, (σ_v Δt)² I) — linear, a native gtsam ``BetweenFactorVector``. On a robot with
velocity limits the factor also adds the step hinge of :mod:`factors.joint_velocity` (every joint step
within a fraction of its limit at the plan's timing; ``factor_params.joint_velocity.enabled: false``
turns it off), so a redundant arm's null space cannot jump between two slices. What the limits still
ask for (accelerations, a hinge that gave way) :func:`time_scale` reports: the factor by which the
plan's timing must be stretched to respect them (Plan.time_scale).
"""

from __future__ import annotations

import numpy as np

from . import joint_velocity
from ._terms import DifferenceTerm

NAME = "motion"
DESCRIPTION = ("smoothness q_{t+1} - q_t ~ N(0, (sigma_v dt)^2), joint steps within the velocity limits (hinge); "
               "the rest of the limits by time scaling")
JUDGED = False  # smoothness, not a request; velocity limits are the time scaling's


def build(problem) -> list:
    """One difference term over all L−1 consecutive pairs and the velocity-limit hinge (none for a single slice;
    the hinge only once when ``joint_velocity`` is also named in the factors)."""
    L = len(problem.t)
    if L < 2:
        return []
    dt = np.diff(problem.t)
    dt = np.where(dt > 0, dt, 1.0)
    sigma = np.outer(dt, np.full(problem.kin.n, problem.settings.velocity_sigma))
    named = joint_velocity.NAME in problem.settings.factors
    return [DifferenceTerm("smoothness", sigma)] + ([] if named else joint_velocity.terms(problem))


def time_scale(t: np.ndarray, Q: np.ndarray, velocity_limits: np.ndarray, acceleration_limits: np.ndarray) -> float:
    """Smallest s ≥ 1 such that the trajectory played over s·t respects both limits."""
    if len(t) < 2:
        return 1.0
    dt = np.diff(t)[:, None]
    vel = np.abs(np.diff(Q, axis=0)) / dt
    s = np.max(vel / velocity_limits, initial=0.0)
    if len(t) > 2:
        acc = np.abs(np.diff(Q, n=2, axis=0)) / (dt[1:] * dt[:-1])
        s = max(s, float(np.sqrt(np.max(acc / acceleration_limits, initial=0.0))))
    return float(max(1.0, s))
