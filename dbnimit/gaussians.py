"""Fusing Gaussian predictions of one point: the product of independent Gaussians and the generalised
least-squares fusion of correlated ones (thesis §5.4.1; used by point-mode fusion and the trajectory model).

Pure numpy on arrays, so that learning and reproduction both use it without importing each other.
"""

from __future__ import annotations

import numpy as np

from .errors import SceneError

__all__ = ["product_of_gaussians", "correlated_fusion"]


def product_of_gaussians(means: list[np.ndarray], precisions: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Product of Gaussians per time step in information form: mean (L, d) and covariance (L, d, d).

    Λ = Σ_i Λ_i, μ = Λ⁻¹ Σ_i Λ_i μ_i. A step where Λ is singular (no information in some direction)
    is a SceneError naming the step.
    """
    Lam = np.sum(precisions, axis=0)
    eta = np.sum([np.einsum("tij,tj->ti", P, m) for P, m in zip(precisions, means)], axis=0)
    return _information(Lam, eta)


def _information(precision: np.ndarray, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance from the information form; a singular step is a SceneError."""
    eig = np.linalg.eigvalsh(precision)
    scale = np.maximum(eig[:, -1], np.finfo(float).tiny)
    bad = np.flatnonzero(eig[:, 0] <= 1e-12 * scale)
    if bad.size:
        raise SceneError(f"fusion: no constraint fixes the effector in every direction at step {bad[0]}")
    cov = np.linalg.inv(precision)
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
    return np.einsum("tij,tj->ti", cov, eta), cov


def correlated_fusion(
    rotations: list[np.ndarray], origins: list[np.ndarray], means: list[np.ndarray], covariance: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Generalised least squares over correlated relations: mean (L, dim) and covariance (L, dim, dim).

    Relation k says R_kᵀ (x − p_k) = μ_k + e_k (R_k = I for world-frame relations), the stacked
    errors e ~ N(0, C) with the learned joint ``covariance`` C (L, P, P). With H = [R_kᵀ]_k and
    z = [R_kᵀ p_k + μ_k]_k: Λ = Hᵀ C⁻¹ H, x̂ = Λ⁻¹ Hᵀ C⁻¹ z. Rows with infinite variance carry no
    information and are left out.
    """
    H = np.concatenate([np.swapaxes(R, 1, 2) for R in rotations], axis=1)  # (L, P, dim)
    z = np.concatenate([np.einsum("tji,tj->ti", R, p) + mu for R, p, mu in zip(rotations, origins, means)], axis=1)
    C = np.array(covariance, dtype=float)
    known = np.isfinite(np.einsum("tii->ti", C))
    C = np.where(known[:, :, None] & known[:, None, :], C, 0.0)
    idx = np.arange(C.shape[1])
    C[:, idx, idx] = np.where(known, C[:, idx, idx], 1.0)
    H = np.where(known[:, :, None], H, 0.0)
    z = np.where(known, z, 0.0)
    CiH = np.linalg.solve(C, H)
    Ciz = np.linalg.solve(C, z[..., None])[..., 0]
    precision = np.einsum("tpi,tpj->tij", H, CiH)
    precision = 0.5 * (precision + np.swapaxes(precision, 1, 2))
    return _information(precision, np.einsum("tpi,tp->ti", H, Ciz))
