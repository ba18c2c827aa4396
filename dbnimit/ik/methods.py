"""One update rule Δq = step(J, e) per IK method of thesis §3.6, vectorised over a batch of targets.

Each step takes the task Jacobian ``J`` (B, m, n), the task error ``e`` (B, m) and the
:class:`IKSettings`, and returns Δq (B, n). Linear systems are solved (``numpy.linalg.solve``),
never inverted; the pseudoinverse comes from the SVD (``numpy.linalg.pinv``).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .damping import adaptive_alpha, adaptive_lambda, manipulability
from .settings import IKSettings

__all__ = ["METHODS", "StepFunction", "pseudo_inverse", "damped_step", "clamp_norm"]

StepFunction = Callable[[np.ndarray, np.ndarray, IKSettings], np.ndarray]

# Added to JJᵀ + λ²I so an exactly singular JJᵀ with λ = 0 never makes the batched solve raise;
# far below the scale of any robot Jacobian (entries ~0.01-1 m).
_SOLVE_REGULARISER = 1e-12


def pseudo_inverse(J: np.ndarray, rcond: float) -> np.ndarray:
    """Moore-Penrose pseudoinverse J⁺ (B, n, m) by SVD, singular values below rcond·σ_max dropped (§3.6.1)."""
    return np.linalg.pinv(J, rcond=rcond)


def damped_step(J: np.ndarray, e: np.ndarray, lam: np.ndarray | float) -> np.ndarray:
    """Damped least squares Δq = Jᵀ(JJᵀ + λ²I)⁻¹ e (eq. 3.5), with λ scalar or one per batch row."""
    m = J.shape[-2]
    lam = np.broadcast_to(np.asarray(lam, dtype=float), J.shape[:-2])
    A = J @ np.swapaxes(J, -1, -2) + (lam**2 + _SOLVE_REGULARISER)[..., None, None] * np.eye(m)
    y = np.linalg.solve(A, e[..., None])[..., 0]
    return np.einsum("...ji,...j->...i", J, y)


def clamp_norm(v: np.ndarray, limit: float, ord: int = 2) -> np.ndarray:
    """Scale each row of ``v`` down to norm ``limit`` where its ``ord``-norm exceeds it (§3.6.1 clamping)."""
    norm = np.linalg.norm(v, ord=ord, axis=-1)
    scale = np.where(norm > limit, limit / np.where(norm > 0.0, norm, 1.0), 1.0)
    return v * scale[..., None]


def _jt(J: np.ndarray, e: np.ndarray, s: IKSettings) -> np.ndarray:
    """Jacobian transpose with fixed step: Δq = α Jᵀ e (§3.6.2)."""
    return s.jt_alpha * np.einsum("...ji,...j->...i", J, e)


def _jt_adaptive(J: np.ndarray, e: np.ndarray, s: IKSettings) -> np.ndarray:
    """Jacobian transpose with the error-minimising α = ⟨e, JJᵀe⟩/⟨JJᵀe, JJᵀe⟩ (§3.6.2)."""
    return adaptive_alpha(J, e)[..., None] * np.einsum("...ji,...j->...i", J, e)


def _pinv(J: np.ndarray, e: np.ndarray, s: IKSettings) -> np.ndarray:
    """Vanilla pseudoinverse: Δq = α J⁺ e (§3.6.1)."""
    return s.pinv_alpha * np.einsum("...ij,...j->...i", pseudo_inverse(J, s.pinv_rcond), e)


def _pinv_clamped(J: np.ndarray, e: np.ndarray, s: IKSettings) -> np.ndarray:
    """Pseudoinverse on the target error clamped to length D_max (§3.6.1)."""
    return _pinv(J, clamp_norm(e, s.max_target_step), s)


def _pinv_joint_clamped(J: np.ndarray, e: np.ndarray, s: IKSettings) -> np.ndarray:
    """Pseudoinverse with the joint step clamped to Manhattan length a_max (§3.6.1)."""
    return clamp_norm(_pinv(J, e, s), s.max_joint_step, ord=1)


def _dls(J: np.ndarray, e: np.ndarray, s: IKSettings) -> np.ndarray:
    """Damped least squares with constant λ (§3.6.3, eq. 3.5)."""
    return damped_step(J, e, s.dls_lambda)


def _dls_adaptive(J: np.ndarray, e: np.ndarray, s: IKSettings) -> np.ndarray:
    """Damped least squares with λ = λ₀(1 − w/w_t)² from the manipulability w (§3.6.3)."""
    lam = adaptive_lambda(manipulability(J), s.lambda_max, s.manipulability_threshold)
    return damped_step(J, e, lam)


METHODS: dict[str, StepFunction] = {
    "jt": _jt,
    "jt_adaptive": _jt_adaptive,
    "pinv": _pinv,
    "pinv_clamped": _pinv_clamped,
    "pinv_joint_clamped": _pinv_joint_clamped,
    "dls": _dls,
    "dls_adaptive": _dls_adaptive,
}
