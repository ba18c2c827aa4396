"""Step-size and damping rules of thesis §3.6: the adaptive JT step α and the manipulability-adaptive λ.

All functions broadcast over leading batch axes: ``J`` is ``(..., m, n)``, ``e`` is ``(..., m)``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["manipulability", "adaptive_lambda", "adaptive_alpha"]


def manipulability(J: np.ndarray) -> np.ndarray:
    """Yoshikawa's manipulability w = sqrt(det(JJᵀ)) (§3.6.3), 0 at a singularity; shape ``J.shape[:-2]``."""
    J = np.asarray(J, dtype=float)
    det = np.linalg.det(J @ np.swapaxes(J, -1, -2))
    return np.sqrt(np.clip(det, 0.0, None))


def adaptive_lambda(w: np.ndarray | float, lambda_max: float, threshold: float) -> np.ndarray:
    """Damping λ = λ₀(1 − w/w_t)² for w < w_t, else 0 (§3.6.3, after Nakamura & Hanafusa)."""
    w = np.asarray(w, dtype=float)
    if threshold <= 0.0:
        return np.zeros_like(w)
    return np.where(w < threshold, lambda_max * (1.0 - w / threshold) ** 2, 0.0)


def adaptive_alpha(J: np.ndarray, e: np.ndarray) -> np.ndarray:
    """JT step α = ⟨e, JJᵀe⟩ / ⟨JJᵀe, JJᵀe⟩ minimising ‖e − αJJᵀe‖ (§3.6.2); 0 where JJᵀe = 0."""
    J = np.asarray(J, dtype=float)
    e = np.asarray(e, dtype=float)
    JJte = np.einsum("...ij,...kj,...k->...i", J, J, e)
    numerator = np.einsum("...i,...i->...", e, JJte)
    denominator = np.einsum("...i,...i->...", JJte, JJte)
    safe = denominator > np.finfo(float).tiny
    return np.where(safe, numerator / np.where(safe, denominator, 1.0), 0.0)
