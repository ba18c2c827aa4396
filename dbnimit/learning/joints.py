"""Circular statistics for angles over time: joint constraints (thesis §5.2.2) and 2-D relative angles.

Angles live on the circle, so the mean at a query time is the circular mean
atan2(Σ w sin θ, Σ w cos θ) of the kernel-weighted samples, and the variance is the weighted mean
of the squared residuals wrapped into [−π, π) around that mean — a demonstration crossing ±π
does not blow up the variance as a plain average would.
"""

from __future__ import annotations

import numpy as np

from ..demonstration import wrap_angle
from .regression import _as_columns, kernel_weights

__all__ = ["circular_regression", "circular_mean"]


def circular_mean(weights: np.ndarray, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted circular mean (L, n) of ``angles`` (N, n) per row of ``weights`` (L, N), and row weight sums."""
    angles = _as_columns(angles)
    s = weights @ np.sin(angles)
    c = weights @ np.cos(angles)
    return np.arctan2(s, c), weights.sum(axis=1)


def circular_regression(
    t_query: np.ndarray,
    t_samples: np.ndarray,
    angles: np.ndarray,
    bandwidth: float,
    floor: float | np.ndarray = 0.0,
    centred: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Kernel regression of angles (N, n) over time: circular mean μ (L, n), residual mean and variance (L, n).

    Residuals r = wrap(θ − μ(t')). With ``centred=False`` the variance is Σ w r² / Σ w (spread around
    the circular mean, as for joint constraints); with ``centred=True`` it is the weighted variance
    of r around its own weighted mean (as for a tangent-space relation whose mean is that residual
    mean). Floored by ``floor``; a query time without samples within 3h → μ = 0, variance inf.
    """
    t_query = np.asarray(t_query, dtype=float).reshape(-1)
    angles = _as_columns(angles)
    L, n = len(t_query), angles.shape[1]
    if angles.shape[0] == 0:
        return np.zeros((L, n)), np.zeros((L, n)), np.full((L, n), np.inf)
    weights = kernel_weights(t_query, t_samples, bandwidth)
    mu, wsum = circular_mean(weights, angles)
    has = wsum > 0
    safe = np.where(has, wsum, 1.0)[:, None]
    # residuals of every sample against every query's mean: (L, N, n); only in-band samples matter
    resid = wrap_angle(angles[None, :, :] - mu[:, None, :])
    r_mean = np.einsum("ln,lnj->lj", weights, resid) / safe
    r2 = np.einsum("ln,lnj->lj", weights, resid * resid) / safe
    var = np.maximum(r2 - r_mean**2, 0.0) if centred else r2
    var = np.maximum(var, np.broadcast_to(np.asarray(floor, dtype=float), var.shape))
    mu = np.where(has[:, None], mu, 0.0)
    r_mean = np.where(has[:, None], r_mean, 0.0)
    var = np.where(has[:, None], var, np.inf)
    return mu, r_mean, var
