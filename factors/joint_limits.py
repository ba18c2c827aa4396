"""Keep every slice inside the robot's joint range: the hinge max(0, q_t − (upper − m), (lower + m) − q_t) / σ.

No other factor knows the joint limits, and an optimum may pass one: a whiteboard + patch plan (context 4 of
seed 100, docs/benchmarks.md "Tasks") turned Zora's wrist 0.87 rad past +π over 8 slices; the executor clipped
it to the limit, the sponge came out turned, and the motion the sweep check had cleared by 6.4 mm went 10 mm
into the patch. The joint-space path between two slices is a straight segment, so slices inside the box keep
the whole checked path inside it. Margin m (rad, default 0.02) and σ (rad, default 0.001) are the typed
:class:`Params` (a task file's ``reproduction.factor_params.joint_limits``); joints without a finite range and the
point robot get no rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ._params import number
from ._terms import SliceContext, SliceTerm

NAME = "joint_limits"
DESCRIPTION = "joint range hinge max(0, q_t - (upper - m), (lower + m) - q_t) / sigma"
JUDGED = False  # a hinge: within_limits judges the range

DEFAULT_MARGIN = 0.02
"""Rad kept inside each limit (room for the controller's tracking)."""
DEFAULT_SIGMA = 0.001
"""Rad: one standard deviation of the hinge (as tight as the obstacle hinges)."""


@dataclass(frozen=True)
class Params:
    """``margin`` (rad kept inside each limit) and ``sigma`` (rad, the hinge's σ)."""

    margin: float = DEFAULT_MARGIN
    sigma: float = DEFAULT_SIGMA

    def __post_init__(self) -> None:
        object.__setattr__(self, "margin", number(NAME, "margin", self.margin, "rad", allow_zero=True))
        object.__setattr__(self, "sigma", number(NAME, "sigma", self.sigma, "rad", at_least=1e-6))


def limit_hinge(Q: np.ndarray, lower: np.ndarray, upper: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Whitened hinge (K, n) of configurations ``Q`` against the range [lower, upper] (already shrunk by the
    margin; ±inf for an unbounded joint) and its diagonal Jacobian (K, n, n): +1/σ above, −1/σ below, 0 inside."""
    above, below = Q - upper, lower - Q
    r = np.maximum(0.0, np.maximum(above, below)) / sigma
    slope = np.where(above > 0, 1.0, np.where(below > 0, -1.0, 0.0)) / sigma
    J = np.zeros(Q.shape + (Q.shape[1],))
    J[:, np.arange(Q.shape[1]), np.arange(Q.shape[1])] = slope
    return r, J


def build(problem) -> list:
    """One slice term of n rows, or nothing when no joint has a finite range (or the robot is a point)."""
    kin = problem.kin
    if getattr(kin, "point", False):
        return []
    lower, upper = np.asarray(kin.lower, float), np.asarray(kin.upper, float)
    finite = np.isfinite(lower) & np.isfinite(upper)
    if not finite.any():
        return []
    params = problem.settings.params(NAME)
    margin, sigma = params.margin, params.sigma
    if np.any(2 * margin >= (upper - lower)[finite]):
        raise ConfigError(f"reproduction.factor_params.{NAME}.margin: expected less than half the smallest joint range "
                          f"({0.5 * float(np.min((upper - lower)[finite])):.3f} rad), got {margin}")
    low = np.where(finite, lower + margin, -np.inf)
    high = np.where(finite, upper - margin, np.inf)

    def evaluate(ctx: SliceContext):
        return limit_hinge(np.asarray(ctx.Q, float), low, high, sigma)

    return [SliceTerm(NAME, problem.n, evaluate, {NAME: slice(0, problem.n)})]
