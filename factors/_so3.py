"""SO(3) helpers for rotation residuals, closed-form and vectorised over any leading axes (no scipy objects).

``log_map`` takes the angle from atan2(‖vee(R − Rᵀ)‖, tr R − 1) (accurate at every angle) and the axis
from vee(R − Rᵀ) = 2 sin θ a, or, within ~5 mrad of π where sin θ vanishes, from the symmetric part
(R + Rᵀ)/2 − cos θ I = (1 − cos θ) a aᵀ. ``right_jacobian_inverse`` uses cot(θ/2) (no 0/0 at π) and
its Taylor series below 1 mrad. Conventions as scipy's rotation vectors (θ ∈ [0, π]).
"""

from __future__ import annotations

import numpy as np

__all__ = ["log_map", "log_map_with_angle", "exp_map", "skew", "right_jacobian_inverse",
           "right_jacobian_inverse_coefficient"]

_SMALL_SIN = 1e-8  # ‖vee(R − Rᵀ)‖ = 2 sin θ below which θ / (2 sin θ) comes from its series
_NEAR_PI_SIN = 1e-2  # 2 sin θ below which (and cos θ < 0) the axis comes from the symmetric part
_SERIES_ANGLE = 1e-3  # θ below which the J_r⁻¹ coefficient comes from its series

# flat (row-major 3×3) positions of R21, R02, R10 and of R12, R20, R01: vee(R − Rᵀ) = R[_VEE_A] − R[_VEE_B]
_VEE_A = np.array([7, 2, 3])
_VEE_B = np.array([5, 6, 1])
# skew(v) flat entries 1, 2, 3, 5, 6, 7 = −v2, v1, v2, −v0, −v1, v0
_SKEW_AT = np.array([1, 2, 3, 5, 6, 7])
_SKEW_FROM = np.array([2, 1, 2, 0, 1, 0])
_SKEW_SIGN = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])


def log_map_with_angle(R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation vectors φ (..., 3) of rotation matrices R (..., 3, 3) and their angles θ = ‖φ‖ (...)."""
    R = np.asarray(R, dtype=float)
    lead = R.shape[:-2]
    flat = R.reshape(-1, 9)
    v = flat[:, _VEE_A] - flat[:, _VEE_B]  # 2 sin θ · axis
    two_sin = np.sqrt(np.einsum("ki,ki->k", v, v))
    two_cos = flat[:, 0] + flat[:, 4] + flat[:, 8] - 1.0
    theta = np.arctan2(two_sin, two_cos)
    if len(two_sin) == 0 or two_sin.min() >= _NEAR_PI_SIN:  # the common case: no angle near 0 or π
        return (v * (theta / two_sin)[:, None]).reshape(lead + (3,)), theta.reshape(lead)
    small = two_sin < _SMALL_SIN
    t2 = theta * theta
    half_over_sinc = np.where(small, 0.5 + t2 / 12.0 + 7.0 * t2 * t2 / 720.0, theta / np.where(small, 1.0, two_sin))
    phi = v * half_over_sinc[:, None]
    near_pi = (two_sin < _NEAR_PI_SIN) & (two_cos < 0.0)
    if near_pi.any():
        phi[near_pi] = _log_near_pi(flat[near_pi].reshape(-1, 3, 3), theta[near_pi], v[near_pi])
    return phi.reshape(lead + (3,)), theta.reshape(lead)


def _log_near_pi(R: np.ndarray, theta: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotation vectors (m, 3) near θ = π: axis from (R + Rᵀ)/2 − cos θ I = (1 − cos θ) a aᵀ (its largest
    diagonal entry's column), signed so that a · vee(R − Rᵀ) ≥ 0 (at exactly π either sign is a logarithm)."""
    cos = np.cos(theta)
    B = 0.5 * (R + np.swapaxes(R, -1, -2))
    B[:, [0, 1, 2], [0, 1, 2]] -= cos[:, None]
    diag = B[:, [0, 1, 2], [0, 1, 2]]
    i = np.argmax(diag, axis=1)
    m = np.arange(len(R))
    axis = B[m, :, i]  # (1 − cos θ) a_i a
    axis = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    axis = np.where((np.einsum("ki,ki->k", axis, v) < 0.0)[:, None], -axis, axis)
    return axis * theta[:, None]


def log_map(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of rotation matrices (..., 3, 3) (SO(3) logarithm, θ ∈ [0, π])."""
    return log_map_with_angle(R)[0]


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices (..., 3, 3) of vectors (..., 3)."""
    v = np.asarray(v, dtype=float)
    S = np.zeros(v.shape[:-1] + (9,))
    S[..., _SKEW_AT] = v[..., _SKEW_FROM] * _SKEW_SIGN
    return S.reshape(v.shape[:-1] + (3, 3))


def exp_map(phi: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3) (Rodrigues; series below 1 mrad)."""
    phi = np.asarray(phi, dtype=float)
    theta = np.linalg.norm(phi, axis=-1)
    small = theta < _SERIES_ANGLE
    t = np.where(small, 1.0, theta)
    t2 = theta * theta
    a = np.where(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, np.sin(t) / t)
    b = np.where(small, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, (1.0 - np.cos(t)) / (t * t))
    S = skew(phi)
    return np.eye(3) + a[..., None, None] * S + b[..., None, None] * (S @ S)


def right_jacobian_inverse_coefficient(theta: np.ndarray) -> np.ndarray:
    """c(θ) = 1/θ² − (1 + cos θ)/(2θ sin θ) = 1/θ² − cot(θ/2)/(2θ) of J_r⁻¹(φ) = I + ½[φ]× + c(θ)[φ]×²."""
    theta = np.asarray(theta, dtype=float)
    if theta.size and theta.min() >= _SERIES_ANGLE:  # the common case: closed form everywhere
        half = 0.5 * theta
        return 1.0 / (theta * theta) - np.cos(half) / (2.0 * theta * np.sin(half))
    small = theta < _SERIES_ANGLE
    t = np.where(small, 1.0, theta)
    half = 0.5 * t
    t2 = theta * theta
    return np.where(small, 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0,
                    1.0 / (t * t) - np.cos(half) / (2.0 * t * np.sin(half)))


def right_jacobian_inverse(phi: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
    """J_r⁻¹(φ) (..., 3, 3): log(exp(φ) exp(δ)) ≈ φ + J_r⁻¹(φ) δ for small δ; ``theta`` = ‖φ‖ if known.

    Formed as (1 − cθ²) I + ½[φ]× + c φφᵀ ([φ]×² = φφᵀ − θ² I)."""
    phi = np.asarray(phi, dtype=float)
    if theta is None:
        theta = np.sqrt(np.einsum("...i,...i->...", phi, phi))
    c = right_jacobian_inverse_coefficient(theta)
    out = (c[..., None] * phi)[..., :, None] * phi[..., None, :]
    flat = out.reshape(-1, 9)
    flat[:, _SKEW_AT] += 0.5 * phi.reshape(-1, 3)[:, _SKEW_FROM] * _SKEW_SIGN
    flat[:, [0, 4, 8]] += (1.0 - c * theta * theta).reshape(-1, 1)
    return out
