"""Time-varying Gaussians from samples: Nadaraya–Watson kernel regression (thesis §5.3.1, App. A).

All samples of all demonstrations enter as (normalised time, value) pairs. The mean at a query
time is the kernel-weighted average of the values, the variance the kernel-weighted average of
the squared residuals around that mean, floored so that no σ is 0. A query time without any
sample within 3h gets infinite variance (no information). NaN values (e.g. an object not seen)
are left out per dimension.

The Gaussian-process alternative of §5.3.2 is :func:`gaussian_process`; it is measured against
the kernel regression in ``dbnimit bench real --regression gp`` (see docs/benchmarks.md) and is
not the default.
"""

from __future__ import annotations

import numpy as np

__all__ = ["gaussian_kernel", "kernel_weights", "nadaraya_watson", "weighted_moments", "gaussian_process"]

KERNEL_CUT = 3.0
"""Samples farther than ``KERNEL_CUT * h`` from a query time get weight 0 (thesis §5.3.1)."""


def gaussian_kernel(u: np.ndarray) -> np.ndarray:
    """κ(u) = exp(−u²/2)/√(2π), set to 0 for |u| > 3 (the 99.7 % interval; thesis §5.3.1)."""
    u = np.asarray(u, dtype=float)
    k = np.exp(-0.5 * u * u) / np.sqrt(2.0 * np.pi)
    k[np.abs(u) > KERNEL_CUT] = 0.0
    return k


def kernel_weights(t_query: np.ndarray, t_samples: np.ndarray, bandwidth: float) -> np.ndarray:
    """The (L, N) matrix κ((t'_l − t_n)/h) of query times (L,) against sample times (N,)."""
    if not bandwidth > 0:
        raise ValueError(f"kernel bandwidth must be > 0, got {bandwidth!r}")
    t_query = np.asarray(t_query, dtype=float).reshape(-1)
    t_samples = np.asarray(t_samples, dtype=float).reshape(-1)
    return gaussian_kernel((t_query[:, None] - t_samples[None, :]) / bandwidth)


def weighted_moments(
    weights: np.ndarray, values: np.ndarray, floor: float | np.ndarray = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean and variance per row of ``weights`` (L, N) over ``values`` (N, d).

    NaN values are left out per dimension; a row with no weight gives mean 0 and variance inf.
    The variance is at least ``floor`` (scalar or (d,)).
    """
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    valid = np.isfinite(values)
    n_valid = valid.sum(axis=0)
    # shift by the global mean of each dimension so that E[x²] − E[x]² keeps its precision
    shift = np.where(valid, values, 0.0).sum(axis=0) / np.maximum(n_valid, 1)
    centred = np.where(valid, values - shift, 0.0)
    wsum = weights @ valid.astype(float)  # (L, d) per-dimension weight sums
    has = wsum > 0
    safe = np.where(has, wsum, 1.0)
    m1 = (weights @ centred) / safe
    m2 = (weights @ (centred * centred)) / safe
    var = np.maximum(m2 - m1 * m1, 0.0)
    var = np.maximum(var, np.broadcast_to(np.asarray(floor, dtype=float), var.shape))
    mean = np.where(has, m1 + shift, 0.0)
    var = np.where(has, var, np.inf)
    return mean, var


def nadaraya_watson(
    t_query: np.ndarray,
    t_samples: np.ndarray,
    values: np.ndarray,
    bandwidth: float,
    floor: float | np.ndarray = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance (L, d) at ``t_query`` of samples (``t_samples`` (N,), ``values`` (N, d)) (§5.3.1).

    μ(t') = Σ κ((t'−t_n)/h) l_n / Σ κ(·),  σ²(t') = Σ κ(·) (l_n − μ(t'))² / Σ κ(·), floored; no
    samples (N = 0, or none within 3h of t') → mean 0, variance inf.
    """
    t_query = np.asarray(t_query, dtype=float).reshape(-1)
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    if values.shape[0] == 0:
        d = values.shape[1] if values.ndim == 2 else 1
        return np.zeros((len(t_query), d)), np.full((len(t_query), d), np.inf)
    weights = kernel_weights(t_query, t_samples, bandwidth)
    return weighted_moments(weights, values, floor)


def gaussian_process(
    t_query: np.ndarray,
    t_samples: np.ndarray,
    values: np.ndarray,
    lengthscale: float,
    floor: float | np.ndarray = 0.0,
    noise: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """GP regression with a squared-exponential kernel per dimension (thesis §5.3.2).

    Mean μ = kᵀ(K + σ_n²I)⁻¹ y around the sample mean; the predictive variance of the latent
    function is v − kᵀ(K + σ_n²I)⁻¹k. The constraint's variance must describe the spread of the
    demonstrations (heteroscedastic), so as in the thesis a second GP with the same kernel regresses
    the squared residuals; the result is that smoothed residual variance plus the latent variance.
    Hyperparameters: lengthscale given (plays the role of the bandwidth), amplitude = the
    values' variance, noise σ_n² = ``noise`` or the mean squared residual of a first fit.
    Cost O(N³): for comparison, not the default.
    """
    t_query = np.asarray(t_query, dtype=float).reshape(-1)
    t_samples = np.asarray(t_samples, dtype=float).reshape(-1)
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    L, d = len(t_query), values.shape[1]
    if values.shape[0] == 0:
        return np.zeros((L, d)), np.full((L, d), np.inf)

    def se(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.exp(-0.5 * ((a[:, None] - b[None, :]) / lengthscale) ** 2)

    K = se(t_samples, t_samples)
    k_star = se(t_query, t_samples)
    mean = np.zeros((L, d))
    var = np.zeros((L, d))
    for j in range(d):
        y = values[:, j]
        ok = np.isfinite(y)
        if not ok.any():
            mean[:, j], var[:, j] = 0.0, np.inf
            continue
        y = y[ok]
        Kj, kj = K[np.ix_(ok, ok)], k_star[:, ok]
        offset = y.mean()
        amp = max(float(np.var(y)), 1e-12)
        sn2 = noise if noise is not None else 0.1 * amp
        fit, latent, resid = _gp_fit(Kj, kj, y - offset, amp, sn2)
        if noise is None:
            # second pass: noise = mean squared residual of the first fit
            sn2 = max(float(np.mean(resid**2)), 1e-6 * amp)
            fit, latent, resid = _gp_fit(Kj, kj, y - offset, amp, sn2)
        mean[:, j] = fit + offset
        # heteroscedastic part: GP on the squared residuals (same kernel), clipped at 0
        r2 = resid**2
        r_fit, _, _ = _gp_fit(Kj, kj, r2 - r2.mean(), max(float(np.var(r2)), 1e-12), max(float(np.var(r2)), 1e-12) * 0.1)
        var[:, j] = np.maximum(r_fit + r2.mean(), 0.0) + latent
    var = np.maximum(var, np.broadcast_to(np.asarray(floor, dtype=float), var.shape))
    return mean, var


def _gp_fit(K: np.ndarray, k_star: np.ndarray, y: np.ndarray, amp: float, sn2: float):
    """Posterior mean, latent variance at the queries and training residuals of one zero-mean GP."""
    from scipy.linalg import cho_factor, cho_solve

    A = amp * K + sn2 * np.eye(len(K))
    c = cho_factor(A, lower=True)
    alpha = cho_solve(c, y)
    ks = amp * k_star
    fit = ks @ alpha
    v = cho_solve(c, ks.T)
    latent = np.maximum(amp - np.einsum("ij,ji->i", ks, v), 0.0)
    resid = y - amp * K @ alpha
    return fit, latent, resid
