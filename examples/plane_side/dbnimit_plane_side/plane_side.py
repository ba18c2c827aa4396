"""A factor type of one's own: keep the effector on one side of a plane, the hinge max(0, n·p_t − d) / σ.

``n`` is the plane's normal (pointing to the forbidden side), ``d`` its offset (n·p = d on the plane).
Residual and Jacobian are whitened and vectorised over the slices (docs/new_factor.md):
r_t = max(0, n·p_t − d)/σ, ∂r_t/∂q = n·J_p(q_t)/σ where active, 0 elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dbnimit.errors import ConfigError
from dbnimit.factors import SliceContext, SliceTerm

NAME = "plane_side"
DESCRIPTION = "effector stays on the side n·p <= d of a plane (hinge / sigma)"


@dataclass(frozen=True)
class Params:
    """``normal`` n towards the forbidden side (any length), ``offset`` d, ``sigma`` of the hinge."""

    normal: tuple = (1.0, 0.0, 0.0)
    offset: float = 0.0
    sigma: float = 0.01

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=float)
        if n.ndim != 1 or not np.all(np.isfinite(n)) or not np.linalg.norm(n) > 0:
            raise ConfigError(f"reproduction.factor_params.{NAME}.normal: expected a non-zero vector, got {self.normal}")
        if not (np.isfinite(self.sigma) and self.sigma > 0):
            raise ConfigError(f"reproduction.factor_params.{NAME}.sigma: expected a positive number, got {self.sigma}")


def build(problem) -> list:
    """One row per slice."""
    params = problem.settings.params(NAME)
    n = np.asarray(params.normal, dtype=float)
    n = n / np.linalg.norm(n)
    d, sigma = float(params.offset), float(params.sigma)

    def evaluate(ctx: SliceContext):
        if ctx.kin.p.shape[1] != n.size:
            raise ConfigError(f"reproduction.factor_params.{NAME}.normal: expected {ctx.kin.p.shape[1]} components")
        excess = ctx.kin.p @ n - d
        active = excess > 0
        r = np.where(active, excess / sigma, 0.0)[:, None]                              # (K, 1)
        J = np.where(active[:, None], np.einsum("d,kdn->kn", n, ctx.kin.Jp) / sigma, 0.0)[:, None, :]
        return r, J

    return [SliceTerm(NAME, 1, evaluate, {NAME: slice(0, 1)})]
