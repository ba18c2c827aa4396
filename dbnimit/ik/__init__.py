"""Iterative inverse kinematics of thesis §3.6: Jacobian transpose, pseudoinverse and damped least squares.

    res = dbnimit.ik.solve(chain, target, q0=None, method="dls", max_iter=200)
    res.q, res.converged, res.residual, res.iterations, res.history

``target`` is a (3,) position or a (4, 4) pose (``world_T_tip``); :func:`solve_batch` solves many
targets at once with the chain's vectorised kinematics. Methods: see :data:`METHODS`; constants:
:class:`IKSettings`.
"""

from __future__ import annotations

from .damping import adaptive_alpha, adaptive_lambda, manipulability
from .methods import METHODS
from .settings import IKSettings
from .solver import DEFAULT_TOL, BatchIKResult, IKResult, solve, solve_batch

__all__ = [
    "solve",
    "solve_batch",
    "IKResult",
    "BatchIKResult",
    "IKSettings",
    "METHODS",
    "DEFAULT_TOL",
    "manipulability",
    "adaptive_lambda",
    "adaptive_alpha",
]
