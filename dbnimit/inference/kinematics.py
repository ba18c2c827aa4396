"""What the inference needs of a robot, for all slices at once: effector pose, Jacobians, spheres.

Two implementations share one interface: :class:`ChainKinematics` wraps a
:class:`dbnimit.robots.Chain` (vectorised ``fk``/``jacobian``/``sphere_*``), and
:class:`PointKinematics` is point mode (``robot: point``): the variable *is* the effector
position, FK is the identity (thesis §5.1.2 with x_E = q).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["KinState", "ChainKinematics", "PointKinematics", "make_kinematics"]


@dataclass
class KinState:
    """Kinematic quantities of K configurations (one per evaluated slice)."""

    p: np.ndarray  # (K, D) effector position
    R: np.ndarray | None  # (K, 3, 3) effector rotation (None in point mode)
    Jp: np.ndarray  # (K, D, n) d p / d q
    Jw: np.ndarray | None  # (K, 3, n) angular Jacobian (world frame)


class ChainKinematics:
    """Forward kinematics of a serial chain evaluated for a batch of configurations."""

    point = False

    def __init__(self, chain) -> None:
        self.chain = chain
        self.n = int(chain.n)
        self.dim = 3
        self.name = getattr(chain, "name", "chain")
        types = list(getattr(chain, "joint_types", ["revolute"] * self.n))
        self.wrap = np.array([t == "revolute" for t in types], dtype=bool)
        self.lower = np.asarray(getattr(chain, "lower", np.full(self.n, -np.inf)), dtype=float)
        self.upper = np.asarray(getattr(chain, "upper", np.full(self.n, np.inf)), dtype=float)
        self.velocity_limits = np.asarray(getattr(chain, "velocity_limits", np.full(self.n, np.inf)), dtype=float)
        self.acceleration_limits = np.asarray(
            getattr(chain, "acceleration_limits", np.full(self.n, np.inf)), dtype=float
        )
        self.sphere_radii = np.asarray(chain.sphere_radii, dtype=float).reshape(-1)

    def evaluate(self, Q: np.ndarray) -> KinState:
        """Effector pose and geometric Jacobian of every row of ``Q`` (K, n)."""
        T = np.asarray(self.chain.fk(Q), dtype=float)
        J = np.asarray(self.chain.jacobian(Q), dtype=float)
        return KinState(p=T[:, :3, 3], R=T[:, :3, :3], Jp=J[:, :3, :], Jw=J[:, 3:, :])

    def spheres(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Collision-sphere centres (K, S, 3) and their Jacobians (K, S, 3, n)."""
        return (
            np.asarray(self.chain.sphere_centers(Q), dtype=float),
            np.asarray(self.chain.sphere_jacobians(Q), dtype=float),
        )


class PointKinematics:
    """Point mode: q is the effector position (2-D or 3-D); one collision sphere of ``radius`` at it."""

    point = True

    def __init__(self, dim: int, radius: float = 0.0, velocity_limit: float = np.inf,
                 acceleration_limit: float = np.inf) -> None:
        self.n = self.dim = int(dim)
        self.name = "point"
        self.wrap = np.zeros(self.n, dtype=bool)
        self.lower = np.full(self.n, -np.inf)
        self.upper = np.full(self.n, np.inf)
        self.velocity_limits = np.full(self.n, float(velocity_limit))
        self.acceleration_limits = np.full(self.n, float(acceleration_limit))
        self.sphere_radii = np.array([float(radius)])

    def evaluate(self, Q: np.ndarray) -> KinState:
        """The identity map: p = q, dp/dq = I."""
        Q = np.asarray(Q, dtype=float)
        return KinState(p=Q.copy(), R=None, Jp=np.broadcast_to(np.eye(self.n), (len(Q), self.n, self.n)), Jw=None)

    def spheres(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One sphere centred at the point."""
        Q = np.asarray(Q, dtype=float)
        return Q[:, None, :].copy(), np.broadcast_to(np.eye(self.n), (len(Q), 1, self.n, self.n))


def make_kinematics(robot, dim: int = 3, point_radius: float = 0.0):
    """Kinematics for ``robot``: ``"point"`` (or None with a point-mode skill), a robot name, or a Chain."""
    if robot == "point":
        return PointKinematics(dim, point_radius)
    if isinstance(robot, (ChainKinematics, PointKinematics)):
        return robot
    if isinstance(robot, str):
        from .. import robots

        robot = robots.load(robot)
    return ChainKinematics(robot)
