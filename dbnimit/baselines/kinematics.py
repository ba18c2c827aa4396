"""The few kinematic queries the baselines need, for a robot chain or a free point effector.

A :class:`dbnimit.robots.Chain` already answers them (docs/contracts.md); :class:`PointEffector`
answers them for ``robot: point`` tasks, where the "configuration" is the effector position
itself (identity Jacobian, one collision sphere of radius ``radius`` at the point).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["PointEffector", "effector_position", "position_jacobian", "limits"]


class PointEffector:
    """A free 3-D point as a 3-joint "chain": q is the position, fk and Jacobians are trivial."""

    name = "point"
    n = 3
    joint_types = ["prismatic"] * 3

    def __init__(self, radius: float = 0.0):
        self.sphere_radii = np.array([float(radius)])
        self.lower = np.full(3, -np.inf)
        self.upper = np.full(3, np.inf)
        self.velocity_limits = np.full(3, np.inf)

    def fk(self, q: np.ndarray) -> np.ndarray:
        """Homogeneous transform(s) of the point (identity rotation)."""
        q = np.asarray(q, dtype=float)
        T = np.broadcast_to(np.eye(4), q.shape[:-1] + (4, 4)).copy()
        T[..., :3, 3] = q
        return T

    def jacobian(self, q: np.ndarray, link: str | None = None) -> np.ndarray:
        """Geometric Jacobian: identity in the linear rows, zero angular rows."""
        q = np.asarray(q, dtype=float)
        J = np.zeros(q.shape[:-1] + (6, 3))
        J[..., :3, :3] = np.eye(3)
        return J

    def sphere_centers(self, q: np.ndarray) -> np.ndarray:
        """The single collision sphere sits at the point."""
        return np.asarray(q, dtype=float)[..., None, :]

    def sphere_jacobians(self, q: np.ndarray) -> np.ndarray:
        """d centre / d q = identity."""
        q = np.asarray(q, dtype=float)
        return np.broadcast_to(np.eye(3), q.shape[:-1] + (1, 3, 3)).copy()


def effector_position(chain: Any, q: np.ndarray) -> np.ndarray:
    """Effector position(s) (..., 3) of configuration(s) q (..., n)."""
    return np.asarray(chain.fk(q))[..., :3, 3]


def position_jacobian(chain: Any, q: np.ndarray) -> np.ndarray:
    """Linear-velocity rows (..., 3, n) of the effector's geometric Jacobian."""
    return np.asarray(chain.jacobian(q))[..., :3, :]


def limits(chain: Any) -> tuple[np.ndarray, np.ndarray]:
    """Joint position limits (lower, upper), ±inf where the chain has none."""
    n = chain.n
    lower = np.asarray(getattr(chain, "lower", np.full(n, -np.inf)), dtype=float)
    upper = np.asarray(getattr(chain, "upper", np.full(n, np.inf)), dtype=float)
    return lower, upper
