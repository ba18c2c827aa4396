"""How the robot joins the learned motion from wherever it stands (docs/inference.md, "The start").

The learned Gaussians at t = 0 say where the *demonstrator's* hand started; the robot starts where it
stands (an observation z̃ → q_0). The thesis's robot first moves towards the first constraint (§5.4.1).
Here, over the first ``start_ramp`` seconds, every learned constraint is blended from the robot's start
into the learned motion with w(t) = sin²(π t / (2 T_r)) (w = 1 after T_r):

* its mean is shifted by (1 − w(t)) · (value at the start − learned mean at t = 0): at slice 0 the relation
  asks for exactly the robot's start, and the offset fades smoothly (no jump to the demonstrator's start);
* its precision is scaled by w(t) (variance var / w, infinite at slice 0): the blended approach is a soft
  guide, and "constraints met" checks a slice only once its σ is as tight as the task asks.

Position rows shift in the relation's frame, rotation rows in the tangent space of the learned mean rotation,
joint constraints in joint space (wrapped).
"""

from __future__ import annotations

import numpy as np

__all__ = ["start_weights", "ramped_variance", "blended_mean"]


def start_weights(t: np.ndarray, ramp_seconds: float) -> np.ndarray:
    """Blend weight w(t) ∈ [0, 1] of the learned constraints at times ``t`` (s) for a ramp of ``ramp_seconds``."""
    t = np.asarray(t, dtype=float)
    if ramp_seconds <= 0:
        return np.ones_like(t)
    u = np.clip((t - t[0]) / ramp_seconds, 0.0, 1.0)
    return np.sin(0.5 * np.pi * u) ** 2


def ramped_variance(var: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Variances (L, d) divided by the ramp weight (L,): infinite where w = 0 (no weight), unchanged where w = 1."""
    var = np.asarray(var, dtype=float)
    with np.errstate(divide="ignore"):
        scale = np.where(w > 0, 1.0 / np.where(w > 0, w, 1.0), np.inf)
    return var * scale[:, None]


def blended_mean(mean: np.ndarray, start_value: np.ndarray, w: np.ndarray, wrap: np.ndarray | None = None) -> np.ndarray:
    """Means (L, d) shifted by (1 − w) · (start_value − mean[0]); ``wrap`` marks angle components (offset wrapped)."""
    mean = np.asarray(mean, dtype=float)
    offset = np.asarray(start_value, dtype=float) - mean[0]
    if wrap is not None:
        offset = np.where(wrap, (offset + np.pi) % (2.0 * np.pi) - np.pi, offset)
    return mean + (1.0 - w)[:, None] * offset[None, :]
