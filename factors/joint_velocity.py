"""Keep every joint step within the robot's velocity limit at the plan's timing: the hinge
max(0, |q_{t+1} − q_t| − f · v_max · Δt) / σ per joint and pair of slices.

The smoothness prior (:mod:`factors.motion`) is soft: on a redundant arm an optimum may still turn the free
joint 0.6–2.9 rad between two slices where a detour flips the null space (Panda, whiteboard + patch). The
executor then has to stretch that interval many times over, its neighbours' accelerations exceed what the
motors give, the joints lag the plan by up to 0.13 rad and the tool leaves the path the sweep check cleared
(87 mm at the jump, measured; docs/benchmarks.md "Motion the arm can follow"). With this hinge every step fits
the limit at the demonstrated pace Δt = t_{k+1} − t_k, so the plan needs no stretching for its velocities
and the jump is spread over the slices around it. ``fraction`` f (default 0.8: room for the acceleration
the time scaling still adds) and ``sigma`` (rad, default 0.01) are the typed :class:`Params`
(``reproduction.factor_params.joint_velocity``); ``enabled: false`` turns it off. The motion factor (in the
default set) adds these rows for every robot with finite velocity limits; joints without one, point robots
and single-slice problems get none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ._params import number
from ._terms import PairContext, PairTerm

NAME = "joint_velocity"
DESCRIPTION = "joint step hinge max(0, |q_{t+1} - q_t| - f v_max dt) / sigma (velocity limits at the plan's timing)"
JUDGED = False  # a hinge towards the limits; the time scaling (Plan.time_scale) reports what is left

DEFAULT_FRACTION = 0.8
"""Fraction of each joint's velocity limit a step may use (the rest is room for accelerating into it)."""
DEFAULT_SIGMA = 0.01
"""Rad per step: one standard deviation of the hinge (a step 0.1 rad past the allowed one costs 50). At 0.001, as
tight as the joint-range hinge, gtsam's Dogleg did not settle on the U-shape scene in 1000 iterations (it does in 79
at 0.01; the numpy LM reaches the same minimum either way)."""


@dataclass(frozen=True)
class Params:
    """``fraction`` of the velocity limit a step may use, ``sigma`` (rad, the hinge's σ), ``enabled``."""

    fraction: float = DEFAULT_FRACTION
    sigma: float = DEFAULT_SIGMA
    enabled: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "fraction", number(NAME, "fraction", self.fraction, "of the limit", at_most=1.0))
        object.__setattr__(self, "sigma", number(NAME, "sigma", self.sigma, "rad", at_least=1e-6))
        if not isinstance(self.enabled, bool):
            raise ConfigError(f"reproduction.factor_params.{NAME}.enabled: expected true or false, got {self.enabled!r}")


def allowed_steps(t: np.ndarray, velocity_limits: np.ndarray, fraction: float) -> np.ndarray:
    """(L−1, n) the largest step (rad) each joint may take between consecutive slices: f · v_max · Δt
    (inf for a joint without a finite limit)."""
    dt = np.diff(np.asarray(t, float))
    v = np.asarray(velocity_limits, float)
    return fraction * np.where(np.isfinite(v) & (v > 0), v, np.inf)[None, :] * np.maximum(dt, 0.0)[:, None]


def step_hinge(Qa: np.ndarray, Qb: np.ndarray, allowed: np.ndarray, sigma: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Whitened hinge (K, n) of the steps Qb − Qa beyond ``allowed`` (K, n) and its diagonal Jacobians
    (K, n, n) with respect to Qa (−sign/σ where active) and Qb (+sign/σ)."""
    d = Qb - Qa
    excess = np.abs(d) - allowed
    active = excess > 0
    r = np.where(active, excess, 0.0) / sigma
    slope = np.where(active, np.sign(d), 0.0) / sigma
    n = Qa.shape[1]
    Jb = np.zeros(Qa.shape + (n,))
    Jb[:, np.arange(n), np.arange(n)] = slope
    return r, -Jb, Jb


def terms(problem) -> list:
    """The hinge as one pair term of n rows, or nothing (disabled, a point robot, one slice, no finite limit)."""
    params = problem.settings.params(NAME)
    kin = problem.kin
    if not params.enabled or problem.L < 2 or getattr(kin, "point", False):
        return []
    v = np.asarray(getattr(kin, "velocity_limits", np.full(problem.n, np.inf)), float)
    if not np.any(np.isfinite(v) & (v > 0)):
        return []
    allowed = allowed_steps(problem.t, v, params.fraction)
    sigma = params.sigma

    def evaluate(pctx: PairContext):
        r, Ja, Jb = step_hinge(np.asarray(pctx.Qa, float), np.asarray(pctx.Qb, float),
                               allowed[np.asarray(pctx.idx)], sigma)
        return (r, Ja, Jb) if pctx.jacobians else (r, None, None)

    return [PairTerm(NAME, problem.n, evaluate, {NAME: slice(0, problem.n)})]


def build(problem) -> list:
    """The hinge rows (named on their own; the motion factor adds them by default, see :mod:`factors.motion`)."""
    return terms(problem)
