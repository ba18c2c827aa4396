"""SO(3) helpers for rotation residuals, vectorised: log map via scipy, inverse right Jacobian."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["log_map", "skew", "right_jacobian_inverse"]


def log_map(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (K, 3) of rotation matrices (K, 3, 3)."""
    return Rotation.from_matrix(R).as_rotvec()


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices (K, 3, 3) of vectors (K, 3)."""
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def right_jacobian_inverse(phi: np.ndarray) -> np.ndarray:
    """J_r⁻¹(φ) (K, 3, 3): log(exp(φ) exp(δ)) ≈ φ + J_r⁻¹(φ) δ for small δ."""
    theta = np.linalg.norm(phi, axis=-1)
    S = skew(phi)
    small = theta < 1e-6
    th = np.where(small, 1.0, theta)
    coef = np.where(small, 1.0 / 12.0, 1.0 / th**2 - (1.0 + np.cos(th)) / (2.0 * th * np.sin(th)))
    return np.eye(3) + 0.5 * S + coef[..., None, None] * (S @ S)
