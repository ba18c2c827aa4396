"""Time-varying Gaussians from samples: Nadaraya–Watson kernel regression (thesis §5.3.1, App. A).

All samples of all demonstrations enter as (normalised time, value) pairs. The mean at a query
time is the kernel-weighted average of the values, the variance the kernel-weighted average of
the squared residuals around that mean, floored so that no σ is 0. A query time without any
sample within 3h gets infinite variance (no information). NaN values (e.g. an object not seen)
are left out per dimension.

:func:`local_linear` fits a weighted line instead of a weighted constant around each query time
(the local-polynomial form of the same kernel estimator): it has no bias on a linear trend, where
Nadaraya–Watson is pulled towards the interior at the ends of [0, 1] and wherever the mean is
steep. :func:`joint_covariance` gives the full covariance of several stacked signals (the
relations' position parts) around the same local fits, so that fusion can use their correlation.

The Gaussian-process alternative of §5.3.2 is :func:`gaussian_process`; it is measured against
the kernel regression in ``dbnimit bench real --regression gp`` (see docs/benchmarks.md) and is
not the default.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "gaussian_kernel",
    "kernel_weights",
    "nadaraya_watson",
    "local_linear",
    "joint_covariance",
    "weighted_moments",
    "gaussian_process",
    "KERNEL_REGRESSIONS",
]

KERNEL_REGRESSIONS = ("nw", "ll")
"""Kernel regressions: Nadaraya–Watson (local constant) and local-linear."""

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


def _as_columns(values: np.ndarray) -> np.ndarray:
    """Values as (N, d) floats: a 1-D series becomes one column."""
    values = np.asarray(values, dtype=float)
    return values[:, None] if values.ndim == 1 else values


def weighted_moments(
    weights: np.ndarray, values: np.ndarray, floor: float | np.ndarray = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean and variance per row of ``weights`` (L, N) over ``values`` (N, d).

    NaN values are left out per dimension; a row with no weight gives mean 0 and variance inf.
    The variance is at least ``floor`` (scalar or (d,)).
    """
    values = _as_columns(values)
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
    values = _as_columns(values)
    if values.shape[0] == 0:
        d = values.shape[1] if values.ndim == 2 else 1
        return np.zeros((len(t_query), d)), np.full((len(t_query), d), np.inf)
    weights = kernel_weights(t_query, t_samples, bandwidth)
    return weighted_moments(weights, values, floor)


def _local_fits(
    weights: np.ndarray, dt: np.ndarray, values: np.ndarray, valid: np.ndarray, method: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per query row and dimension: intercept a (L, d), slope b (L, d) and weight sum (L, d).

    ``method`` "nw": b = 0, a = weighted mean. "ll": weighted least-squares line in dt = t_n − t'_l;
    where fewer than two distinct times carry weight the line is undetermined and the row falls back
    to the weighted mean.
    """
    y = np.where(valid, values, 0.0)
    v = valid.astype(float)
    s0 = weights @ v
    t0 = weights @ y
    safe0 = np.where(s0 > 0, s0, 1.0)
    if method == "nw":
        return t0 / safe0, np.zeros_like(t0), s0
    wdt = weights * dt
    s1, s2 = wdt @ v, (wdt * dt) @ v
    t1 = wdt @ y
    det = s0 * s2 - s1 * s1
    # relative test: the weighted variance of the sample times must not vanish
    line = (s0 > 0) & (det > 1e-10 * np.maximum(s0 * s2, np.finfo(float).tiny))
    safe_det = np.where(line, det, 1.0)
    a = np.where(line, (s2 * t0 - s1 * t1) / safe_det, t0 / safe0)
    b = np.where(line, (s0 * t1 - s1 * t0) / safe_det, 0.0)
    return a, b, s0


def local_linear(
    t_query: np.ndarray,
    t_samples: np.ndarray,
    values: np.ndarray,
    bandwidth: float,
    floor: float | np.ndarray = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Local-linear kernel regression: mean and variance (L, d) at ``t_query`` (thesis §5.3.1, local-linear form).

    At each t' the weighted least-squares line a + b (t − t') through the samples (weights κ((t'−t_n)/h))
    gives the mean μ(t') = a; the variance is the weighted mean of the squared residuals around that
    line, floored. Exact on linear trends (Nadaraya–Watson is biased at the ends and on slopes).
    Same conventions as :func:`nadaraya_watson`: NaN left out per dimension, no sample within 3h →
    mean 0, variance inf.
    """
    t_query = np.asarray(t_query, dtype=float).reshape(-1)
    t_samples = np.asarray(t_samples, dtype=float).reshape(-1)
    values = _as_columns(values)
    if values.shape[0] == 0:
        return np.zeros((len(t_query), values.shape[1])), np.full((len(t_query), values.shape[1]), np.inf)
    weights = kernel_weights(t_query, t_samples, bandwidth)
    valid = np.isfinite(values)
    shift = np.where(valid, values, 0.0).sum(axis=0) / np.maximum(valid.sum(axis=0), 1)
    centred = np.where(valid, values - shift, 0.0)
    dt = t_samples[None, :] - t_query[:, None]
    a, b, s0 = _local_fits(weights, dt, centred, valid, "ll")
    resid = centred[None, :, :] - a[:, None, :] - b[:, None, :] * dt[:, :, None]
    has = s0 > 0
    var = np.einsum("ln,lnd->ld", weights, np.where(valid[None], resid * resid, 0.0)) / np.where(has, s0, 1.0)
    var = np.maximum(var, np.broadcast_to(np.asarray(floor, dtype=float), var.shape))
    return np.where(has, a + shift, 0.0), np.where(has, var, np.inf)


def joint_covariance(
    t_query: np.ndarray,
    t_samples: np.ndarray,
    values: np.ndarray,
    bandwidth: float,
    method: str = "nw",
    floor: float | np.ndarray = 0.0,
    shrinkage: float = 0.0,
) -> np.ndarray:
    """Full covariance (L, d, d) of the stacked signals ``values`` (N, d) around their local fits.

    Residuals of sample n at query t' are taken around the kernel fit at t' (the weighted mean for
    "nw", the weighted line for "ll"), so the diagonal equals the per-dimension variance of
    :func:`nadaraya_watson` / :func:`local_linear`. Off-diagonal terms are scaled by 1 − ``shrinkage``
    (shrinkage towards the diagonal: few demonstrations estimate correlations poorly); the diagonal
    is floored. Samples with a NaN in any dimension are left out; a query with no sample within 3h
    has inf variance and zero correlation.
    """
    if method not in KERNEL_REGRESSIONS:
        raise ValueError(f"joint_covariance: method must be one of {KERNEL_REGRESSIONS}, got {method!r}")
    if not 0.0 <= shrinkage <= 1.0:
        raise ValueError(f"joint_covariance: shrinkage must be in [0, 1], got {shrinkage!r}")
    t_query = np.asarray(t_query, dtype=float).reshape(-1)
    values = _as_columns(values)
    keep = np.all(np.isfinite(values), axis=1)
    t_samples = np.asarray(t_samples, dtype=float).reshape(-1)[keep]
    values = values[keep]
    L, d = len(t_query), values.shape[1]
    if values.shape[0] == 0:
        return np.broadcast_to(np.diag(np.full(d, np.inf)), (L, d, d)).copy()
    weights = kernel_weights(t_query, t_samples, bandwidth)
    centred = values - values.mean(axis=0)
    valid = np.ones_like(centred, dtype=bool)
    dt = t_samples[None, :] - t_query[:, None]
    a, b, s0 = _local_fits(weights, dt, centred, valid, method)
    resid = centred[None, :, :] - a[:, None, :] - b[:, None, :] * dt[:, :, None]
    wsum = s0[:, 0]
    has = wsum > 0
    cov = np.einsum("ln,lni,lnj->lij", weights, resid, resid) / np.where(has, wsum, 1.0)[:, None, None]
    diag = np.maximum(np.einsum("lii->li", cov), np.broadcast_to(np.asarray(floor, dtype=float), (L, d)))
    cov *= 1.0 - shrinkage
    idx = np.arange(d)
    cov[:, idx, idx] = diag
    cov[~has] = np.diag(np.full(d, np.inf))
    return cov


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
    values = _as_columns(values)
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
