"""Rotation helpers the tracker and the compound pose share: the skew matrix and the left Jacobian of SO(3)."""

from __future__ import annotations

import numpy as np

__all__ = ["skew", "left_jacobian"]

_I3 = np.eye(3)


def skew(v: np.ndarray) -> np.ndarray:
    """[v]×: the matrix of the cross product with ``v`` (3,)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def left_jacobian(phi: np.ndarray) -> np.ndarray:
    """Left Jacobian of SO(3) at rotation vector ``phi``: exp(phi + d) ~ exp(J_l(phi) d) exp(phi)."""
    angle = float(np.linalg.norm(phi))
    S = skew(phi)
    if angle < 1e-6:
        return _I3 + 0.5 * S
    return _I3 + (1.0 - np.cos(angle)) / angle**2 * S + (angle - np.sin(angle)) / angle**3 * (S @ S)
